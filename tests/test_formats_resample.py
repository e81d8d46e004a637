"""Uniform resampling (its measured error) and the streaming segmentation."""

from __future__ import annotations

import numpy as np
import pytest

from gpdmp.errors import DatabaseError
from gpdmp.formats.resample import estimate_rate, is_uniform, resample_uniform
from gpdmp.formats.segment import Segmentation, Segmenter


def _reach(t: np.ndarray) -> np.ndarray:
    s = np.clip(t / 1.2, 0, 1)[:, None]
    return np.array([1.0, -0.5]) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def _jittered(rate: float, jitter: float, seed: int = 0) -> np.ndarray:
    t = np.arange(round(1.2 * rate) + 1) / rate
    t[1:-1] += np.random.default_rng(seed).uniform(-jitter, jitter, t.shape[0] - 2) / rate
    return t


@pytest.mark.parametrize(("method", "bound"), [("pchip", 1e-4), ("cubic", 1e-5), ("linear", 2e-4)])
def test_resampling_error_of_each_method_is_measured(method, bound):
    t = _jittered(100.0, 0.3)
    grid, q = resample_uniform(t, _reach(t), 100.0, method=method)
    np.testing.assert_allclose(np.diff(grid), 0.01, atol=1e-12)
    err = np.max(np.abs(q - _reach(grid)))
    assert 0.0 < err < bound, (method, err)  # 1 rad minimum-jerk reach, +-30 % jitter


def test_pchip_never_overshoots_the_recorded_samples():
    t = np.array([0.0, 0.011, 0.019, 0.03, 0.041, 0.05])
    q = np.array([[0.0], [0.0], [1.0], [1.0], [1.0], [1.0]])  # a step to a limit
    _, smooth = resample_uniform(t, q, 200.0, method="pchip")
    assert smooth.min() >= 0.0 and smooth.max() <= 1.0
    _, spline = resample_uniform(t, q, 200.0, method="cubic")
    assert spline.max() > 1.0 or spline.min() < 0.0  # what pchip avoids


def test_uniform_input_is_reproduced_exactly_and_rates_are_estimated():
    t = np.arange(50) / 120.0
    q = _reach(t)
    _, back = resample_uniform(t, q, 120.0)
    np.testing.assert_allclose(back, q, atol=1e-15)
    assert is_uniform(t, 120.0) and not is_uniform(_jittered(120.0, 0.3), 120.0)
    assert estimate_rate(_jittered(100.0, 0.2)) == 100.0
    assert estimate_rate(np.arange(10) / 33.3333) == 33.33


@pytest.mark.parametrize(
    ("t", "q", "message"),
    [
        ([0.0, 0.02, 0.01, 0.03], None, "go backwards at sample 2"),
        ([0.0, 0.01, 0.01, 0.02], [[0], [1], [2], [3]], "repeats the time"),
        ([0.0, 0.01, 0.02, 0.5, 0.51], None, "a gap of 0.48 s"),
        ([0.0, np.nan, 0.02], None, "not finite"),
    ],
)
def test_bad_timestamps_are_errors(t, q, message):
    t = np.array(t)
    q = np.zeros((len(t), 1)) if q is None else np.array(q, dtype=float)
    with pytest.raises(DatabaseError, match=message):
        resample_uniform(t, q, 100.0)


def test_exact_repeats_are_dropped():
    t = np.array([0.0, 0.01, 0.01, 0.02, 0.03])
    q = np.array([[0.0], [1.0], [1.0], [2.0], [3.0]])
    _grid, out = resample_uniform(t, q, 100.0, method="linear")
    np.testing.assert_allclose(out[:, 0], [0, 1, 2, 3])


def _feed(seg: Segmenter, t: np.ndarray, q: np.ndarray) -> list:
    out = []
    for k in range(len(t)):
        out += seg.push(float(t[k]), q[k])
    return out + seg.finish()


def test_gap_segmentation_and_short_segments_dropped():
    t = np.concatenate([np.arange(100) / 100, 3 + np.arange(100) / 100, [6.0, 6.01]])
    q = np.zeros((len(t), 2))
    seg = Segmenter(Segmentation("gap", gap_s=0.5, min_duration_s=0.1))
    parts = _feed(seg, t, q)
    assert [len(p.times) for p in parts] == [100, 100] and seg.dropped == 1


def test_velocity_hysteresis_keeps_a_noisy_movement_whole():
    rate = 200.0
    t = np.arange(round(3.0 * rate)) / rate
    s = np.clip((t - 1.0) / 1.0, 0, 1)
    q = (0.8 * (10 * s**3 - 15 * s**4 + 6 * s**5))[:, None]
    # sensor noise: speeds of a few 0.01 rad/s at rest
    q = q + np.random.default_rng(3).normal(0, 5e-5, q.shape)
    config = Segmentation("velocity", start_rad_s=0.1, stop_rad_s=0.03, hold_s=0.2)
    parts = _feed(Segmenter(config), t, q)
    assert len(parts) == 1
    assert 0.95 < parts[0].start_s <= 1.06 and 1.94 <= parts[0].end_s < 2.12
    assert abs(parts[0].values[-1, 0] - 0.8) < 2e-3 and abs(parts[0].values[0, 0]) < 2e-3


def test_marker_segmentation_start_stop_and_boundaries():
    seg = Segmenter(Segmentation("marker", min_duration_s=0.0))
    out = []
    for k in range(10):
        out += seg.push(k * 0.1, [k])
    out += seg.marker(1.0, "start")
    for k in range(10, 20):
        out += seg.push(k * 0.1, [k])
    out += seg.marker(2.0, "stop")
    for k in range(20, 25):
        out += seg.push(k * 0.1, [k])  # after stop: dropped
    out += seg.marker(2.5)  # a boundary starts the next
    for k in range(25, 30):
        out += seg.push(k * 0.1, [k])
    out += seg.finish()
    assert [p.values[:, 0].tolist() for p in out] == [list(range(10, 20)), list(range(25, 30))]


def test_segmentation_settings_are_checked():
    with pytest.raises(DatabaseError, match="hysteresis"):
        Segmentation("velocity", start_rad_s=0.1, stop_rad_s=0.2)
    with pytest.raises(DatabaseError, match="unknown segmentation"):
        Segmentation("speed")  # type: ignore[arg-type]
    with pytest.raises(DatabaseError, match="must be >= 0"):
        Segmentation("gap", gap_s=-1.0)
    with pytest.raises(DatabaseError, match="backwards"):
        s = Segmenter(Segmentation("gap"))
        s.push(1.0, [0.0])
        s.push(0.5, [0.0])
