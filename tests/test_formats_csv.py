"""Any CSV with a column mapping: units, jittered timestamps resampled, gpdmp's own CSV."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from _formats_helpers import (
    ARM,
    JOINTS,
    fk,
    learn_and_query,
    min_jerk,
    ok,
    one_error,
    reach_goals,
    stored,
)

from gpdmp.formats import FormatError, open_reader
from gpdmp.formats.csv_table import parse_column_mapping
from gpdmp.learning.database import Demonstration, MovementDatabase, write_csv

RATE = 100.0
COLS = ["a", "b", "c", "d"]  # the logger's names of the 4 joints
MAPPING = "time=t_ms,demo=episode," + ",".join(
    f"{j}={c}" for j, c in zip(JOINTS, COLS, strict=True)
)
END = ",endpoint_x=x_mm,endpoint_y=y_mm,endpoint_z=z_mm"


def logged(n: int = 6, jitter: float = 0.3, seed: int = 0):
    """A logger's rows: time in ms (jittered), joints in degrees, endpoint in mm."""
    rng = np.random.default_rng(seed)
    q0 = np.asarray(ARM.initial_posture_rad)
    rows, truth = [], []
    for e, g in enumerate(reach_goals(n)):
        nominal = np.arange(round(1.2 * RATE) + 1) / RATE
        t = nominal + rng.uniform(-jitter, jitter, nominal.shape) / RATE
        t[0] = 0.0
        q = min_jerk(t, q0, g, 1.2)  # the position AT each logged time
        end = fk(g) * 1000.0
        truth.append((g, end / 1000.0))
        for k in range(len(t)):
            rows.append([f"ep{e}", f"{t[k] * 1000:.3f}", *np.degrees(q[k]), *end])
    return rows, truth


def write_table(path: Path, rows, delimiter: str = ",") -> Path:
    with open(path, "w", newline="") as f:
        f.write("# logged by a teleoperation rig\n")
        w = csv.writer(f, delimiter=delimiter)
        w.writerow(["episode", "t_ms", *COLS, "x_mm", "y_mm", "z_mm"])
        w.writerows(rows)
    return path


def test_round_trip_with_units_and_resampling(tmp_path):
    rows, truth = logged()
    path = write_table(tmp_path / "log.csv", rows)
    db = tmp_path / "demos.sqlite"
    result = ok(
        ["db", "import", "--db", db, "--in", path, "--columns", MAPPING + END,
         "--angle-unit", "deg", "--time-unit", "ms", "--length-unit", "mm", "--rate", RATE,
         "--robot", "hoap3", "--task", "reach"]
    )  # fmt: skip
    assert "imported 6 demonstrations" in result.output
    demos = stored(db)
    q0 = np.asarray(ARM.initial_posture_rad)
    worst = 0.0
    for (g, end), d in zip(truth, demos, strict=True):
        assert d.rate_hz == RATE and d.joint_names == JOINTS and d.metadata["resampled"]
        np.testing.assert_allclose(d.endpoint, end, atol=1e-12)
        exact = min_jerk(d.times, q0, g, 1.2)  # the movement on the uniform grid
        worst = max(worst, float(np.max(np.abs(d.positions - exact))))
    # the resampling error of PCHIP with +-30 % jitter (degrees printed with 15 digits)
    assert 0.0 < worst < 2e-4, worst
    answer = learn_and_query(db, tmp_path / "skill")
    np.testing.assert_allclose(answer["goal_rad"], demos[0].positions[-1], atol=0.05)


@pytest.mark.parametrize("kind", ["json", "toml"])
def test_mapping_file_with_units(tmp_path, kind):
    rows, _ = logged(2, jitter=0.0)
    path = write_table(tmp_path / "log.tsv", rows, delimiter="\t")
    joints = dict(zip(JOINTS, COLS, strict=True))
    if kind == "json":
        mapping = tmp_path / "map.json"
        mapping.write_text(
            json.dumps({"time": "t_ms", "demo": "episode", "joints": joints, "angle_unit": "deg",
                        "time_unit": "ms"})
        )  # fmt: skip
    else:
        mapping = tmp_path / "map.toml"
        body = "\n".join(f'{j} = "{c}"' for j, c in joints.items())
        mapping.write_text(
            f'time = "t_ms"\ndemo = "episode"\nangle_unit = "deg"\ntime_unit = "ms"\n'
            f"[joints]\n{body}\n"
        )
    demos = list(open_reader(path, columns=str(mapping)))
    assert len(demos) == 2 and demos[0].joint_names == JOINTS
    assert demos[0].rate_hz == RATE and "resampled" not in demos[0].metadata  # uniform rows
    q = np.radians(np.array([[float(v) for v in r[2:6]] for r in rows if r[0] == "ep1"]))
    np.testing.assert_allclose(demos[1].positions, q, atol=1e-12)


def test_one_recording_split_at_gaps(tmp_path):
    rows, _ = logged(3, jitter=0.0)
    offset = 0.0
    for r in rows:  # one time axis, 2 s pauses between the episodes
        if r[1] == "0.000" and r is not rows[0]:
            offset += 3200.0
        r[1] = f"{float(r[1]) + offset:.3f}"
    path = write_table(tmp_path / "one.csv", rows)
    mapping = MAPPING.replace("demo=episode,", "")
    demos = list(open_reader(path, columns=mapping, angle_unit="deg", time_unit="ms", gap_s=0.5))
    assert len(demos) == 3 and [d.metadata["segment"] for d in demos] == [0, 1, 2]
    assert all(d.n_samples == 121 for d in demos)


def test_gpdmp_long_csv_still_imports_without_a_mapping(tmp_path):
    demos = [Demonstration(q, joint_names=JOINTS, endpoint=fk(q[-1])) for q in reaches_120()]
    path = tmp_path / "long.csv"
    write_csv(demos, path)
    db = tmp_path / "demos.sqlite"
    ok(["db", "import", "--db", db, "--in", path, "--robot", "hoap3", "--task", "reach"])
    for a, b in zip(demos, stored(db), strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert (b.robot, b.task) == ("hoap3", "reach")  # old files labelled on import
    assert "does not apply" in one_error(
        ["db", "import", "--db", db, "--in", path, "--columns", "time=t"]
    )


def reaches_120():
    from _formats_helpers import reaches

    return reaches(3)


@pytest.mark.parametrize(
    ("change", "options", "message"),
    [
        (None, ["--columns", "time=t_ms,shoulder_pitch=q9"], "no column 'q9'; the file's columns: episode, t_ms, a"),
        (None, [], "give the column mapping"),
        (None, ["--columns", "time=t_ms,shoulder_pitch"], "is not KEY=COLUMN"),
        (None, ["--columns", MAPPING, "--angle-unit", "rad"], "implausible"),  # degrees as rad
        ("text", ["--columns", MAPPING, "--angle-unit", "deg"], "line 5: column 'b' is not a number"),
        ("order", ["--columns", MAPPING, "--angle-unit", "deg"], "not contiguous"),
        ("back", ["--columns", MAPPING, "--angle-unit", "deg"], "go backwards"),
        (None, ["--columns", MAPPING + ",endpoint_x=x_mm", "--angle-unit", "deg"], "all of endpoint_x"),
        (None, ["--columns", MAPPING, "--topic", "/j"], "--topic does not apply to --format csv"),
    ],
)  # fmt: skip
def test_bad_tables_and_mappings_are_clear_errors_nothing_written(
    tmp_path, change, options, message
):
    rows, _ = logged(3)
    if change == "text":
        rows[2][3] = "n/a"  # line 5 of the file: comment, header, rows
    elif change == "order":
        rows[-1][0] = "ep0"  # a row of episode 0 at the end
    elif change == "back":
        rows[130][1] = rows[128][1]
    path = write_table(tmp_path / "log.csv", rows)
    db = tmp_path / "demos.sqlite"
    line = one_error(["db", "import", "--db", db, "--in", path, "--time-unit", "ms", *options])
    assert message in line, line
    assert not db.exists()


def test_existing_database_unchanged_by_a_bad_table(tmp_path):
    rows, _ = logged(3)
    db = tmp_path / "demos.sqlite"
    with MovementDatabase(db) as d:
        d.add(Demonstration(reaches_120()[0], joint_names=JOINTS))
    rows[-5][2] = "900"  # more than two turns, in the last episode
    path = write_table(tmp_path / "log.csv", rows)
    line = one_error(["db", "import", "--db", db, "--in", path, "--columns", MAPPING,
                      "--angle-unit", "deg", "--time-unit", "ms", "--batch-size", "1"])  # fmt: skip
    assert "demo 'ep2'" in line and "implausible" in line
    with MovementDatabase.open(db) as d:
        assert len(d) == 1


def test_parse_column_mapping():
    m = parse_column_mapping("time=t, demo=e ,j1=a,j2=b")
    assert list(m) == ["time", "demo", "j1", "j2"] and m["demo"] == "e"
    with pytest.raises(FormatError, match="given twice"):
        parse_column_mapping("j1=a,j1=b")
    with pytest.raises(FormatError, match="no mapping file"):
        parse_column_mapping("nope.json")
