#!/usr/bin/env python3
"""Rewrite the generated sections of the README and the docs from the committed results.

The headline table of ``README.md``, and the experiment table, its bullet figures and
the sensitivity table of ``docs/paper.md`` are never typed: this script renders them
from

* ``docs/results/experiment.json``: the ``results.json`` that ``gpdmp experiment``
  writes (the table rows are :func:`gpdmp.apps.experiment.paper_table_rows`), and
* ``docs/results/sweep.json``: :meth:`gpdmp.apps.evaluation.SweepResult.to_dict` of
  :func:`gpdmp.apps.evaluation.swivel_sweep`,

and replaces what lies between the marker comments ``<!-- NAME:begin -->`` and
``<!-- NAME:end -->``: ``headline-table`` in ``README.md``; ``experiment-table`` and
``sweep-table`` in ``docs/paper.md``.

Usage::

    python tools/update_readme.py            # rewrite README.md and docs/paper.md
    python tools/update_readme.py --check    # exit 1 if either is not what it would write

Exit codes: 0 done (or up to date), 1 ``--check`` found a difference, 2 an error
(a missing file or marker, a results file that is not what it should be), with
one line on standard error.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "src") not in sys.path:
    sys.path.insert(0, str(ROOT / "src"))

README = ROOT / "README.md"
PAPER = ROOT / "docs" / "paper.md"
EXPERIMENT_JSON = ROOT / "docs" / "results" / "experiment.json"
SWEEP_JSON = ROOT / "docs" / "results" / "sweep.json"
_DEG = 180.0 / math.pi


class ReadmeError(Exception):
    """A file or a marker is missing, or a results file is not what it should be."""


# ----------------------------------------------------------------------------- helpers
def _num(v: Any, digits: int = 1) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return "n/a"
    return f"{v:.{digits}f}"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")


def markdown_table(head: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    """A markdown table (cells with ``|`` escaped)."""
    lines = ["| " + " | ".join(_cell(h) for h in head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def teacher_of(results: Mapping[str, Any]) -> tuple[dict[str, Any], str]:
    """The teacher's settings of a run and where they come from.

    ``results["teacher"]`` (a :meth:`TeachingConfig.to_dict`) when the experiment
    recorded it; else the default :class:`~gpdmp.teach.hoap3.TeachingConfig` of this
    checkout (what ``gpdmp experiment`` teaches with).
    """
    from gpdmp.teach.hoap3 import TeachingConfig

    rec = results.get("teacher")
    if isinstance(rec, Mapping):
        return dict(rec), "recorded in the results"
    return TeachingConfig().to_dict(), "the default TeachingConfig"


def teacher_phrase(teacher: Mapping[str, Any], *, with_jitter: bool = True) -> str:
    """One phrase naming the teacher's variability (degrees and per cent)."""
    parts = []
    if with_jitter and "swivel_jitter_rad" in teacher:
        parts.append(f"elbow swivel jitter {float(teacher['swivel_jitter_rad']) * _DEG:.0f} deg")
    drift = float(teacher.get("swivel_placement_drift_rad", 0.0))
    parts.append(f"drift {drift * _DEG:.0f} deg per plate placement")
    if "duration_jitter" in teacher:
        parts.append(f"durations +-{float(teacher['duration_jitter']) * 100:.0f} %")
    if "curvature_jitter" in teacher:
        parts.append(
            f"path curvature jitter {float(teacher['curvature_jitter']):.2f} of the travel"
        )
    return ", ".join(parts)


def best_method(results: Mapping[str, Any]) -> str | None:
    """The method (not the paper's pure GP, not an exact-model row) of least held-out mean."""
    labels = results.get("methods") or {}
    best, best_v = None, math.inf
    for key, label in labels.items():
        if key == "gp" or "exact model" in str(label):
            continue
        v = results.get(f"{key}_heldout_mean_error_mm")
        if isinstance(v, (int, float)) and math.isfinite(v) and v < best_v:
            best, best_v = key, float(v)
    return best


_SHORT = {
    "gp_refined": "GP + refinement",
    "gp_calibrated": "GP + calibrated refinement",
    "gp_canonical": "GP on canonical goals",
    "gp_canonical_calibrated": "canonical goals + calibrated refinement",
    "lwr": "LWR",
    "nearest": "nearest demonstration",
    "shared_gp": "shared-kernel GP",
}


def _method(results: Mapping[str, Any], key: str, digits: int = 1) -> str:
    return (
        f"{_num(results.get(f'{key}_loo_mean_error_mm'), digits)} / "
        f"{_num(results.get(f'{key}_heldout_mean_error_mm'), digits)} mm"
    )


# ----------------------------------------------------------------------------- sections
def run_of(results: Mapping[str, Any]) -> tuple[Any, str]:
    """(seed, "full" or "quick") of a run."""
    seed = results.get("seed", (results.get("config") or {}).get("seed"))
    return seed, "quick" if results.get("quick") else "full"


def experiment_rows(results: Mapping[str, Any]) -> list[tuple[str, ...]]:
    """The rows (quantity, paper, gpdmp) of the experiment table."""
    from gpdmp.apps.experiment import paper_table_rows

    r = results
    teacher, _ = teacher_of(r)
    swivel = float(teacher.get("swivel_jitter_rad", math.nan)) * _DEG
    best = best_method(r)
    rows = [tuple(map(str, row)) for row in paper_table_rows(dict(r))]
    if not any("teacher" in q for q, *_ in rows):  # unless paper_table_rows names it
        rows.insert(
            1, ("teacher's elbow swivel (an assumption)", "not given", f"jitter {swivel:.0f} deg")
        )
    if best is not None and not any(q.startswith("best method") for q, *_ in rows):
        at = next((i + 1 for i, row in enumerate(rows) if "held-out" in row[0]), len(rows))
        rows.insert(
            at,
            (
                "best method, held-out (imperfect kinematic model)",
                "-",
                f"{_num(r.get(f'{best}_heldout_mean_error_mm'), 2)} mm ({_SHORT.get(best, best)})",
            ),
        )
    return rows


def headline_section(results: Mapping[str, Any]) -> str:
    """The README's headline table, markdown."""
    seed, mode = run_of(results)
    return "\n".join(
        [
            f"From `gpdmp experiment` ({mode}, seed {seed}), written by `tools/update_readme.py` "
            "from `docs/results/experiment.json`; every figure explained, the teacher and the "
            "sensitivity study: [the paper comparison](docs/paper.md).",
            "",
            markdown_table(("quantity", "paper", "gpdmp (simulation)"), experiment_rows(results)),
        ]
    )


def experiment_section(results: Mapping[str, Any]) -> str:
    """The experiment table and its bullet figures, markdown."""
    r = results
    teacher, source = teacher_of(r)
    swivel = float(teacher.get("swivel_jitter_rad", math.nan)) * _DEG
    best = best_method(r)
    rows = experiment_rows(r)
    seed, mode = run_of(r)
    out = [
        f"From `gpdmp experiment` ({mode}, seed {seed}); the teacher: "
        f"{teacher_phrase(teacher)} ({source}). The table and the figures below are "
        "written by `tools/update_readme.py` from `docs/results/experiment.json`.",
        "",
        markdown_table(("quantity", "paper", "gpdmp (simulation)"), rows),
        "",
    ]
    nr = r.get("demonstrations_dropped_not_reachable")
    nv = r.get("demonstrations_dropped_not_visible_geometry")
    ns = r.get("camera_endpoints_not_seen")
    out.append(
        f"- **Kept {r.get('demonstrations_kept')} of {r.get('demonstrations_total')}:** "
        f"{nr} targets are beyond the arm's reach and {nv} outside the cameras' view when "
        f"taught; with the ball in the hand the cameras miss {ns} more. The paper kept "
        f"{(r.get('paper') or {}).get('demonstrations_kept', 140)}."
    )
    out.append(
        f"- **GP error {_num(r.get('gp_loo_mean_error_mm'))} mm (leave-one-out) / "
        f"{_num(r.get('gp_heldout_mean_error_mm'))} mm ({r.get('heldout_targets')} held-out "
        "targets)** with the paper's method (pure GP, no kinematics), taught by a teacher "
        f"whose elbow swivel varies by {swivel:.0f} deg (paper: 8 mm, its teacher not "
        "measured). The baselines on the same data (LOO / held-out): nearest demonstration "
        f"{_method(r, 'nearest')}, locally weighted regression {_method(r, 'lwr')}, one GP "
        f"kernel shared by all outputs {_method(r, 'shared_gp')}."
    )
    if best is not None:
        label = (r.get("methods") or {}).get(best, best)
        line = (
            f"- **Best method: {label}, {_method(r, best, 2)}** (LOO / held-out), every "
            "kinematics-using method with an imperfect model of the robot (joint zeros about "
            "1 deg off, link lengths about 2 mm off), scored with the true one"
        )
        if "gp_refined_heldout_mean_error_mm" in r and best != "gp_refined":
            line += (
                "; the plain kinematic refinement with that model: "
                f"{_method(r, 'gp_refined')} (it needs exact kinematics)"
            )
        out.append(
            line + ". It learns where the imperfect model puts each demonstrated hand, so it "
            "needs the demonstrated hand positions measured independently of that model (in "
            "the simulation the true ones; on a real robot the plate's marks or the cameras)."
        )
    out.append(
        f"- **Stereo error {_num(r.get('stereo_error_mean_mm'), 0)} mm** (paper 63 mm) from the "
        "believed camera rig. Trained on camera-seen endpoints the skill reaches within "
        f"{_num(r.get('reach_error_camera_skill_mean_mm'))} mm with the vision in the loop; "
        "trained on true endpoints it misses by about the stereo error "
        f"({_num(r.get('reach_error_true_skill_mean_mm'))} mm): the paper's Fig. 7 trick."
    )
    travel = r.get("moving_target_travel_mm")
    out.append(
        f"- **Moving target:** the ball moves {_num(travel, 0)} mm during the reach; the DMP's "
        "goal changes through the goal filter and the hand ends "
        f"{_num(r.get('moving_target_error_mm'))} mm from it"
        + (", then grasps and returns." if r.get("moving_target_grasped") else ".")
    )
    out.append(
        f"- **Per-tick controller time** {_num(r.get('tick_time_median_ms'), 2)} ms median, "
        f"{_num(r.get('tick_time_p99_ms'), 2)} ms at the 99th percentile (budget "
        f"{_num(r.get('tick_budget_ms'), 1)} ms at {_num(r.get('control_rate_hz'), 0)} Hz); "
        f"the vision takes {_num(r.get('vision_time_median_ms'), 0)} ms a pair (median) and "
        f"runs at {_num(r.get('vision_rate_hz'), 0)} Hz. Timings depend on the machine "
        "(`benchmarks/` measures them)."
    )
    return "\n".join(out)


def sweep_section(sweep: Mapping[str, Any]) -> str:
    """The sensitivity table with its caption, markdown."""
    from gpdmp.apps.evaluation import SweepResult
    from gpdmp.errors import GpdmpError

    try:
        result = SweepResult.from_dict(dict(sweep))
    except GpdmpError as exc:
        raise ReadmeError(f"{SWEEP_JSON.name}: {exc}") from None
    s = result.settings
    teacher = s.get("teacher") or {}
    seeds = ", ".join(str(x) for x in result.seeds)
    return "\n".join(
        [
            f"Mean reaching error, mm, leave-one-out / held-out ({s.get('n_heldout')} targets), "
            f"mean over seeds {seeds} (in brackets: the range over the seeds). Every row is "
            f"the default teacher ({teacher_phrase(teacher, with_jitter=False)}) with the "
            "swivel jitter of the row; the kinematics-using methods use an imperfect model of "
            "the HOAP-3 drawn per seed (`gpdmp.robot.redundancy.imperfect_hoap3`) and are scored "
            "with the true one. Written by `tools/update_readme.py` from "
            "`docs/results/sweep.json`.",
            "",
            result.table(),
        ]
    )


def replace_section(text: str, name: str, body: str, where: str = "README.md") -> str:
    """``text`` with what lies between the markers of ``name`` replaced by ``body``."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    if text.count(begin) != 1 or text.count(end) != 1:
        raise ReadmeError(f"{where} must hold exactly one {begin} and one {end}")
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    if end in head or begin in tail:
        raise ReadmeError(f"the markers of {name} are out of order in {where}")
    return f"{head}{begin}\n{body}\n{end}{tail}"


def _check_results(results: Any) -> None:
    if not isinstance(results, Mapping) or "demonstrations_kept" not in results:
        raise ReadmeError(f"{EXPERIMENT_JSON.name} is not the results.json of gpdmp experiment")


def render(readme: str, results: Mapping[str, Any], sweep: Mapping[str, Any]) -> str:
    """The README with its generated section (the headline table) rewritten."""
    _check_results(results)
    return replace_section(readme, "headline-table", headline_section(results))


def render_paper(paper: str, results: Mapping[str, Any], sweep: Mapping[str, Any]) -> str:
    """``docs/paper.md`` with both generated sections rewritten."""
    _check_results(results)
    text = replace_section(paper, "experiment-table", experiment_section(results), "paper.md")
    return replace_section(text, "sweep-table", sweep_section(sweep), "paper.md")


def _load(path: Path) -> Any:
    from gpdmp._io import load_json
    from gpdmp.errors import GpdmpError

    try:
        return load_json(path, what=str(path), allow_nan=True)
    except (GpdmpError, OSError) as exc:
        raise ReadmeError(f"cannot read {path}: {exc}") from None


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ReadmeError(f"cannot read {path}: {exc}") from None


def expected_readme(
    readme: Path = README, results: Path = EXPERIMENT_JSON, sweep: Path = SWEEP_JSON
) -> tuple[str, str]:
    """(current README text, the text this script would write)."""
    current = _read(readme)
    return current, render(current, _load(results), _load(sweep))


def expected_files(
    readme: Path = README,
    paper: Path = PAPER,
    results: Path = EXPERIMENT_JSON,
    sweep: Path = SWEEP_JSON,
) -> list[tuple[Path, str, str]]:
    """(path, current text, the text this script would write) of every generated file."""
    res, swp = _load(results), _load(sweep)
    out = []
    for path, fn in ((readme, render), (paper, render_paper)):
        current = _read(path)
        out.append((path, current, fn(current, res, swp)))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if a file is stale")
    parser.add_argument("--readme", type=Path, default=README)
    parser.add_argument("--paper", type=Path, default=PAPER)
    parser.add_argument("--results", type=Path, default=EXPERIMENT_JSON)
    parser.add_argument("--sweep", type=Path, default=SWEEP_JSON)
    args = parser.parse_args(argv)
    try:
        files = expected_files(args.readme, args.paper, args.results, args.sweep)
    except ReadmeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        stale = [path for path, current, new in files if current != new]
        for path in stale:
            print(
                f"{path} differs from its generated sections; run python tools/update_readme.py",
                file=sys.stderr,
            )
        return 1 if stale else 0
    for path, current, new in files:
        if current != new:
            from gpdmp._io import atomic_write_text

            atomic_write_text(path, new)
            print(f"rewrote {path}")
        else:
            print(f"{path} is up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
