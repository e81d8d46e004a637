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
operation fits, so > 1 means it keeps up with 120 Hz.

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


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 5) -> float:
    """Median wall time (s) of ``fn`` over ``repeats`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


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
    print(f"| {'operation':<46} | {'ms':>7} | {'per s':>7} | {'budget/time':>11} |")
    print(f"|{'-' * 48}|{'-' * 9}|{'-' * 9}|{'-' * 13}|")
    for name, t in rows:
        print(f"| {name:<46} | {t * 1e3:7.2f} | {1 / t:7.0f} | {BUDGET_S / t:11.2f} |")
    sim.close()
    sim_aa.close()


if __name__ == "__main__":
    main()
