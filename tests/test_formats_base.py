"""The reader interface: detection, options, the two-pass streaming import; robots and tasks."""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from _formats_helpers import JOINTS, fk, ok, one_error, reaches, run

from gpdmp.errors import DatabaseError
from gpdmp.formats import (
    FormatError,
    Reader,
    available_formats,
    detect_format,
    import_demonstrations,
    open_reader,
    register_reader,
)
from gpdmp.learning.database import Demonstration, MovementDatabase


def _demo(q: np.ndarray, **kw) -> Demonstration:
    return Demonstration(q, rate_hz=120.0, joint_names=JOINTS, endpoint=fk(q[-1]), **kw)


def test_formats_are_registered_and_detected(tmp_path):
    assert {"lerobot", "rosbag", "hdf5", "csv", "npz", "db"} <= set(available_formats())
    (tmp_path / "ds" / "meta").mkdir(parents=True)
    (tmp_path / "ds" / "meta" / "info.json").write_text("{}")
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (tmp_path / "x.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
    (tmp_path / "x.csv").write_text("t,a\n0,1\n")
    (tmp_path / "x.npz").write_bytes(b"PK")
    with MovementDatabase(tmp_path / "x.sqlite") as db:
        db.add(_demo(reaches(1)[0]))
    expected = {"ds": "lerobot", "bag": "rosbag", "x.h5": "hdf5", "x.csv": "csv",
                "x.npz": "npz", "x.sqlite": "db"}  # fmt: skip
    for name, fmt in expected.items():
        assert detect_format(tmp_path / name) == fmt, name
    (tmp_path / "x.bin").write_bytes(b"junk")
    with pytest.raises(FormatError, match="cannot tell the format"):
        detect_format(tmp_path / "x.bin")
    with pytest.raises(FormatError, match="unknown format 'parquet'"):
        open_reader(tmp_path / "x.csv", "parquet")
    with pytest.raises(FormatError, match="--rate does not apply to --format db"):
        open_reader(tmp_path / "x.sqlite", rate_hz=100.0)
    labelled = next(iter(open_reader(tmp_path / "x.sqlite", robot="hoap3", task="reach")))
    assert (labelled.robot, labelled.task) == ("hoap3", "reach")


class _Listed(Reader):
    """A test reader: demonstrations from a list, one bad one possible."""

    name = "listed"
    summary = "a list (tests)"

    def __init__(self, path, *, demos=(), bad_at=None, grow=False):
        super().__init__(path)
        self.demos, self.bad_at, self.grow, self.passes = list(demos), bad_at, grow, 0

    @classmethod
    def detect(cls, path: Path) -> bool:
        return False

    def count(self) -> int:
        return len(self.demos)

    def __iter__(self) -> Iterator[Demonstration]:
        self.passes += 1
        extra = [self.demos[0]] if self.grow and self.passes > 1 else []
        for i, d in enumerate(self.demos + extra):
            if i == self.bad_at:
                raise FormatError(f"{self.path}: demonstration {i}: bad")
            self.fraction = (i + 1) / len(self.demos)
            yield d


def test_a_bad_demonstration_anywhere_refuses_the_import_before_writing(tmp_path):
    register_reader(_Listed)
    demos = [_demo(q) for q in reaches(5)]
    path = tmp_path / "db.sqlite"
    with MovementDatabase(path) as db:
        reader = open_reader(tmp_path, "listed", demos=demos, bad_at=4)
        with pytest.raises(FormatError, match="demonstration 4"):
            import_demonstrations(db, reader, batch_size=1)
        assert len(db) == 0 and reader.passes == 1  # never reached the writing pass
        calls = []
        report = import_demonstrations(
            db,
            open_reader(tmp_path, "listed", demos=demos),
            batch_size=2,
            progress=lambda *a: calls.append(a),
        )
        assert report.result.ids == [1, 2, 3, 4, 5] and report.n_read == 5
        assert [c[0] for c in calls] == ["checking"] * 5 + ["importing"] * 5
        assert calls[-1][1:3] == (5, 5)


def test_one_transaction_per_batch(tmp_path):
    demos = [_demo(q) for q in reaches(5)]
    with MovementDatabase(tmp_path / "db.sqlite") as db:
        batches = []
        result = db.add_stream(iter(demos), batch_size=2, on_batch=lambda r, n: batches.append(n))
        assert batches == [2, 4, 5] and result == [1, 2, 3, 4, 5]
        again = db.add_stream(iter(demos[:3] + demos[:1]), batch_size=3)
        assert again == [] and again.duplicates == ((0, 1), (1, 2), (2, 3), (3, 1))
        with pytest.raises(DatabaseError, match="batch_size"):
            db.add_stream(iter(demos), batch_size=0)


def test_a_source_that_grows_between_the_passes_is_an_error(tmp_path):
    register_reader(_Listed)
    demos = [_demo(q) for q in reaches(3)]
    with MovementDatabase(tmp_path / "db.sqlite") as db:
        reader = open_reader(tmp_path, "listed", demos=demos, grow=True)
        with pytest.raises(FormatError, match="changed while importing"):
            import_demonstrations(db, reader, batch_size=10)
        assert len(db) == 0  # the batch with the extra item was rolled back


@pytest.fixture
def two_robots(tmp_path) -> Path:
    path = tmp_path / "two.sqlite"
    toy = [
        Demonstration(q[:, :2], rate_hz=120.0, joint_names=("a", "b"), endpoint=(0.1 * i, 0, 0.1),
                      robot="toy", task="point")
        for i, q in enumerate(reaches(3), start=1)
    ]  # fmt: skip
    with MovementDatabase(path) as db:
        db.add_many([_demo(q, robot="hoap3", task="reach") for q in reaches(5)])
        db.add_many(toy)
        db.add(_demo(reaches(8)[3]))  # unlabelled
    return path


def test_list_info_filter_delete_by_robot_and_task(two_robots):
    db = two_robots
    info = ok(["db", "info", "--db", db]).output
    assert "robot hoap3, task reach: 5 demonstrations (5 with endpoint)" in info
    assert "robot toy, task point: 3 demonstrations" in info and "robot -, task -: 1" in info
    listing = ok(["db", "list", "--db", db]).output.splitlines()
    assert listing[1] == "# robot -, task -" and listing[2].split()[0] == "9"
    assert "# robot hoap3, task reach" in listing and "# robot toy, task point" in listing
    only = ok(["db", "list", "--db", db, "--where", "robot=toy"]).output
    assert "# robot toy, task point" in only and "hoap3" not in only
    assert (
        ok(["db", "filter", "--db", db, "--where", "robot=toy,task=point"]).stdout.strip()
        == "6 7 8"
    )
    assert ok(["db", "filter", "--db", db, "--where", "robot="]).stdout.strip() == "9"
    assert ok(["db", "filter", "--db", db, "--where", "task=fly"]).stdout.strip() == "(none)"
    result = ok(["db", "filter", "--db", db, "--where", "robot=toy", "--delete"])
    assert "deleted 3 demonstrations" in result.output
    result = ok(["db", "delete", "--db", db, "--id", "1,3-4"])
    assert "deleted 3" in result.output and "now holds 3" in result.output
    # an unknown id deletes nothing
    assert "no demonstration with id 40" in one_error(["db", "delete", "--db", db, "--id", "2,40"])
    with MovementDatabase.open(db) as d:
        assert d.ids() == [2, 5, 9]
    assert "not an id" in one_error(["db", "delete", "--db", db, "--id", "x"])


def test_learn_selects_a_robot_and_a_task(two_robots, tmp_path):
    line = one_error(["learn", "--db", two_robots, "--out", tmp_path / "s"])
    assert "2 tasks" in line and "--task" in line
    assert not (tmp_path / "s").exists()
    common = ["--n-basis", "5", "--hyperparameters", "shared"]
    result = ok(["learn", "--db", two_robots, "--out", tmp_path / "h", "--robot", "hoap3", *common])
    assert "learned 6 demonstrations" in result.output  # its own 5 and the unlabelled one
    result = ok(["learn", "--db", two_robots, "--out", tmp_path / "t", "--task", "point", *common])
    assert "learned 3 demonstrations" in result.output
    line = one_error(["learn", "--db", two_robots, "--out", tmp_path / "n", "--robot", "panda"])
    assert "no demonstration has the joints of the robot 'panda'" in line


def test_labels_are_sealed_by_the_row_checksum(two_robots):
    conn = sqlite3.connect(two_robots)
    conn.execute("UPDATE demonstrations SET robot = 'panda' WHERE id = 2")
    conn.commit()
    conn.close()
    with MovementDatabase.open(two_robots) as db:
        with pytest.raises(DatabaseError, match=r"id 2\).*checksum"):
            db.get(2)
        db.set_labels([3], task="reach far")  # relabelling through the API reseals
        assert db.get(3).task == "reach far" and db.get(3).robot == "hoap3"
        with pytest.raises(DatabaseError, match="nothing was updated"):
            db.set_labels([3, 99], robot="x")
        assert db.get(3).robot == "hoap3"


def test_bad_labels_are_refused():
    q = reaches(1)[0]
    for bad in ("", " panda", "a\nb", "x" * 201, 3):
        with pytest.raises(DatabaseError, match="robot"):
            _demo(q, robot=bad)


def test_import_cli_progress_is_quiet_off_a_terminal_and_output_names_the_count(tmp_path):
    src = tmp_path / "src.sqlite"
    with MovementDatabase(src) as db:
        db.add_many([_demo(q, robot="hoap3") for q in reaches(3)])
    result = run(["db", "import", "--db", tmp_path / "dst.sqlite", "--in", src])
    assert result.exit_code == 0 and result.stderr == ""
    assert "imported 3 demonstrations (ids 1..3)" in result.output
    with MovementDatabase.open(tmp_path / "dst.sqlite") as db:
        assert {d.robot for d in db.all()} == {"hoap3"}
