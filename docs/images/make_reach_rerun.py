"""Draw docs/images/reach-rerun.png: a reach as its Rerun recording (.rrd) holds it.

The reach (HOAP-3 kinematic robot, a ball moving during the reach, a skill
learned from a small synthetic demonstration set) is logged with
:func:`gpdmp.apps.viz.log_reach`; the picture is drawn only from what
:func:`gpdmp.apps.viz.read_rrd` reads back from the file.

Run from the repository root (needs ``pip install gpdmp[viz]``)::

    PYTHONPATH=src python docs/images/make_reach_rerun.py [--rrd reach.rrd]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))


def record(path_rrd: Path) -> None:
    from test_reach import make_demonstrations

    from gpdmp.reach.controller import KnownTargetEstimator, ReachController, TargetPath
    from gpdmp.robot.hoap3 import HOAP3, KinematicRobot
    from gpdmp.learning.skill import Skill
    from gpdmp.apps.viz import goal_answers, log_reach

    skill = Skill.from_demonstrations(
        make_demonstrations(), dmp_options={"integrator": "euler"}, gp_options={"n_restarts": 0}
    )
    # the ball rolls 4 cm sideways while the arm reaches (the goal follows it)
    ball = TargetPath(
        [0.0, 0.5, 1.3], [[0.17, -0.11, 0.04], [0.17, -0.11, 0.04], [0.17, -0.15, 0.03]]
    )
    ctl = ReachController(
        KinematicRobot(), skill, KnownTargetEstimator(ball, noise_std_m=0.002, seed=1)
    )
    outcome = ctl.run()
    print(outcome)
    log_reach(ctl.log, HOAP3(), path_rrd, skill_answer=goal_answers(ctl.log, skill))


def ellipsoid_surface(centre, half, quat_xyzw, n=24):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2))
    unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = (unit * half) @ Rotation.from_quat(quat_xyzw).as_matrix().T + centre
    return pts[..., 0], pts[..., 1], pts[..., 2]


def draw(path_rrd: Path, path_png: Path) -> None:
    from gpdmp.apps.viz import read_rrd

    data = read_rrd(path_rrd)
    arm = data["world/arm"]
    strips = np.stack([s[0] for s in arm.values("LineStrips3D:strips")])
    executed = data["world/paths/executed"].static["LineStrips3D:strips"][0]
    planned = data["world/paths/planned"].static["LineStrips3D:strips"][0]
    true = data["world/ball/true"]
    true_xyz = np.stack([p[0] for p in true.values("Points3D:positions")])
    filt = data["world/ball/filtered"]
    filt_xyz = np.stack([p[0] for p in filt.values("Points3D:positions")])
    ell = data["world/goal/deviation"]
    err = data["plots/hand_error_m"]
    err_mm = 1e3 * np.array([v[0] for v in err.values("Scalars:scalars")])

    fig = plt.figure(figsize=(12.5, 4.4), dpi=80)
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    # the arm from the start to the grasp (phase changes are in the recording's events)
    events = data["events"]
    texts = [str(t[0]) for t in events.values("TextLog:text")]
    grasp = [t for t, text in zip(events.time_s, texts, strict=True) if "GRASP" in text]
    t_grasp = grasp[0] if grasp else arm.time_s[-1]
    start = [t for t, text in zip(events.time_s, texts, strict=True) if "REACH" in text]
    t_reach = start[0] if start else 0.0
    picks = np.searchsorted(arm.time_s, t_reach + (t_grasp - t_reach) * np.array([0, 0.4, 0.6, 1]))
    for i, k in enumerate(picks):
        shade = 0.75 - 0.6 * i / (len(picks) - 1)
        ax.plot(*strips[k].T, "-o", color=(shade, shade, shade + 0.15), ms=3, lw=2)
        ax.text(*strips[k, -1], f" {arm.time_s[k]:.1f} s", fontsize=7)
    ax.plot(*planned.T, color="tab:orange", lw=1.5, label="planned (commanded) hand")
    ax.plot(*executed.T, color="tab:blue", lw=1, ls="--", label="executed (measured) hand")
    ax.plot(*true_xyz.T, color="tab:red", lw=3, label="ball (true)")
    ax.scatter(*true_xyz[-1], color="tab:red", s=60)
    ax.set_title("world/arm, world/paths, world/ball", fontsize=9)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.set_zlabel("z (m)", fontsize=8)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=7, loc="upper left")
    ax.view_init(elev=22, azim=-120)

    az = fig.add_subplot(1, 3, 2, projection="3d")
    centres = []
    for i in range(len(ell)):
        c = ell.values("Ellipsoids3D:centers")[i][0]
        h = ell.values("Ellipsoids3D:half_sizes")[i][0]
        q = ell.values("Ellipsoids3D:quaternions")[i][0]
        centres.append(c)
        az.plot_surface(*ellipsoid_surface(c, h, q), color="tab:purple", alpha=0.25, lw=0)
    centres = np.array(centres)
    az.plot(*centres.T, "o", color="tab:purple", ms=3, label=f"{len(ell)} GP goals, 1-sigma hand")
    az.scatter(*filt_xyz.T, s=2, color="tab:green", alpha=0.4, label="ball (filtered estimate)")
    az.plot(*true_xyz.T, color="tab:red", lw=2, label="ball (true)")
    lo, hi = centres.min(0) - 0.01, centres.max(0) + 0.01
    inside = np.all((executed >= lo) & (executed <= hi), axis=1)
    hand_in = np.where(inside[:, None], executed, np.nan)  # 3-D axes do not clip lines
    az.plot(*hand_in.T, color="tab:blue", lw=1, label="hand (executed)")
    az.set_xlim(lo[0], hi[0])
    az.set_ylim(lo[1], hi[1])
    az.set_zlim(lo[2], hi[2])
    az.set_title("world/goal/deviation (zoom at the goal)", fontsize=9)
    az.tick_params(labelsize=6)
    for axis in (az.xaxis, az.yaxis, az.zaxis, ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    az.legend(fontsize=7, loc="upper left")
    az.view_init(elev=22, azim=-120)

    ae = fig.add_subplot(1, 3, 3)
    ae.semilogy(err.time_s, err_mm, color="tab:blue")
    for t in ell.time_s:
        ae.axvline(t, color="tab:purple", lw=0.8, alpha=0.6)
    ae.axvline(t_grasp, color="k", lw=1, ls=":")
    ae.text(t_grasp, err_mm.max(), " grasp", fontsize=7, va="top")
    ae.set_xlabel("time (s)", fontsize=8)
    ae.set_ylabel("hand - ball (mm)", fontsize=8)
    ae.set_title("plots/hand_error_m (purple: goal changes)", fontsize=9)
    ae.tick_params(labelsize=7)
    ae.grid(alpha=0.3)
    fig.suptitle(f"A reach as its Rerun recording holds it ({len(arm)} ticks)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path_png, dpi=80)
    print(f"wrote {path_png} ({path_png.stat().st_size / 1024:.0f} KB)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rrd", type=Path, help="keep the recording here (default: a temp file)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "reach-rerun.png")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rrd = args.rrd or Path(tmp) / "reach.rrd"
        record(rrd)
        draw(rrd, args.out)


if __name__ == "__main__":
    main()
