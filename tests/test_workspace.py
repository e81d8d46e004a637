"""Tests of the learned workspace (paper Fig. 4: ellipsoids cut by two planes)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gpdmp.errors import GpdmpError, SkillError
from gpdmp.learning.workspace import Workspace, WorkspaceOptions, kmeans


def plate_points(jitter_m: float = 0.0, seed: int = 0) -> np.ndarray:
    """The paper's layout: points 5 cm apart on a plate at four distances, plus side points."""
    rng = np.random.default_rng(seed)
    pts = [
        (x, y, z)
        for x in (0.14, 0.17, 0.20, 0.23)
        for y in np.arange(-0.15, 0.151, 0.05)
        for z in np.arange(0.0, 0.201, 0.05)
    ]
    pts += [(0.10 + 0.03 * i, -0.22, 0.05 + 0.05 * j) for i in range(3) for j in range(2)]
    pts = np.array(pts)
    return pts + rng.normal(scale=jitter_m, size=pts.shape)


@pytest.fixture(scope="module")
def points() -> np.ndarray:
    return plate_points(jitter_m=0.003)


@pytest.fixture(scope="module")
def ws(points: np.ndarray) -> Workspace:
    return Workspace.fit(points)


def test_encloses_every_training_point(points: np.ndarray, ws: Workspace) -> None:
    assert ws.contains(points).all()
    assert (ws.signed_distance(points) < 0).all()
    assert all(ws.contains_point(p) for p in points)
    assert ws.n_ellipsoids == 4 and ws.plane_normals.shape == (2, 3)


@pytest.mark.parametrize("k", [1, 2, 4, 7])
@pytest.mark.parametrize("margin", [0.0, 0.02])
def test_encloses_random_clouds(k: int, margin: float) -> None:
    rng = np.random.default_rng(k)
    pts = rng.normal(size=(50, 3)) * [0.1, 0.05, 0.01] + [0.2, 0.0, 0.1]
    ws = Workspace.fit(pts, n_ellipsoids=k, margin_m=margin)
    assert ws.contains(pts).all()


def test_rejects_far_points(points: np.ndarray, ws: Workspace) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = hi - lo
    far = np.array(
        [
            lo - span,
            hi + span,
            [lo[0] - 0.10, 0.0, 0.1],  # 10 cm closer to the body than the first plate
            [hi[0] + 0.10, 0.0, 0.1],  # 10 cm behind the last plate
            [0.2, 0.0, 1.0],
            [0.2, 0.6, 0.1],
        ]
    )
    assert not ws.contains(far).any()
    assert (ws.signed_distance(far) > 0.0).all()
    assert not any(ws.contains_point(p) for p in far)
    # the region is not absurdly large: a modest multiple of the points' box
    assert ws.volume_m3() < 3.0 * np.prod(span + 0.04)


def test_points_between_training_points_inside(points: np.ndarray, ws: Workspace) -> None:
    # midpoints of every pair of neighbouring grid points (5 cm apart, incl. diagonals)
    dist = np.linalg.norm(points[:, None] - points[None], axis=2)
    i, j = np.nonzero((dist > 0) & (dist < 0.075))
    mid = 0.5 * (points[i] + points[j])
    assert ws.contains(mid).all()
    # without bridging, the seams between clusters miss some of them (why bridging exists)
    assert not Workspace.fit(points, bridge_m=0.0).contains(mid).all()
    # and the centre of the points' box
    assert ws.contains(0.5 * (points.min(axis=0) + points.max(axis=0)))


def test_sign_agrees_with_contains(ws: Workspace, points: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    lo, hi = ws.bounds()
    cand = rng.uniform(lo - 0.1, hi + 0.1, size=(20000, 3))
    d = ws.signed_distance(cand)
    inside = ws.contains(cand)
    np.testing.assert_array_equal(inside, d <= 0)
    assert 0.05 < inside.mean() < 0.95  # both sides are exercised
    fast = np.array([ws.contains_point(p) for p in cand[:2000]])
    np.testing.assert_array_equal(fast, inside[:2000])
    # the centre of an ellipsoid is at depth <= its smallest semi-axis
    assert np.all(ws.signed_distance(ws.centers_m) < 0)


def test_signed_distance_is_metric_on_a_sphere() -> None:
    # a single tight cluster with regularization only: a sphere of known radius
    ws = Workspace.fit([[0.0, 0.0, 0.0]], n_planes=0, margin_m=0.05, regularization_m=0.01)
    radius = 0.01 + 0.05
    np.testing.assert_allclose(ws.radii_m, radius)
    d = ws.signed_distance([[0.2, 0.0, 0.0], [0.0, 0.03, 0.0], [0.0, 0.0, -0.1]])
    np.testing.assert_allclose(d, [0.2 - radius, 0.03 - radius, 0.1 - radius], atol=1e-12)


def test_plane_distance_is_exact(points: np.ndarray) -> None:
    ws = Workspace.fit(points, plane_normal=(0, 0, 1), margin_m=0.02)
    top = points[:, 2].max() + 0.02
    np.testing.assert_allclose(ws.plane_offsets_m[0], top, atol=1e-8)
    centre_xy = points[np.argmax(points[:, 2]), :2]
    d = ws.signed_distance([[*centre_xy, top + 0.3]])
    np.testing.assert_allclose(d, 0.3, atol=1e-8)


def test_planes_cut_the_thinnest_direction(points: np.ndarray, ws: Workspace) -> None:
    # the plates are stacked along x (9 cm deep) and span 30 x 20 cm in y and z
    assert abs(ws.plane_normals[0] @ [1.0, 0.0, 0.0]) > 0.99


def test_round_trip_exact(tmp_path, ws: Workspace) -> None:
    path = ws.save(tmp_path / "ws.json")
    back = Workspace.load(path)
    for name in ("centers_m", "rotations", "radii_m", "plane_normals", "plane_offsets_m"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ws, name))
    assert back.settings == ws.settings
    probe = np.random.default_rng(3).uniform(-0.3, 0.5, size=(500, 3))
    np.testing.assert_array_equal(back.signed_distance(probe), ws.signed_distance(probe))


def test_refit_keeps_settings(points: np.ndarray) -> None:
    ws = Workspace.fit(points[:40], n_ellipsoids=3, margin_m=0.01)
    bigger = ws.refit(points)
    assert bigger.n_ellipsoids == 3 and bigger.settings == ws.settings
    assert bigger.contains(points).all()


def test_sample_and_grid_inside(ws: Workspace) -> None:
    s = ws.sample(300, seed=2)
    assert s.shape == (300, 3) and ws.contains(s).all()
    g = ws.grid(0.02)
    assert len(g) > 100 and ws.contains(g).all()


def test_kmeans_deterministic_and_separates_clusters() -> None:
    rng = np.random.default_rng(0)
    blobs = np.concatenate([rng.normal(loc=c, scale=0.01, size=(20, 3)) for c in (0, 1, 2)])
    a = kmeans(blobs, 3, seed=5)
    b = kmeans(blobs, 3, seed=5)
    np.testing.assert_array_equal(a, b)
    for start in (0, 20, 40):
        assert len(set(a[start : start + 20])) == 1
    assert len(set(a)) == 3


@pytest.mark.parametrize(
    "bad",
    [
        {"points": np.zeros((5, 2))},
        {"points": np.array([[0.0, np.nan, 0.0]])},
        {"points": np.zeros((0, 3))},
        {"points": np.zeros((5, 3)), "n_ellipsoids": 0},
        {"points": np.zeros((5, 3)), "margin_m": -1.0},
        {"points": np.zeros((5, 3)), "regularization_m": 0.0},
        {"points": np.zeros((5, 3)), "n_planes": 1},
        {"points": np.zeros((5, 3)), "plane_normal": (0, 0, 0)},
    ],
)
def test_bad_input(bad: dict) -> None:
    points = bad.pop("points")
    with pytest.raises(SkillError):
        Workspace.fit(points, **bad)


def test_bad_files(tmp_path) -> None:
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(GpdmpError, match="not a JSON"):
        Workspace.load(p)
    p.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(SkillError, match="not a gpdmp workspace"):
        Workspace.load(p)
    ws = Workspace.fit(plate_points())
    d = ws.to_dict()
    d["version"] = 99
    with pytest.raises(SkillError, match="newer"):
        Workspace.from_dict(d)
    with pytest.raises(SkillError, match="shape"):
        ws.contains([1.0, 2.0])


def test_few_points_get_fewer_ellipsoids() -> None:
    grid = np.array([(x, y, 0.1) for x in (0.1, 0.15, 0.2) for y in (-0.1, 0.0, 0.1)])
    ws = Workspace.fit(grid)
    assert ws.n_ellipsoids == 1  # 9 points < 2 x min_points
    # the middle of every cell of the sparse grid is inside
    cells = np.array([(x, y, 0.1) for x in (0.125, 0.175) for y in (-0.05, 0.05)])
    assert ws.contains(cells).all()
    assert Workspace.fit(grid, min_points=1).n_ellipsoids == 4
    with pytest.raises(SkillError, match="min_points"):
        Workspace.fit(grid, min_points=0)


def _edited(**change) -> dict:
    d = Workspace.fit(plate_points()).to_dict()
    d.update(change)
    return d


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"radii_m": [[1e6, 1e6, 1e6]] * 4}, "radius 1e\\+06 m is above the plausible 10 m"),
        ({"centers_m": [[1e4, 0.0, 0.0]] * 4}, "within 100 m of the origin"),
        ({"plane_offsets_m": [1e9, 1e9]}, "within 100 m of the origin"),
        ({"version": "abc"}, "invalid version 'abc'"),
        ({"version": [1]}, "invalid version"),
        ({"radii_m": "big"}, "'radii_m' must be nested lists of numbers"),
        ({"radii_m": [[True, 0.1, 0.1]] * 4}, "'radii_m' must be nested lists of numbers"),
        ({"centers_m": [["0.1", 0.0, 0.0]] * 4}, "'centers_m' must be nested lists"),
        ({"settings": 3}, "settings must be an object"),
    ],
)
def test_a_damaged_description_is_refused(change: dict, message: str) -> None:
    with pytest.raises(SkillError, match=message):
        Workspace.from_dict(_edited(**change))


def test_a_scaled_rotation_is_refused() -> None:
    """A rotation scaled by 1e-6 would make every ellipsoid huge, like a large radius."""
    d = _edited()
    d["rotations"] = (np.array(d["rotations"]) * 1e-6).tolist()
    with pytest.raises(SkillError, match="orthonormal"):
        Workspace.from_dict(d)


def test_fit_refuses_a_workspace_of_kilometres() -> None:
    with pytest.raises(SkillError, match="above the plausible"):
        Workspace.fit(plate_points() * 1e3)


def test_load_is_bounded(tmp_path) -> None:
    import os

    p = tmp_path / "ws.json"
    p.write_text("[" * 30_000 + "]" * 30_000)
    with pytest.raises(SkillError, match="nested too deeply"):
        Workspace.load(p)
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    exc = _call_in_thread(lambda: Workspace.load(fifo))
    assert isinstance(exc, SkillError) and "not a regular file" in str(exc)
    ws = Workspace.fit(plate_points())
    ws.save(p)
    assert np.array_equal(Workspace.load(p).radii_m, ws.radii_m)


def _call_in_thread(fn, timeout_s: float = 20.0) -> BaseException | None:
    """Run ``fn`` in a daemon thread: the exception it raised; fails the test if it blocks."""
    import threading

    box: list[BaseException | None] = []

    def run() -> None:
        try:
            fn()
            box.append(None)
        except BaseException as exc:
            box.append(exc)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout_s)
    assert not t.is_alive(), "the call blocked on a FIFO"
    return box[0]


def test_fit_options_are_the_keywords(points) -> None:
    by_keywords = Workspace.fit(points, n_ellipsoids=2, margin_m=0.02)
    by_options = Workspace.fit(points, options=WorkspaceOptions(n_ellipsoids=2, margin_m=0.02))
    assert by_options.to_dict() == by_keywords.to_dict()
    with pytest.raises(TypeError, match="not both"):
        Workspace.fit(points, options=WorkspaceOptions(), margin_m=0.02)
    with pytest.raises(SkillError, match="margin_m"):
        WorkspaceOptions(margin_m=-1.0)
