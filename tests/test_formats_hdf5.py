"""HDF5 import, on robomimic-style files written with h5py."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")

from _formats_helpers import JOINTS, fk, learn_and_query, ok, one_error, reaches, stored  # noqa: E402

from gpdmp.formats import MissingDependencyError, open_reader  # noqa: E402

RATE = 20  # robomimic's control_freq


def write_robomimic(path: Path, trajectories, *, names: bool = True, times: bool = False) -> Path:
    """data/demo_i/obs/{joint_pos, eef_pos}, env_args with env_name and control_freq."""
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps(
            {"env_name": "Lift", "env_kwargs": {"control_freq": RATE}}
        )
        for i, q in enumerate(trajectories):
            demo = data.create_group(f"demo_{i}")
            obs = demo.create_group("obs")
            ds = obs.create_dataset("joint_pos", data=np.column_stack([q, np.zeros(len(q))]))
            if names:
                ds.attrs["joint_names"] = [*JOINTS, "gripper"]
            obs.create_dataset("eef_pos", data=np.tile(fk(q[-1]), (len(q), 1)))
            if times:
                demo.create_dataset("t", data=np.arange(len(q)) / RATE + 3.0)
            demo.create_dataset("actions", data=np.zeros((len(q), 7)))
            demo.attrs["num_samples"] = len(q)
    return path


@pytest.fixture
def hdf5_file(tmp_path):
    trajectories = reaches(12, rate_hz=RATE, duration=1.5)  # demo_10, demo_11: natural order
    return write_robomimic(tmp_path / "demos.hdf5", trajectories), trajectories


def test_round_trip_import_learn_query(hdf5_file, tmp_path):
    path, trajectories = hdf5_file
    db = tmp_path / "demos.sqlite"
    result = ok(
        ["db", "import", "--db", db, "--in", path, "--dataset", "data/demo_*/obs/joint_pos",
         "--joints", ",".join(JOINTS), "--endpoint", "obs/eef_pos", "--robot", "hoap3"]
    )  # fmt: skip
    assert "imported 12 demonstrations" in result.output
    demos = stored(db)
    for i, (q, d) in enumerate(zip(trajectories, demos, strict=True)):  # demo_0 .. demo_11
        np.testing.assert_array_equal(d.positions, q)
        np.testing.assert_array_equal(d.endpoint, fk(q[-1]))
        assert d.rate_hz == RATE and d.task == "Lift" and d.robot == "hoap3"
        assert d.metadata["dataset"] == f"data/demo_{i}/obs/joint_pos"
    answer = learn_and_query(db, tmp_path / "skill")
    np.testing.assert_allclose(answer["goal_rad"], demos[0].positions[-1], atol=0.05)


def test_time_dataset_rate_option_and_columns_without_names(tmp_path):
    trajectories = reaches(3, rate_hz=RATE)
    path = write_robomimic(tmp_path / "t.hdf5", trajectories, names=False, times=True)
    demos = list(
        open_reader(path, joints=[*JOINTS, "gripper"], time="t", endpoint="fk", robot="hoap3")
    )
    assert demos[1].joint_names == (*JOINTS, "gripper") and demos[1].rate_hz == RATE
    np.testing.assert_array_equal(demos[1].positions[:, :4], trajectories[1])
    np.testing.assert_allclose(demos[1].endpoint, fk(trajectories[1][-1]))
    # resampled to another rate: the grid keeps the recording's span
    slow = list(open_reader(path, joints=[*JOINTS, "gripper"], time="t", rate_hz=10.0))
    assert slow[0].rate_hz == 10.0 and slow[0].duration == pytest.approx(1.0)
    np.testing.assert_allclose(slow[0].positions[-1, :4], trajectories[0][-1], atol=1e-12)


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("no_match", "no dataset matches 'data/episode_*/obs/joint_pos'"),
        ("wrong_joint", "no joints named wrist"),
        ("truncated", "not a readable HDF5 file"),
        ("no_endpoint", "no endpoint dataset 'data/demo_0/obs/tip'"),
        ("count", "--joints must name all 5"),
        ("nan", "must be finite"),
    ],
)
def test_broken_files_are_clear_errors_nothing_written(hdf5_file, tmp_path, case, message):
    path, trajectories = hdf5_file
    args = ["--joints", ",".join(JOINTS)]
    if case == "no_match":
        args += ["--dataset", "data/episode_*/obs/joint_pos"]
    elif case == "wrong_joint":
        args = ["--joints", "shoulder_pitch,wrist"]
    elif case == "truncated":
        raw = path.read_bytes()
        path.write_bytes(raw[: len(raw) // 2])
    elif case == "no_endpoint":
        args += ["--endpoint", "obs/tip"]
    elif case == "count":
        path = write_robomimic(tmp_path / "nonames.hdf5", trajectories[:2], names=False)
    else:
        with h5py.File(path, "a") as f:
            f["data/demo_11/obs/joint_pos"][3, 2] = np.nan  # the last demonstration
    db = tmp_path / "demos.sqlite"
    line = one_error(["db", "import", "--db", db, "--in", path, *args])
    assert message in line, line
    assert not db.exists()


def test_missing_h5py_names_the_extra(hdf5_file, tmp_path, monkeypatch):
    path, _ = hdf5_file
    monkeypatch.setitem(sys.modules, "h5py", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'gpdmp\[hdf5\]'"):
        open_reader(path, "hdf5")
    assert "gpdmp[hdf5]" in one_error(["db", "import", "--db", tmp_path / "d.db", "--in", path])
