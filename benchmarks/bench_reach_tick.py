"""Benchmark: the per-tick cost of gpdmp's 120 Hz reaching controller.

The tick budget at 120 Hz is 8.33 ms. This script runs whole reaches (search,
servo, estimate, check, reach with goal changes, grasp, return) and reports the
controller's own work per tick (median, 99th percentile, max), in wall-clock
time and in the thread's CPU time (on a shared machine the wall-clock tail holds
the time the OS gave to other processes):

1. ``kinematic``: :class:`gpdmp.robot.hoap3.KinematicRobot` and a known target
   (no images), static and moving targets; all ticks, the REACH ticks, and the
   ticks that queried the skill for a new goal.
1b. ``panda``: the same on a 7-joint arm, the Franka Panda (``load_arm("panda")``,
   no head: the controller goes straight to ESTIMATE), with a skill learned from
   32 synthetic demonstrations (inverse kinematics of a 4 x 4 x 2 grid of
   targets, minimum-jerk joint paths of 1.5 s). Aim: median <= 0.5 ms.
2. ``mujoco + vision``: :class:`gpdmp.sim.MujocoRobot` with rendered stereo
   images and :class:`gpdmp.reach.controller.StereoEstimator` (detection and
   triangulation); the estimator (rendering, vision) and the physics step are
   timed separately from the controller.
3. Side by side with the peers, the two parts of a tick that a peer library
   would do instead: one DMP step (gpdmp ``DMPRunner.step`` vs
   movement_primitives ``DMP.step`` and pydmps ``DMPs_discrete.step``, 4 joints,
   25 basis functions, at 120 Hz) and the goal-change query (gpdmp
   ``Skill.query``: GP mean and deviation of 105 parameters plus a ready DMP,
   vs scikit-learn's ``GaussianProcessRegressor.predict`` of the same 105
   outputs with its deviation, without building a DMP). Ratios are peer / gpdmp.

Run: ``.venv/bin/python benchmarks/bench_reach_tick.py [--runs 6] [--no-sim] [--panda-only]``
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from datetime import UTC, datetime  # noqa: E402

import numpy as np  # noqa: E402

from gpdmp.learning.database import Demonstration  # noqa: E402
from gpdmp.learning.skill import Skill  # noqa: E402
from gpdmp.reach.controller import (  # noqa: E402
    KnownTargetEstimator,
    Phase,
    ReachController,
    StereoEstimator,
    TargetPath,
)
from gpdmp.robot.hoap3 import HOAP3, KinematicRobot  # noqa: E402

KIN = HOAP3()
Q0 = np.array(KIN.initial_posture_rad)
DT = 1.0 / 120.0


def demonstrations(seed: int = 0, joint_noise_rad: float = 0.03) -> list[Demonstration]:
    """Synthetic demonstrations on a 5 cm grid (as in tests/test_reach.py; ``--synthetic``)."""
    rng = np.random.default_rng(seed)
    grid = np.array(
        [
            [x, y, z]
            for x in np.linspace(0.14, 0.20, 4)
            for y in np.linspace(-0.22, -0.06, 5)
            for z in np.linspace(0.0, 0.08, 3)
        ]
    )
    goals = KIN.inverse_kinematics(grid, strict=False)
    ok = np.linalg.norm(KIN.forward_kinematics(goals) - grid, axis=1) < 1e-4
    hand0 = KIN.forward_kinematics(Q0)
    out = []
    for g in goals[ok]:
        g = g + rng.normal(0.0, joint_noise_rad, 4)
        duration = (0.8 + 1.5 * np.linalg.norm(KIN.forward_kinematics(g) - hand0)) * rng.uniform(
            0.9, 1.1
        )
        s = np.linspace(0.0, 1.0, round(duration / DT) + 1)[:, None]
        mj = 10 * s**3 - 15 * s**4 + 6 * s**5
        bump = 6.4 * rng.uniform(0.7, 1.3) * (s * (1 - s)) ** 3 * np.array([1.0, -1.0, 0.5, 0.8])
        q = Q0 + (g - Q0) * mj + bump
        out.append(
            Demonstration(
                q,
                rate_hz=120.0,
                joint_names=KIN.joint_names,
                endpoint=KIN.forward_kinematics(q[-1]),
            )
        )
    return out


def stats_ms(a: np.ndarray) -> tuple[float, float, float]:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return (float("nan"),) * 3
    return (np.median(a) * 1e3, np.percentile(a, 99) * 1e3, a.max() * 1e3)


def row(name: str, samples: np.ndarray) -> str:
    med, p99, mx = stats_ms(samples)
    return f"| {name:44s} | {len(samples):6d} | {med:8.3f} | {p99:8.3f} | {mx:8.3f} |"


HEADER = (
    f"| {'per-tick work (ms)':44s} | {'ticks':>6s} | {'median':>8s} | {'p99':>8s} | {'max':>8s} |\n"
    f"|{'-' * 46}|{'-' * 8}|{'-' * 10}|{'-' * 10}|{'-' * 10}|"
)


def targets_in(skill: Skill, n: int, seed: int) -> np.ndarray:
    """Targets well inside the learned workspace (at least 2 cm from its surface)."""
    pts = skill.workspace.sample(50 * n, seed=seed)
    return pts[skill.workspace.signed_distance(pts) < -0.02][:n]


def moved_end(skill: Skill, start: np.ndarray) -> np.ndarray | None:
    """A point 5.4-5.8 cm from ``start`` that is still well inside the workspace."""
    for offset in ([0.0, 0.05, 0.02], [0.0, -0.05, 0.02], [0.0, 0.05, -0.02], [0.0, -0.05, -0.02],
                   [0.02, 0.0, 0.05], [0.02, 0.0, -0.05]):  # fmt: skip
        end = start + np.array(offset)
        if float(skill.workspace.signed_distance(end)) < -0.02:
            return end
    return None


def gp_error_mm(skill: Skill, target: np.ndarray) -> float:
    """The skill's own error at ``target``: forward kinematics of the predicted goal - target."""
    return (
        float(np.linalg.norm(KIN.forward_kinematics(skill.query(target).dmp.goal) - target)) * 1e3
    )


def kinematic_runs(skill: Skill, runs: int) -> dict[str, list[np.ndarray]]:
    """Static and moving reaches on the kinematic robot; per-tick samples by category."""
    out: dict[str, list[np.ndarray]] = {
        k: [] for k in ("all", "all_cpu", "reach", "reach_cpu", "goal", "goal_cpu")
    }
    errors: dict[str, list[tuple[float, float]]] = {"static": [], "moving": []}
    for i, target in enumerate(targets_in(skill, runs, seed=11)):
        end = moved_end(skill, target) if i % 2 else None
        if end is None:
            path, kind, final = TargetPath.static(target), "static", target
        else:  # 5.4-5.8 cm while the arm moves (the reach starts at about 0.2 s)
            path, kind, final = TargetPath([0.5, 1.1], [target, end]), "moving", end
        robot = KinematicRobot()
        ctl = ReachController(robot, skill, KnownTargetEstimator(path))
        res = ctl.run()
        if res.success:
            errors[kind].append((res.final_error_m * 1e3, gp_error_mm(skill, final)))
        log = ctl.log
        reach = log.phase == int(Phase.REACH)
        goal_ticks = np.array(
            [e["tick"] for e in log.events if e.get("event") == "goal_change"], dtype=int
        )
        goal = np.zeros(len(log), bool)
        goal[goal_ticks] = True
        out["all"].append(log.control_s)
        out["all_cpu"].append(log.control_cpu_s)
        out["reach"].append(log.control_s[reach & ~goal])
        out["reach_cpu"].append(log.control_cpu_s[reach & ~goal])
        out["goal"].append(log.control_s[goal])
        out["goal_cpu"].append(log.control_cpu_s[goal])
    out["errors"] = errors  # type: ignore[assignment]
    return out


def panda_skill() -> tuple[object, Skill, np.ndarray]:
    """The Panda and a skill from 32 synthetic reaches (IK of a grid + minimum-jerk paths)."""
    from gpdmp.core.dmp import minimum_jerk
    from gpdmp.robot.arm import load_arm

    arm = load_arm("panda")
    q0 = np.asarray(arm.initial_posture_rad, dtype=float)
    centre = arm.forward_kinematics(q0) + np.array([0.05, 0.0, -0.10])
    u = np.linspace(-0.08, 0.08, 4)
    targets = np.array([centre + np.array([x, y, z]) for x in (-0.04, 0.04) for y in u for z in u])
    n = 180  # 1.5 s at 120 Hz
    s = minimum_jerk(np.arange(n + 1) / n)[:, None]
    demos = []
    for p in targets:
        q = q0 + s * (arm.inverse_kinematics(p, q0) - q0)
        demos.append(Demonstration(q, rate_hz=120.0, joint_names=arm.joint_names,
                                   endpoint=arm.forward_kinematics(q[-1])))  # fmt: skip
    skill = Skill.from_demonstrations(demos, dmp_options={"integrator": "euler"})
    return arm, skill, targets


def panda_runs(runs: int) -> dict[str, list[np.ndarray]]:
    """Static and moving reaches of the Panda on a KinematicRobot; per-tick samples."""
    arm, skill, targets = panda_skill()
    out: dict[str, list[np.ndarray]] = {
        k: [] for k in ("all", "all_cpu", "reach", "reach_cpu", "goal", "goal_cpu")
    }
    errors: list[float] = []
    rng = np.random.default_rng(5)
    lo, hi = targets.min(axis=0) + 0.01, targets.max(axis=0) - 0.01
    done = 0
    while done < runs:
        target = rng.uniform(lo, hi)
        end = target + np.array([0.0, 0.03, 0.0]) if done % 2 else target
        if not (np.all(skill.contains(np.linspace(target, end, 6)))):
            continue  # (the learned workspace has holes between its ellipsoids)
        path = TargetPath([0.5, 1.1], [target, end])
        ctl = ReachController(KinematicRobot(arm), skill, KnownTargetEstimator(path))
        res = ctl.run()
        done += 1
        if res.success:
            errors.append(res.final_error_m * 1e3)
        log = ctl.log
        reach = log.phase == int(Phase.REACH)
        goal_ticks = np.array(
            [e["tick"] for e in log.events if e.get("event") == "goal_change"], dtype=int
        )
        goal = np.zeros(len(log), bool)
        goal[goal_ticks] = True
        out["all"].append(log.control_s)
        out["all_cpu"].append(log.control_cpu_s)
        out["reach"].append(log.control_s[reach & ~goal])
        out["reach_cpu"].append(log.control_cpu_s[reach & ~goal])
        out["goal"].append(log.control_s[goal])
        out["goal_cpu"].append(log.control_cpu_s[goal])
    out["errors"] = errors  # type: ignore[assignment]
    return out


def print_panda(runs: int) -> None:
    t0 = time.perf_counter()
    res = panda_runs(runs)
    print(f"## 1b. Panda (7 joints, no head) on a KinematicRobot + known target "
          f"({runs} reaches, half moving 3 cm; {time.perf_counter() - t0:.1f} s with learning)\n")  # fmt: skip
    print(HEADER)
    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in res.items() if k != "errors"}
    print(row("all ticks, wall clock", cat["all"]))
    print(row("all ticks, thread CPU", cat["all_cpu"]))
    print(row("REACH ticks without a goal change, wall", cat["reach"]))
    print(row("REACH ticks without a goal change, CPU", cat["reach_cpu"]))
    print(row("ticks with a goal change (skill query), wall", cat["goal"]))
    print(row("ticks with a goal change (skill query), CPU", cat["goal_cpu"]))
    errs = res["errors"]  # type: ignore[index]
    print(f"\nfinal hand error, mm: {', '.join(f'{e:.2f}' for e in errs)}")  # type: ignore[union-attr]


class TimedEstimator(StereoEstimator):
    """A StereoEstimator that keeps the image and vision time of every call."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.images: list[float] = []
        self.vision: list[float] = []

    def estimate(self, robot):  # type: ignore[no-untyped-def]
        p = super().estimate(robot)
        self.images.append(self.image_time_s)
        self.vision.append(self.locate_time_s)
        return p


def sim_runs(skill: Skill) -> dict[str, np.ndarray]:
    from gpdmp.perception import VisionErrorModel
    from gpdmp.sim import MujocoRobot

    rig = VisionErrorModel.perfect().rig(KIN)
    samples: dict[str, list[float]] = {
        k: [] for k in ("control", "control_cpu", "images", "vision", "physics")
    }
    errors = []
    target = targets_in(skill, 1, seed=5)[0]
    end = moved_end(skill, target)
    paths = [(TargetPath.static(target), target)]
    if end is not None:
        paths.append((TargetPath([0.6, 1.2], [target, end]), end))
    for path, final in paths:
        robot = MujocoRobot()
        try:
            robot.set_ball_path(path.position)
            est = TimedEstimator(rig, kinematics=KIN, truth=lambda r: r.ball_position())
            ctl = ReachController(robot, skill, est)
            while not ctl.finished:
                ctl.step()
                t0 = time.perf_counter()
                robot.wait_tick()
                samples["physics"].append(time.perf_counter() - t0)
            out = ctl._make_outcome()
            if out.success:
                errors.append((out.final_error_m * 1e3, gp_error_mm(skill, final)))
        finally:
            robot.close()
        samples["control"].extend(ctl.log.control_s.tolist())
        samples["control_cpu"].extend(ctl.log.control_cpu_s.tolist())
        samples["images"].extend(est.images)
        samples["vision"].extend(est.vision)
    res = {k: np.array(v) for k, v in samples.items()}
    res["errors"] = errors  # type: ignore[assignment]
    return res


def median_time(fn, n: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def dmp_step_peers(n_steps: int = 240, repeats: int = 30) -> dict[str, float]:
    """Seconds per DMP step at 120 Hz, 4 joints, 25 basis functions."""
    from gpdmp.core.dmp import DMP

    t = np.arange(n_steps) * DT
    s = (t / t[-1])[:, None]
    demo = Q0 + (np.array([0.9, -0.3, -0.15, -1.0]) - Q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    out: dict[str, float] = {}
    dmp = DMP.fit(demo, DT, 25, integrator="euler")

    def gp_loop() -> None:
        r = dmp.runner(DT, integrator="euler", goal_filter="second")
        for _ in range(n_steps):
            r.step()

    out["gpdmp DMPRunner.step (euler, goal filter)"] = median_time(gp_loop, repeats) / n_steps
    try:
        from movement_primitives.dmp import DMP as MPDMP

        d = MPDMP(4, execution_time=t[-1], dt=DT, n_weights_per_dim=25)
        d.imitate(t, demo)
        d.configure(start_y=demo[0], goal_y=demo[-1])

        def mp_loop() -> None:
            y, yd = demo[0].copy(), np.zeros(4)
            d.reset()
            for _ in range(n_steps):
                y, yd = d.step(y, yd)

        out["movement_primitives DMP.step (rk4-cython)"] = median_time(mp_loop, repeats) / n_steps
    except ImportError:  # pragma: no cover - optional peer
        pass
    try:
        import pydmps

        p = pydmps.dmp_discrete.DMPs_discrete(n_dmps=4, n_bfs=25, dt=1.0 / n_steps)
        p.imitate_path(y_des=demo.T.copy())

        def pd_loop() -> None:
            p.reset_state()
            for _ in range(n_steps):
                p.step()

        out["pydmps DMPs_discrete.step"] = median_time(pd_loop, repeats) / n_steps
    except ImportError:  # pragma: no cover - optional peer
        pass
    return out


def query_peers(skill: Skill, demos: list[Demonstration], repeats: int = 300) -> dict[str, float]:
    """Seconds per goal-change query (one 3-D target -> 105 parameters with deviation)."""
    targets = targets_in(skill, 20, seed=3)
    out: dict[str, float] = {}
    k = [0]

    def ours() -> None:
        skill.query(targets[k[0] % len(targets)])
        k[0] += 1

    out["gpdmp Skill.query (mean + std + DMP)"] = median_time(ours, repeats)
    try:
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        x = skill.queries
        y = skill.parameters
        # prediction time does not depend on the hyperparameters: fix them (no optimizer)
        gpr = GaussianProcessRegressor(
            ConstantKernel(1.0) * RBF([0.06, 0.08, 0.1]) + WhiteKernel(1e-3),
            normalize_y=True,
            optimizer=None,
        ).fit(x, y)

        def theirs() -> None:
            gpr.predict(targets[k[0] % len(targets)][None, :], return_std=True)
            k[0] += 1

        out["scikit-learn GPR.predict (mean + std)"] = median_time(theirs, repeats)
    except ImportError:  # pragma: no cover - optional peer
        pass
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=6, help="kinematic reaches (half moving)")
    ap.add_argument("--no-sim", action="store_true", help="skip the MuJoCo + vision runs")
    ap.add_argument(
        "--synthetic", action="store_true", help="the tests' small demonstration set instead"
    )
    ap.add_argument("--panda-only", action="store_true", help="only the 7-joint Panda section")
    args = ap.parse_args()

    print(f"# bench_reach_tick  {datetime.now(UTC):%Y-%m-%d %H:%M} UTC")
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, numpy {np.__version__}, "
          f"load average {os.getloadavg()[0]:.1f}")  # fmt: skip
    if args.panda_only:
        print()
        print_panda(args.runs)
        return
    t0 = time.perf_counter()
    if args.synthetic:
        demos, source = demonstrations(), "synthetic 5 cm grid (tests/test_reach.py)"
    else:
        from gpdmp.teach.hoap3 import teach_paper_set

        demos, source = list(teach_paper_set(seed=0).demonstrations), "gpdmp.teach.hoap3 paper set"
    skill = Skill.from_demonstrations(demos, dmp_options={"integrator": "euler"})
    print(f"# skill: {skill.n_demos} demonstrations ({source}), taught and fitted in "
          f"{time.perf_counter() - t0:.1f} s; tick budget 8.333 ms\n")  # fmt: skip

    kin = kinematic_runs(skill, args.runs)
    print("## 1. KinematicRobot + known target (no images)\n")
    print(HEADER)
    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in kin.items() if k != "errors"}
    print(row("all ticks, wall clock", cat["all"]))
    print(row("all ticks, thread CPU", cat["all_cpu"]))
    print(row("REACH ticks without a goal change, wall", cat["reach"]))
    print(row("REACH ticks without a goal change, CPU", cat["reach_cpu"]))
    print(row("ticks with a goal change (skill query), wall", cat["goal"]))
    print(row("ticks with a goal change (skill query), CPU", cat["goal_cpu"]))
    err = kin["errors"]  # type: ignore[index]
    print("\nfinal hand error vs the skill's own (GP) error at the final target, mm:")
    for kind in ("static", "moving"):
        pairs = ", ".join(f"{a:.2f} (GP {b:.2f})" for a, b in err[kind])
        print(f"  {kind}: {pairs}")

    print()
    print_panda(args.runs)

    if not args.no_sim:
        sim = sim_runs(skill)
        print("\n## 2. MujocoRobot + rendered stereo images + StereoEstimator (perfect cameras)\n")
        print(HEADER)
        print(row("controller, wall (no vision, no physics)", sim["control"]))
        print(row("controller, thread CPU", sim["control_cpu"]))
        print(row("grab_images: render 2 x 320x240", sim["images"]))
        print(row("vision: detect + triangulate", sim["vision"]))
        print(row("physics: wait_tick (10 MuJoCo steps)", sim["physics"]))
        pairs = ", ".join(f"{a:.2f} (GP {b:.2f})" for a, b in sim["errors"])  # type: ignore[union-attr]
        print(f"\nfinal hand error, static then moving 5.4 cm, mm: {pairs}")

    print("\n## 3. The peers' share of a tick\n")
    print(f"| {'call':46s} | {'us':>9s} | {'peer / gpdmp':>12s} |")
    print(f"|{'-' * 48}|{'-' * 11}|{'-' * 14}|")
    for table in (dmp_step_peers(), query_peers(skill, demos)):
        base = next(iter(table.values()))
        for name, sec in table.items():
            print(f"| {name:46s} | {sec * 1e6:9.1f} | {sec / base:12.1f} |")


if __name__ == "__main__":
    main()
