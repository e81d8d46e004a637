"""Streaming import benchmark: a 100-episode LeRobot dataset and a 10-minute 500 Hz ROS 2 bag.

Writes both (LeRobot v3 with :func:`gpdmp.formats.write_lerobot`, the bag with
rosbags' Writer, MCAP or SQLite3), then imports each with ``gpdmp db import`` in a
fresh subprocess and prints, per source: demonstrations, wall time, throughput
(demonstrations/s and samples/s) and the child's peak resident memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss`` in the child) next to the peak of a child
that only imports the same modules (the baseline), so the difference is what
the import itself needed. Run it at two sizes (``--scale 0.5`` and ``1``) to see
that the peak does not grow with the dataset (bounded memory).

Usage::

    python benchmarks/bench_import.py [--episodes 100] [--minutes 10] [--rate 500]
        [--storage mcap|sqlite3] [--scale 1.0] [--workdir DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

N_JOINTS = 7
NAMES = [f"joint{i + 1}" for i in range(N_JOINTS)]


def _reach(t: np.ndarray, q0: np.ndarray, g: np.ndarray, duration: float) -> np.ndarray:
    s = np.clip(t / duration, 0.0, 1.0)[:, None]
    return q0 + (g - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def make_lerobot(folder: Path, episodes: int, fps: int = 50, seconds: float = 30.0) -> int:
    from gpdmp.formats import write_lerobot
    from gpdmp.learning.database import Demonstration

    rng = np.random.default_rng(0)
    t = np.arange(round(seconds * fps) + 1) / fps

    def demos():
        for _ in range(episodes):
            g = rng.uniform(-1.0, 1.0, N_JOINTS)
            q = _reach(t, np.zeros(N_JOINTS), g, seconds * 0.8) + rng.normal(0, 1e-4, (len(t), 1))
            yield Demonstration(q, rate_hz=fps, joint_names=NAMES, endpoint=g[:3] * 0.3,
                                robot="bench", task="reach")  # fmt: skip

    write_lerobot(demos(), folder)
    return episodes * len(t)


def make_bag(folder: Path, minutes: float, rate: float, storage: str) -> int:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    js_t = ts.types["sensor_msgs/msg/JointState"]
    header_t = ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    rng = np.random.default_rng(1)
    n = round(minutes * 60 * rate)
    period = 3.0  # one reach every 3 s: 1 s rest, 1.5 s movement, 0.5 s rest
    q_prev = np.zeros(N_JOINTS)
    goal = rng.uniform(-1, 1, N_JOINTS)
    empty = np.zeros(0)
    with Writer(folder, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection("/joint_states", js_t.__msgtype__, typestore=ts)
        for k in range(n):
            t = k / rate
            phase = t % period
            if k and phase < 1.0 / rate:
                q_prev, goal = goal, rng.uniform(-1, 1, N_JOINTS)
            q = _reach(np.array([phase - 1.0]), q_prev, goal, 1.5)[0]
            stamp = 1_700_000_000 * 10**9 + round(t * 1e9 + rng.uniform(-0.1, 0.1) * 1e9 / rate)
            msg = js_t(
                header=header_t(
                    stamp=time_t(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=""
                ),
                name=NAMES,
                position=q,
                velocity=empty,
                effort=empty,
            )
            w.write(conn, stamp, ts.serialize_cdr(msg, js_t.__msgtype__))
    return n


_CHILD = """
import resource, sys, time
{imports}
took = 0.0
if {run}:
    from gpdmp.apps.cli import main
    start = time.perf_counter()
    main({args!r}, standalone_mode=False)
    took = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(f"BENCH {{took:.3f}} {{peak}}", file=sys.stderr)
"""


def _child(args: list[str], run: bool, imports: str) -> tuple[float, float]:
    """(seconds, its own peak RSS in MiB) of a fresh interpreter running ``gpdmp ARGS``."""
    code = _CHILD.format(imports=imports, run=run, args=args)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"child failed: {proc.stderr.strip()[-2000:]}")
    line = next(x for x in proc.stderr.splitlines() if x.startswith("BENCH"))
    _, took, peak_kib = line.split()
    if proc.stdout.strip():
        print("   ", proc.stdout.strip().splitlines()[0])
    return float(took), int(peak_kib) / 1024.0  # Linux: ru_maxrss in KiB


def measure(label: str, args: list[str], imports: str, samples: int, db: Path) -> None:
    # each in its own interpreter: the baseline (the modules only), then the import
    _, base = _child([], False, imports)
    took, peak = _child(args, True, imports)
    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase.open(db, readonly=True) as d:
        n = len(d)
    print(
        f"{label}: {n} demonstrations from {samples} samples in {took:.2f} s = "
        f"{n / took:.1f} demonstrations/s ({samples / took / 1e3:.0f} k samples/s, both passes); "
        f"peak RSS {peak:.0f} MiB (baseline {base:.0f} MiB, import +{peak - base:.0f} MiB)"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=500.0)
    p.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    p.add_argument("--scale", type=float, default=1.0, help="Multiply both sizes (memory check).")
    p.add_argument("--workdir", default=None)
    a = p.parse_args()
    work = Path(a.workdir or tempfile.mkdtemp(prefix="gpdmp-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        episodes = max(1, round(a.episodes * a.scale))
        minutes = a.minutes * a.scale
        t0 = time.perf_counter()
        frames = make_lerobot(work / "lerobot", episodes)
        print(f"wrote a LeRobot v3 dataset: {episodes} episodes, {frames} frames x {N_JOINTS} joints "
              f"({time.perf_counter() - t0:.1f} s)")  # fmt: skip
        t0 = time.perf_counter()
        msgs = make_bag(work / "bag", minutes, a.rate, a.storage)
        print(f"wrote a {minutes:g}-minute {a.storage} bag: {msgs} JointState messages at "
              f"{a.rate:g} Hz ({time.perf_counter() - t0:.1f} s)")  # fmt: skip
        db1 = work / "lerobot.sqlite"
        measure(
            "LeRobot",
            ["db", "import", "--db", str(db1), "--in", str(work / "lerobot"),
             "--endpoint", "observation.endpoint", "--no-progress"],
            "import gpdmp.apps.cli, gpdmp.formats.lerobot, pyarrow.parquet",
            frames,
            db1,
        )  # fmt: skip
        db2 = work / "bag.sqlite"
        measure(
            "rosbag",
            ["db", "import", "--db", str(db2), "--in", str(work / "bag"), "--joints",
             ",".join(NAMES), "--segment", "velocity", "--rate", str(a.rate), "--no-progress"],
            "import gpdmp.apps.cli, gpdmp.formats.rosbag, rosbags.highlevel",
            msgs,
            db2,
        )  # fmt: skip
    finally:
        if a.workdir is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
