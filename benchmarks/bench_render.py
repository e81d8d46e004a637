"""Benchmark: the simulated HOAP-3's stereo rendering and physics, against the 120 Hz budget.

Measures, in one run and on this machine's off-screen OpenGL (``MUJOCO_GL``,
default EGL through Mesa):

* ``grab_images()``: one stereo pair of 320 x 240 RGB images from the eyes, as
  the vision loop calls it; with and without 4x multisampling;
* the same two renders of a one-sphere scene (the "peer" rows): with our
  render settings (no shadow map, no multisampling) it is the floor cost of
  ``mujoco.Renderer`` on this machine; with MuJoCo's defaults (4096 shadow
  map, 4x multisampling) it is what a naive model costs in software GL;
* ``wait_tick()``: one 1/120 s control tick (10 physics steps of 1/1200 s);
* a full vision-in-the-loop tick: ``wait_tick()`` + ``grab_images()``;
* one third-person ``render("view")`` at 480 x 360 (for GIFs).

Ratios are budget / time: how many times per control period (1/120 s) the
operation fits, so > 1 means it keeps up with 120 Hz. Wall times depend on
what else runs on the machine (Mesa's llvmpipe rasterises on every core); the
CPU-time column (all threads of this process) is steadier.

A second table measures servo tracking (accuracy, not speed): 1.5 s
minimum-jerk reaches at 120 Hz from the initial posture to inverse-kinematics
solutions of a 5 cm grid of reachable plate points, for the default servo and
for two variants (gravity compensation on; reference not interpolated).

Run: ``.venv/bin/python benchmarks/bench_render.py [--repeats 200]``
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from datetime import UTC, datetime

import numpy as np

from gpdmp.sim import MujocoRobot, SceneConfig  # sets MUJOCO_GL, then imports mujoco

BUDGET_S = 1.0 / 120.0


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 5) -> tuple[float, float]:
    """Median wall time (s) of ``fn`` over ``repeats`` calls after ``warmup`` calls, and the
    mean CPU time (s, all threads of this process, including Mesa's rasteriser threads)."""
    for _ in range(warmup):
        fn()
    times = []
    cpu0 = time.process_time()
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    cpu = (time.process_time() - cpu0) / repeats
    return statistics.median(times), cpu


def bare_scene_pair(defaults: bool) -> Callable[[], object]:
    """Two renders of a one-sphere scene: MuJoCo's defaults (shadow map, 4x MSAA) or ours."""
    import mujoco

    quality = "" if defaults else '<quality shadowsize="0" offsamples="0"/>'
    shadow = "true" if defaults else "false"
    xml = f"""<mujoco><visual><global offwidth="320" offheight="240"/>{quality}</visual><worldbody>
      <light pos="0 0 1" castshadow="{shadow}"/><geom type="sphere" size="0.02" rgba="1 0 0 1"/>
      <camera name="a" pos="0.03 0 0.4"/><camera name="b" pos="-0.03 0 0.4"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, 240, 320)

    def pair() -> None:
        for cam in ("a", "b"):
            renderer.update_scene(data, camera=cam)
            renderer.render()

    return pair


def main() -> None:
    import mujoco

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    n = args.repeats

    sim = MujocoRobot()
    ball = np.array([0.15, -0.12, 0.02])
    sim.set_ball(ball)
    sim.look_at(ball, teleport=True)
    sim_aa = MujocoRobot(scene=SceneConfig(antialias_samples=4))
    sim_aa.set_ball(ball)
    sim_aa.look_at(ball, teleport=True)
    q_target = sim.kinematics.inverse_kinematics(ball)

    def tick() -> None:
        sim.command_arm(q_target)
        sim.wait_tick()

    def vision_tick() -> None:
        tick()
        sim.grab_images()

    rows = [
        ("stereo pair 2 x 320x240 (gpdmp grab_images)", median_time(sim.grab_images, n)),
        ("stereo pair, 4x multisampling", median_time(sim_aa.grab_images, max(n // 4, 10))),
        ("stereo pair, one-sphere scene, our settings", median_time(bare_scene_pair(False), n)),
        ("stereo pair, one-sphere scene, MuJoCo defaults", median_time(bare_scene_pair(True), 10)),
        ("control tick wait_tick() (10 x 1/1200 s)", median_time(tick, n)),
        ("tick + stereo pair (vision in the loop)", median_time(vision_tick, n)),
        ("third-person render 480x360", median_time(lambda: sim.render("view"), max(n // 4, 10))),
    ]
    print(
        f"# bench_render  {datetime.now(UTC):%Y-%m-%d %H:%M} UTC  {platform.processor() or platform.machine()}"
    )
    print(
        f"# MUJOCO_GL={os.environ.get('MUJOCO_GL')}  mujoco {mujoco.__version__}  cores={os.cpu_count()}"
    )
    print(f"# repeats={n} (median); budget = 1/120 s = {BUDGET_S * 1e3:.2f} ms")
    print(
        f"# load average {os.getloadavg()[0]:.1f}: wall times grow with other jobs, CPU times much less"
    )
    print(
        f"| {'operation':<46} | {'wall ms':>7} | {'per s':>7} | {'budget/time':>11} | {'CPU ms':>7} |"
    )
    print(f"|{'-' * 48}|{'-' * 9}|{'-' * 9}|{'-' * 13}|{'-' * 9}|")
    for name, (t, cpu) in rows:
        print(
            f"| {name:<46} | {t * 1e3:7.2f} | {1 / t:7.0f} | {BUDGET_S / t:11.2f} | {cpu * 1e3:7.2f} |"
        )
    sim.close()
    sim_aa.close()
    tracking_table()


def minimum_jerk(q0: np.ndarray, q1: np.ndarray, duration_s: float, rate_hz: float) -> np.ndarray:
    n = round(duration_s * rate_hz)
    s = np.arange(1, n + 1) / n
    return q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]


def tracking_table() -> None:
    from gpdmp.errors import RobotError
    from gpdmp.sim import ServoConfig

    xs, ys = np.meshgrid([0.10, 0.15, 0.20, 0.25], [-0.25, -0.20, -0.15, -0.10, -0.05])
    grid = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.02)])
    variants = [
        ("default (PD + velocity feed-forward)", ServoConfig(), True),
        ("gravity compensation on", ServoConfig(gravity_compensation=True), True),
        ("reference not interpolated", ServoConfig(), False),
    ]
    print()
    print("# tracking of 1.5 s minimum-jerk reaches at 120 Hz (+0.25 s hold)")
    print(
        f"| {'servo':<38} | {'reaches':>7} | {'max err deg':>11} | {'rms err deg':>11} | {'hand end mm':>11} |"
    )
    print(f"|{'-' * 40}|{'-' * 9}|{'-' * 13}|{'-' * 13}|{'-' * 13}|")
    for name, servo, interp in variants:
        sim = MujocoRobot(servo=servo, interpolate=interp)
        errs, ends = [], []
        for target in grid:
            try:
                q1 = sim.kinematics.inverse_kinematics(target)
            except RobotError:
                continue
            sim.reset()
            reach = minimum_jerk(sim.read_arm(), q1, 1.5, sim.control_rate_hz)
            traj = np.vstack([reach, np.repeat(q1[None], 30, axis=0)])
            errs.append(sim.play(traj) - traj)
            ends.append(np.linalg.norm(sim.hand_position() - target))
        e = np.degrees(np.concatenate(errs))
        print(
            f"| {name:<38} | {len(errs):7d} | {np.abs(e).max():11.3f} | {np.sqrt((e**2).mean()):11.3f} "
            f"| {1e3 * max(ends):11.2f} |"
        )
        sim.close()


if __name__ == "__main__":
    main()
