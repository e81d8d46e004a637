"""Tests of gpdmp.apps.plots: every figure is a non-empty PNG showing its data, bad data refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gpdmp.apps import plots
from gpdmp.apps.evaluation import LearningCurve
from gpdmp.errors import PlotError
from gpdmp.learning.workspace import Workspace

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _image(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    assert path.read_bytes()[:8] == PNG_MAGIC
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    return img[..., :3]


def _has_color(img: np.ndarray, rgb: tuple[float, float, float], tol: float = 0.12) -> bool:
    return bool(np.any(np.all(np.abs(img - np.asarray(rgb)) < tol, axis=-1)))


def _paths(n: int = 6) -> list[np.ndarray]:
    t = np.linspace(0, 1, 50)[:, None]
    start = np.array([0.0, -0.1, -0.1])
    ends = np.array([[0.1 + 0.02 * i, -0.2 + 0.03 * i, 0.05] for i in range(n)])
    return [start + (e - start) * t + 0.02 * np.sin(np.pi * t) * [0, 0, 1] for e in ends]


def test_demonstrations_3d_shows_red_targets_green_starts(tmp_path: Path) -> None:
    out = plots.plot_demonstrations_3d(_paths(), tmp_path / "fig2.png")
    assert out == tmp_path / "fig2.png"
    img = _image(out)
    assert _has_color(img, (1.0, 0.0, 0.0))  # targets
    assert _has_color(img, (0.0, 0.5, 0.0))  # starts
    assert not list(tmp_path.glob(".*"))  # no temporary file left
    # without paths there is nothing to draw
    with pytest.raises(PlotError):
        plots.plot_demonstrations_3d([], tmp_path / "empty.png")
    with pytest.raises(PlotError, match="shape"):
        plots.plot_demonstrations_3d([np.zeros((5, 2))], tmp_path / "bad.png")
    with pytest.raises(PlotError, match="PNG"):
        plots.plot_demonstrations_3d(_paths(), tmp_path / "fig2.jpg")


def test_workspace_figure(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.1, -0.3, 0.0], [0.2, 0.0, 0.1], size=(60, 3))
    ws = Workspace.fit(pts)
    out = plots.plot_workspace(pts, ws, tmp_path / "sub" / "fig4.png")
    img = _image(out)
    assert out.stat().st_size > 20_000
    # black endpoints: more black pixels than the same figure without them (axis text)
    bare = _image(plots.plot_workspace(np.zeros((0, 3)), ws, tmp_path / "bare.png"))

    def black(a: np.ndarray) -> int:
        return int(np.sum(np.all(a < 0.1, axis=-1)))

    assert black(img) > black(bare) + 100
    no_planes = plots.plot_workspace(pts, ws, tmp_path / "fig4b.png", show_planes=False)
    assert no_planes.read_bytes() != out.read_bytes()
    with pytest.raises(PlotError, match="Workspace"):
        plots.plot_workspace(pts, object(), tmp_path / "x.png")
    with pytest.raises(PlotError, match="NaN"):
        plots.plot_workspace(np.full((3, 3), np.nan), ws, tmp_path / "x.png")


def test_learning_curve_accepts_curves_and_pairs(tmp_path: Path) -> None:
    n = np.array([20, 40, 60])
    curve = LearningCurve("active", n, np.array([0.02, 0.01, 0.004]), np.array([0.015, 0.008, 0.003]),
                          np.array([0.05, 0.03, 0.01]), np.arange(60))  # fmt: skip
    out = plots.plot_learning_curve(
        {"random": (n, np.array([0.03, 0.015, 0.006])), "active": curve}, tmp_path / "lc.png"
    )
    img = _image(out)
    assert _has_color(img, (0.84, 0.15, 0.16))  # tab:red: the active order
    assert _has_color(img, (0.12, 0.47, 0.71))  # tab:blue: the random order
    plots.plot_learning_curve(
        {"grid": (n, np.array([0.1, 0.05, 0.01]))}, tmp_path / "log.png", log_y=True
    )
    with pytest.raises(PlotError):
        plots.plot_learning_curve({}, tmp_path / "none.png")
    with pytest.raises(PlotError, match="one length"):
        plots.plot_learning_curve({"x": (n, np.array([0.1, 0.2]))}, tmp_path / "bad.png")


def test_camera_shift(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    true = rng.uniform(0.0, 0.2, size=(30, 3))
    seen = true + np.array([0.04, -0.03, 0.02])
    img = _image(plots.plot_camera_shift(true, seen, tmp_path / "fig7.png"))
    assert _has_color(img, (0.0, 0.0, 1.0))
    assert _has_color(img, (1.0, 0.0, 0.0))
    assert _has_color(img, (0.0, 0.5, 0.0))
    with pytest.raises(PlotError, match="match"):
        plots.plot_camera_shift(true, seen[:5], tmp_path / "bad.png")


@pytest.mark.parametrize("projections", [False, True])
def test_moving_target(tmp_path: Path, projections: bool) -> None:
    t = np.linspace(0, 1, 100)[:, None]
    start, goal, moved = np.zeros(3), np.array([0.15, -0.1, 0.05]), np.array([0.15, 0.0, 0.08])
    static = start + (goal - start) * t
    moving = np.where(t < 0.5, static, goal + (moved - goal) * (t - 0.5) * 2)
    obj = np.array([goal, (goal + moved) / 2, moved])
    out = plots.plot_moving_target(
        static,
        moving,
        tmp_path / f"fig5_{projections}.png",
        target_path_m=obj,
        projections=projections,
    )
    img = _image(out)
    assert _has_color(img, (1.0, 0.0, 0.0))  # red: the moving-target path
    assert _has_color(img, (0.5, 0.78, 0.97), tol=0.06)  # light blue: the static one
    if projections:
        assert img.shape[1] > 1.8 * img.shape[0]  # three panels side by side


def test_moving_target_from_reach_logs(tmp_path: Path) -> None:
    class Log:  # what gpdmp.reach.controller.ReachLog offers: hand_m and true_target_m per tick
        def __init__(self, hand: np.ndarray, target: np.ndarray) -> None:
            self.hand_m, self.true_target_m = hand, target

    t = np.linspace(0, 1, 60)[:, None]
    hand = np.array([0.15, -0.1, 0.05]) * t
    target = np.where(t < 0.3, np.nan, np.array([0.15, -0.1, 0.05]) + 0.0 * t)
    out = plots.plot_moving_target(Log(hand, target), Log(hand * 1.1, target), tmp_path / "log.png")
    assert _has_color(_image(out), (1.0, 0.0, 0.0))
    with pytest.raises(PlotError, match="moving_path_m"):
        plots.plot_moving_target(hand, np.zeros((0, 3)), tmp_path / "bad.png")


def test_learning_curve_axis_is_logarithmic_when_the_errors_span_decades() -> None:
    from gpdmp.apps.plots import wants_log_axis

    assert wants_log_axis([0.19, 0.03, 0.0042])  # grid order from one plate, 200 mm -> 4 mm
    assert not wants_log_axis([0.0176, 0.0084, 0.0042])
    assert not wants_log_axis([])
    assert not wants_log_axis([0.0, np.nan, 0.005])  # only positive, finite values count
