"""``gpdmp calibrate``: the stereo cameras from chessboard image pairs."""

from __future__ import annotations

import click

from gpdmp.apps.cli.files import _check_output_file
from gpdmp.apps.cli.options import _BoundedFloat, _out_option, _quiet_option
from gpdmp.apps.cli.progress import _echo_block, _step, _summary


@click.command()
@click.option(
    "--left", "left_glob", required=True, help="Glob of the left camera's images (quote it)."
)
@click.option(
    "--right", "right_glob", required=True, help="Glob of the right camera's images (quote it)."
)
@click.option("--board", default="9x6", show_default=True, help="Inner corners, columns x rows.")
@click.option(
    "--square",
    "square_m",
    type=_BoundedFloat(0.0, 10.0, lo_open=True, unit="m"),
    required=True,
    help="Side of one square, metres.",
)
@_out_option("out_path", "Calibration file (JSON).", required=True, type=click.Path(dir_okay=False))
@click.option(
    "--subpix-window",
    type=click.IntRange(1, 50),
    default=11,
    show_default=True,
    help="cornerSubPix winSize (half-size); keep it below half a square in pixels.",
)
@_quiet_option()
def calibrate(
    left_glob: str, right_glob: str, board: str, square_m: float, out_path: str, subpix_window: int
) -> None:
    """Calibrate the stereo cameras from chessboard image pairs; print the RMS errors, write JSON.

    The images are paired in sorted file-name order. Corner detection uses the
    pinned settings of gpdmp.perception (cornerSubPix window 11x11, 30 iterations,
    eps 1e-3); small images (the simulator's 320 x 240 eyes) need a smaller
    --subpix-window, e.g. 4.
    """
    from gpdmp.perception import Chessboard, calibrate_stereo_files, expand_glob

    _check_output_file(out_path, "--out", (".json",))
    chessboard = Chessboard.parse(board, square_m)
    left = expand_glob(left_glob)
    right = expand_glob(right_glob)
    window = (subpix_window, subpix_window)
    with _step(f"calibrating on {len(left)} image pairs"):
        calibration = calibrate_stereo_files(left, right, chessboard, subpix_window=window)
        calibration.save(out_path)
    _echo_block(calibration.summary())
    click.echo(f"wrote {out_path}")
    _summary(
        "calibrate",
        f"stereo RMS {calibration.rms_px:.3f} px over {calibration.n_pairs} pairs; "
        f"next: gpdmp locate --db FILE --calibration {out_path}",
    )
