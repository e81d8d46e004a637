"""``gpdmp suggest``: where a new demonstration helps the skill most (active learning)."""

from __future__ import annotations

import click

from gpdmp.apps.cli.options import _BoundedFloat, _skill_option


@click.command()
@_skill_option(click.Path(exists=True, file_okay=False), "Skill folder (gpdmp learn).")
@click.option(
    "-n",
    "n_targets",
    type=click.IntRange(1, 1000),
    default=5,
    show_default=True,
    help="How many targets to suggest (1 to 1000).",
)
@click.option(
    "--spacing",
    "spacing_m",
    type=_BoundedFloat(0.002, 1.0, unit="m"),
    default=0.015,
    show_default=True,
    help="Spacing of the candidate grid inside the workspace, metres.",
)
def suggest(skill_path: str, n_targets: int, spacing_m: float) -> None:
    """Print the targets where a new demonstration helps the skill most (active learning).

    Greedy largest predictive variance (Skill.suggest_targets), positions in metres;
    for a skill learned with an orientation, each target's yaw (deg) too.
    """
    from gpdmp.learning.skill import Skill

    skill = Skill.load(skill_path)
    rows = skill.suggest_targets(n_targets, spacing_m=spacing_m)
    for i, row in enumerate(rows, 1):
        extra = skill.context_description(row)
        click.echo(
            "{:d}: ({:.4f}, {:.4f}, {:.4f}) m{}".format(
                i, row[0], row[1], row[2], f", {extra}" if extra else ""
            )
        )
