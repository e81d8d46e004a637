"""Property-based fuzz tests of every loader and public entry point.

Every property feeds random and adversarial values (NaN, inf, 1e300, -0.0,
subnormals, wrong shapes and dtypes, random bytes, truncated files, random and
deeply nested JSON, one-cell mutations of a file written by gpdmp's own writer)
and asserts the contract of the developers' guide:

    a clear gpdmp error (a ``GpdmpError`` subclass) or a correct result;
    never another exception, never a non-finite output.

The examples are reproducible: the ``gpdmp-fuzz`` Hypothesis profile is
derandomized (same examples on every run and machine) and has no deadline.
``FUZZ_SCALE`` (environment) scales the number of examples of every property
(default 1; e.g. ``FUZZ_SCALE=5`` for a longer local run); ``GPDMP_FUZZ_SHRINK=0``
skips the minimisation of failing examples (faster red runs).

The explicit cases of the issue are in ``tests/test_faults.py``.
"""

from __future__ import annotations

import collections
import contextlib
import io
import json
import math
import os
import shutil
import sqlite3
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from gpdmp.core.dmp import DMP
from gpdmp.core.gp import GaussianProcess
from gpdmp.errors import GpdmpError, OutsideWorkspaceError, UncertainQueryError
from gpdmp.learning.database import (
    Demonstration,
    MovementDatabase,
    read_csv,
    read_movements,
    read_npz,
    write_csv,
    write_npz,
)
from gpdmp.learning.skill import Skill
from gpdmp.learning.workspace import Workspace
from gpdmp.perception import CameraCalibration, CameraIntrinsics, Chessboard, StereoCalibration
from gpdmp.reach.controller import (
    KnownTargetEstimator,
    ReachConfig,
    ReachController,
    ReachLog,
    TargetPath,
)
from gpdmp.robot.hoap3 import KinematicRobot

# ----------------------------------------------------------------------------- settings
settings.register_profile(
    "gpdmp-fuzz",
    derandomize=True,  # the same examples on every run and machine (reproducible CI)
    deadline=None,
    database=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    # GPDMP_FUZZ_SHRINK=0: report the first failing example without minimising it
    phases=[
        p for p in Phase if p is not Phase.shrink or os.environ.get("GPDMP_FUZZ_SHRINK") != "0"
    ],
)
_SCALE = float(os.environ.get("FUZZ_SCALE", "1"))


def examples(n: int) -> settings:
    """The ``gpdmp-fuzz`` profile with ``max_examples=n`` scaled by ``FUZZ_SCALE``."""
    return settings(settings.get_profile("gpdmp-fuzz"), max_examples=max(1, round(n * _SCALE)))


#: how many bad inputs each property tried (printed by the last test of the module)
TRIED: collections.Counter[str] = collections.Counter()

# the physical bounds an imported movement must respect (|q| <= 4 pi rad,
# rates 1 Hz .. 10 kHz, endpoints within a few metres: here each coordinate within 10 m)
MAX_ABS_Q_RAD = 4 * math.pi
RATE_RANGE_HZ = (1.0, 1e4)
MAX_ENDPOINT_M = 10.0


# ----------------------------------------------------------------------------- helpers
def attempt(kind: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[bool, Any]:
    """Call ``fn``; (True, result) or (False, the GpdmpError). Any other exception escapes."""
    TRIED[kind] += 1
    try:
        return True, fn(*args, **kwargs)
    except GpdmpError as exc:
        assert str(exc).strip(), f"{type(exc).__name__} without a message"
        return False, exc


def assert_finite(value: Any, what: str = "result") -> None:
    """Every number in ``value`` (arrays, floats, containers) is finite."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fc":
            assert np.all(np.isfinite(value)), f"{what} is not finite: {value}"
    elif isinstance(value, float | np.floating):
        assert math.isfinite(value), f"{what} is not finite: {value}"
    elif isinstance(value, dict):
        for k, v in value.items():
            assert_finite(v, f"{what}[{k!r}]")
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            assert_finite(v, f"{what}[{i}]")


def assert_plausible_demo(d: Demonstration) -> None:
    """An imported demonstration: finite and within the physical bounds."""
    assert isinstance(d, Demonstration)
    assert_finite(d.positions, "positions")
    assert np.max(np.abs(d.positions)) <= MAX_ABS_Q_RAD + 1e-9, "absurd joint values imported"
    assert RATE_RANGE_HZ[0] <= d.rate_hz <= RATE_RANGE_HZ[1], f"absurd rate {d.rate_hz} imported"
    assert math.isfinite(d.duration) and d.duration > 0
    for end in (d.endpoint, d.camera_endpoint):
        if end is not None:
            assert_finite(end, "endpoint")
            assert np.max(np.abs(end)) <= MAX_ENDPOINT_M, f"absurd endpoint {end} imported"
    assert_finite(d.metadata, "metadata")


class Quiet(dict):
    """A fixture value that Hypothesis prints as its name, not its content."""

    def __repr__(self) -> str:
        return f"<{self.get('name', 'fixture')}>"

    def __getattr__(self, key: str) -> Any:
        try:
            return self[key]
        except KeyError:
            raise AttributeError(key) from None


@contextlib.contextmanager
def scratch() -> Iterator[Path]:
    """A fresh temporary folder per Hypothesis example (tmp_path is per test)."""
    folder = Path(tempfile.mkdtemp(prefix="gpdmp-fuzz-"))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def npz_bytes(arrays: dict[str, Any]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def npz_arrays(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


# ----------------------------------------------------------------------------- strategies
SPECIAL_FLOATS = [
    math.nan,
    math.inf,
    -math.inf,
    1e300,
    -1e300,
    1e308,
    -1.7976931348623157e308,
    1e-300,
    -1e-300,
    5e-324,
    -0.0,
    0.0,
    1e6,
    -1e6,
    1e-12,
]
bad_floats = st.sampled_from(SPECIAL_FLOATS) | st.floats(allow_nan=True, allow_infinity=True)
any_floats = bad_floats | st.floats(-3.0, 3.0)
bad_scalars = (
    any_floats
    | st.integers(-(2**70), 2**70)
    | st.sampled_from([True, False, None, "", "abc", "1e300", "nan", [], {}, [1.0, 2.0]])
)
json_leaf = (
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | any_floats | st.text(max_size=8)
)
json_trees = st.recursive(
    json_leaf,
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=16,
)
DTYPES = [np.float64, np.float32, np.int64, np.int8, np.uint8, np.bool_, np.complex128, "<U4", "S3"]
weird_arrays = st.one_of(
    hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5),
        elements=any_floats,
    ),
    st.sampled_from(DTYPES).flatmap(
        lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=2, max_side=4))
    ),
)
replacement_cells = st.sampled_from(
    ["nan", "NaN", "inf", "-inf", "1e300", "-1e300", "1e-300", "5e-324", "1e309", "-0.0", "",
     " ", "abc", "0x10", "1_0", "１", "\x00", '"', "{", "[]", "{}", "1e6", "-1", "0", "1,2"]
) | st.text(max_size=6)  # fmt: skip


def _mutate_text(data: st.DataObject, text: str) -> bytes:
    """One mutation of a line-oriented text file: a cell, a line, or a byte."""
    lines = text.split("\n")
    kind = data.draw(
        st.sampled_from(["cell", "cell", "cell", "drop", "dup", "swap", "trunc", "flip", "bytes"]),
        label="mutation",
    )
    if kind == "cell":
        i = data.draw(st.integers(0, len(lines) - 1), label="line")
        cells = lines[i].split(",")
        j = data.draw(st.integers(0, len(cells) - 1), label="cell")
        cells[j] = data.draw(replacement_cells, label="value")
        lines[i] = ",".join(cells)
    elif kind == "drop":
        del lines[data.draw(st.integers(0, len(lines) - 1), label="line")]
    elif kind == "dup":
        i = data.draw(st.integers(0, len(lines) - 1), label="line")
        lines.insert(i, lines[i])
    elif kind == "swap":
        i = data.draw(st.integers(0, len(lines) - 1), label="i")
        j = data.draw(st.integers(0, len(lines) - 1), label="j")
        lines[i], lines[j] = lines[j], lines[i]
    raw = "\n".join(lines).encode("utf-8")
    if kind == "trunc":
        raw = raw[: data.draw(st.integers(0, len(raw)), label="keep")]
    elif kind == "flip":
        k = data.draw(st.integers(0, len(raw) - 1), label="byte")
        raw = raw[:k] + bytes([raw[k] ^ (1 << data.draw(st.integers(0, 7)))]) + raw[k + 1 :]
    elif kind == "bytes":
        k = data.draw(st.integers(0, len(raw)), label="at")
        raw = raw[:k] + data.draw(st.binary(min_size=1, max_size=8), label="insert") + raw[k:]
    return raw


def _mutate_bytes(data: st.DataObject, raw: bytes) -> bytes:
    """Truncate, flip a byte, overwrite a run, or replace by random bytes."""
    kind = data.draw(st.sampled_from(["trunc", "flip", "run", "random"]), label="bytes")
    if kind == "trunc":
        return raw[: data.draw(st.integers(0, len(raw) - 1), label="keep")]
    if kind == "flip":
        k = data.draw(st.integers(0, len(raw) - 1), label="byte")
        return raw[:k] + bytes([raw[k] ^ 0xFF]) + raw[k + 1 :]
    if kind == "run":
        k = data.draw(st.integers(0, len(raw) - 1), label="at")
        junk = data.draw(st.binary(min_size=1, max_size=32), label="junk")
        return raw[:k] + junk + raw[k + len(junk) :]
    return data.draw(st.binary(max_size=256), label="random")


def _json_paths(tree: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (tuple of keys / indexes) into a JSON tree, the root included."""
    out = [prefix]
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _json_paths(v, (*prefix, k))
    elif isinstance(tree, list) and len(tree) <= 8:  # do not enumerate long arrays
        for i, v in enumerate(tree):
            out += _json_paths(v, (*prefix, i))
    elif isinstance(tree, list):
        for i in (0, len(tree) - 1):
            out += _json_paths(tree[i], (*prefix, i))
    return out


def _mutate_json(data: st.DataObject, doc: Any) -> str:
    """JSON text of ``doc`` with one value replaced, a key deleted, or deep nesting inserted."""
    doc = json.loads(json.dumps(doc))
    paths = [p for p in _json_paths(doc) if p]
    path = data.draw(st.sampled_from(paths), label="path")
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    kind = data.draw(st.sampled_from(["value", "value", "scalar", "delete", "deep"]), label="how")
    if kind == "delete" and isinstance(parent, dict):
        del parent[path[-1]]
    elif kind == "deep":
        parent[path[-1]] = "__DEEP__"
    elif kind == "scalar":
        parent[path[-1]] = data.draw(bad_scalars, label="scalar")
    else:
        parent[path[-1]] = data.draw(json_trees, label="tree")
    text = json.dumps(doc)  # allow_nan: NaN/Infinity literals, which json.loads accepts
    depth = data.draw(st.sampled_from([100, 1000, 5000, 30000]), label="depth")
    return text.replace('"__DEEP__"', "[" * depth + "]" * depth)


# ----------------------------------------------------------------------------- fixtures
RATE = 60.0


def _demo(scale: float, n: int = 31, seed: int = 0, **kw: Any) -> Demonstration:
    t = np.linspace(0.0, 1.0, n)[:, None]
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    q = mj * np.array([[0.5 * scale, -0.3 * scale]]) + 0.01 * seed
    return Demonstration(
        q,
        rate_hz=RATE,
        joint_names=("j1", "j2"),
        endpoint=(0.1 * scale, -0.05, 0.2),
        camera_endpoint=(0.1 * scale, -0.04, 0.21),
        metadata={"source": "fuzz", "k": seed},
        **kw,
    )


@pytest.fixture(scope="module")
def demos() -> list[Demonstration]:
    return [_demo(1.0), _demo(1.3, n=25, seed=1)]


@pytest.fixture(scope="module")
def files(tmp_path_factory, demos) -> dict[str, Any]:
    """Valid files written by gpdmp's own writers (bytes or text), for mutation."""
    root = tmp_path_factory.mktemp("valid")
    write_csv(demos, root / "d.csv")
    write_npz(demos, root / "d.npz")
    with MovementDatabase(root / "d.sqlite") as db:
        db.add_many(demos)
        originals = db.all()
    return Quiet(
        name="valid movement files",
        csv=(root / "d.csv").read_text(encoding="utf-8"),
        npz=(root / "d.npz").read_bytes(),
        db=root / "d.sqlite",
        db_demos=originals,
    )


@pytest.fixture(scope="module")
def toy_skill(tmp_path_factory) -> Quiet:
    t = np.linspace(0.0, 1.0, 61)[:, None]
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    targets = np.array([[x, y, 0.1] for x in (0.1, 0.15, 0.2) for y in (-0.1, 0.0, 0.1)])
    goals = np.column_stack([targets[:, 0] * 3, targets[:, 1] * 2])
    skill = Skill.from_dmps(targets, [DMP.fit(mj * g, 1 / 60, 6) for g in goals])
    path = skill.save(tmp_path_factory.mktemp("skill") / "toy")
    return Quiet(name="toy skill", path=path, skill=skill)


def _copy_skill(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


FAR_TARGET = np.array([5.0, 5.0, 5.0])


def check_loaded_skill(skill: Skill, original: Skill) -> None:
    """A skill that loaded must answer finitely and still refuse a far target."""
    inside = original.queries[4]
    ok, answer = attempt("skill.query", skill.query, inside)
    if ok:
        assert_finite(answer.goal, "goal")
        assert_finite(answer.goal_std_rad, "goal std")
        assert_finite(answer.duration_s, "duration")
        assert answer.duration_s > 0
        ok, y = attempt("skill rollout", answer.dmp.rollout, answer.duration_s / 50)
        if ok:
            assert_finite(y, "rollout of a loaded skill's answer")
    ok, answer = attempt("skill.query", skill.query, inside, extrapolate=True)
    if ok:
        assert_finite(answer.goal, "goal (extrapolate)")
        assert_finite(answer.goal_std_rad, "goal std (extrapolate)")
    TRIED["skill.query"] += 1
    with pytest.raises((OutsideWorkspaceError, UncertainQueryError)):
        skill.query(FAR_TARGET)  # the refusal must still work: never "inside" 5 m away


# ============================================================================= database
@examples(40)
@given(
    positions=weird_arrays
    | hnp.arrays(np.float64, st.tuples(st.integers(2, 6), st.integers(1, 3)), elements=any_floats),
    rate=bad_scalars,
    endpoint=st.none() | weird_arrays | st.lists(any_floats, min_size=3, max_size=3),
    metadata=json_trees,
    names=st.none() | st.lists(st.text(max_size=4), max_size=3) | bad_scalars,
)
def test_demonstration_constructor(positions, rate, endpoint, metadata, names):
    ok, demo = attempt(
        "Demonstration",
        Demonstration,
        positions,
        rate_hz=rate,
        endpoint=endpoint,
        metadata=metadata,
        joint_names=names,
    )
    if ok:
        assert_finite(demo.positions, "positions")
        assert math.isfinite(demo.rate_hz) and demo.rate_hz > 0
        assert_finite(demo.duration, "duration")
        assert_finite(demo.times, "times")
        if demo.endpoint is not None:
            assert_finite(demo.endpoint, "endpoint")
        assert_finite(demo.metadata, "metadata")


@examples(60)
@given(data=st.data())
def test_read_csv_one_mutation(files, data):
    raw = _mutate_text(data, files["csv"])
    if data.draw(st.booleans(), label="bom"):
        raw = b"\xef\xbb\xbf" + raw
    with scratch() as tmp:
        path = tmp / "m.csv"
        path.write_bytes(raw)
        for reader in (read_csv, read_movements):
            ok, result = attempt("read_csv", reader, path)
            if ok:
                assert result, "no demonstrations and no error"
                for d in result:
                    assert_plausible_demo(d)


NPZ_TAMPERS = ["random", "nan", "inf", "huge", "zero", "shape", "scalar", "dtype", "delete"]


def _tamper_array(data: st.DataObject, arr: np.ndarray) -> np.ndarray | None:
    kind = data.draw(st.sampled_from(NPZ_TAMPERS), label="tamper")
    numeric = arr.dtype.kind in "fiu"
    if kind == "delete":
        return None
    if kind == "random" or (not numeric and kind in ("nan", "inf", "huge", "zero")):
        return data.draw(weird_arrays, label="array")
    if kind == "scalar":
        return np.array(data.draw(any_floats, label="scalar"))
    if kind == "dtype":
        target = data.draw(st.sampled_from(DTYPES), label="dtype")
        with np.errstate(all="ignore"):
            try:
                return arr.astype(target)
            except (TypeError, ValueError, OverflowError):
                return np.array(["x"] * max(arr.size, 1))
    if kind == "shape":
        flat = arr.reshape(-1)
        return flat[:-1] if flat.size > 1 else np.concatenate([flat, flat])
    out = np.array(arr, dtype=np.float64)
    if out.size == 0:
        return out
    flat = out.reshape(-1)
    k = data.draw(st.integers(0, flat.size - 1), label="index")
    if kind == "nan":
        flat[k] = math.nan
    elif kind == "inf":
        flat[k] = -math.inf
    elif kind == "huge":
        flat[k] = data.draw(st.sampled_from([1e300, -1e300, 1e6, 1e-300, 5e-324]), label="huge")
    else:
        flat[:] = 0.0
    return out


@examples(60)
@given(data=st.data())
def test_read_npz_tampered_array(files, data):
    arrays = npz_arrays(files["npz"])
    key = data.draw(st.sampled_from(sorted(arrays)), label="key")
    new = _tamper_array(data, arrays[key])
    if new is None:
        del arrays[key]
    else:
        arrays[key] = new
    with scratch() as tmp:
        path = tmp / "m.npz"
        path.write_bytes(npz_bytes(arrays))
        ok, result = attempt("read_npz", read_npz, path)
        if ok:
            for d in result:
                assert_plausible_demo(d)


@examples(40)
@given(data=st.data())
def test_npz_loaders_on_damaged_bytes(files, toy_skill, data):
    """Truncated, flipped or random bytes in every .npz loader: a clear error or a result."""
    skill_dir = toy_skill.path
    which = data.draw(st.sampled_from(["movements", "gp", "dmp", "log"]), label="loader")
    raw = {
        "movements": files["npz"],
        "gp": (skill_dir / "gp.npz").read_bytes(),
        "dmp": npz_bytes(
            {
                "y0": np.zeros(2),
                "goal": np.ones(2),
                "weights": np.zeros((5, 2)),
                "scalars": np.array([1.0, 25.0, 6.25, math.log(100)]),
                "integrator": np.array("rk4"),
                "version": np.array(1),
            }
        ),
        "log": npz_bytes({"header_json": np.array("{}")}),
    }[which]
    raw = _mutate_bytes(data, raw)
    with scratch() as tmp:
        path = tmp / "m.npz"
        path.write_bytes(raw)
        loader = {
            "movements": read_npz,
            "gp": GaussianProcess.load,
            "dmp": DMP.load,
            "log": ReachLog.load,
        }[which]
        ok, result = attempt(f"{which}.load(bytes)", loader, path)
        if ok and which == "movements":
            for d in result:
                assert_plausible_demo(d)
        if ok and which == "gp":
            mean, std = result.predict(np.zeros((1, 3)), return_std=True)
            assert_finite(mean), assert_finite(std)
        if ok and which == "dmp":
            assert_finite(result.rollout(result.duration / 50))


DB_COLUMNS = [
    "n_samples",
    "n_joints",
    "rate_hz",
    "duration_s",
    "joint_names",
    "positions",
    "crc32",
    "endpoint_x",
    "endpoint_y",
    "camera_x",
    "camera_z",
    "metadata",
]
sql_values = (
    st.sampled_from(["abc", "", "120", "1e300", "NaN", "[]", '["j1"]', '["j1","j2"]', "{}",
                     '{"a": NaN}', "null", b"\x00" * 8, b"junk"])
    | st.integers(-(2**63), 2**63 - 1)
    | st.sampled_from([0, 1, 2, -1, 3, 10**6])
    | bad_floats
    | st.binary(max_size=24)
    | st.text(max_size=8)
    | st.none()
)  # fmt: skip


def _same_demo(a: Demonstration, b: Demonstration) -> bool:
    def same(u: Any, v: Any) -> bool:
        if u is None or v is None:
            return u is None and v is None
        return np.array_equal(np.asarray(u), np.asarray(v))

    return (
        np.array_equal(a.positions, b.positions)
        and a.rate_hz == b.rate_hz
        and tuple(a.joint_names) == tuple(b.joint_names)
        and same(a.endpoint, b.endpoint)
        and same(a.camera_endpoint, b.camera_endpoint)
        and a.metadata == b.metadata
    )


@examples(60)
@given(column=st.sampled_from(DB_COLUMNS), value=sql_values, data=st.data())
def test_hand_edited_database(files, column, value, data):
    """One cell of a row edited with sqlite3: every reader errs clearly or is right.

    ``get`` must return the stored demonstration unchanged or refuse it (the row's
    integrity); the untouched row must still read back exactly.
    """
    originals = files["db_demos"]
    with scratch() as tmp:
        path = tmp / "edited.sqlite"
        shutil.copy(files["db"], path)
        conn = sqlite3.connect(path)
        try:
            with conn:
                conn.execute(f"UPDATE demonstrations SET {column} = ? WHERE id = 1", (value,))
        except sqlite3.Error:
            return  # the schema's own constraints refused the edit: nothing to read
        finally:
            conn.close()
        ok, db = attempt("db.open", MovementDatabase.open, path)
        if not ok:
            return
        with db:
            for name in ("list", "info", "all", "integrity_check", "__len__"):
                ok, result = attempt(f"db.{name}", getattr(db, name))
                if ok and name == "list":
                    for s in result:
                        assert_finite([s.rate_hz, s.duration, s.endpoint, s.camera_endpoint])
                        assert s.rate_hz > 0 and s.n_samples >= 2 and s.n_joints >= 1
                if ok and name == "info":
                    assert_finite(
                        [result.rates_hz, result.duration_range, result.endpoint_min,
                         result.endpoint_max]
                    )  # fmt: skip
                if ok and name == "all":
                    assert _same_demo(result[0], originals[0]), "edited row returned changed"
            ok, first = attempt("db.get", db.get, 1)
            if ok:
                assert _same_demo(first, originals[0]), f"edited {column} returned silently"
            ok, second = attempt("db.get", db.get, 2)
            assert ok, f"the untouched row cannot be read: {second}"
            assert _same_demo(second, originals[1])
            out = tmp / data.draw(st.sampled_from(["out.csv", "out.npz"]), label="export")
            ok, n = attempt("db.export", db.export, out)
            if ok:
                back = read_movements(out)
                assert len(back) == n == 2
                assert _same_demo(back[0], originals[0])


@examples(30)
@given(
    where=st.dictionaries(st.text(max_size=5), json_leaf | json_trees, max_size=3) | bad_scalars,
    limit=st.none() | bad_scalars,
)
def test_database_metadata_filters(files, where, limit):
    with MovementDatabase.open(files["db"]) as db:
        for fn in (db.ids, db.query):
            ok, result = attempt("db.filter", fn, where)
            if ok:
                assert isinstance(result, list)
        ok, result = attempt("db.list", db.list, limit=limit)
        if ok:
            assert isinstance(result, list) and len(result) <= 2


@examples(25)
@given(demo_id=bad_scalars, xyz=st.none() | weird_arrays, changes=json_trees)
def test_database_writers(files, demo_id, xyz, changes):
    with scratch() as tmp:
        path = tmp / "w.sqlite"
        shutil.copy(files["db"], path)
        with MovementDatabase.open(path) as db:
            attempt("db.get", db.get, demo_id)
            ok, _ = attempt("db.set_camera_endpoint", db.set_camera_endpoint, 1, xyz)
            if ok:
                stored = db.get(1).camera_endpoint
                if xyz is None:
                    assert stored is None
                else:
                    assert_finite(stored, "camera endpoint")
                    np.testing.assert_array_equal(stored, np.asarray(xyz, dtype=float))
            ok, merged = attempt("db.update_metadata", db.update_metadata, 1, changes)
            if ok:
                assert db.get(1).metadata == merged
                assert_finite(merged, "metadata")
            attempt("db.delete", db.delete, demo_id)
            n = len(db)
            ok, _ = attempt("db.add_many", db.add_many, [files["db_demos"][0], xyz])
            assert ok or len(db) == n, "a refused add_many stored something"


# ============================================================================= skill / gp / io
SKILL_ARRAYS = {
    "gp.npz": ["X", "Y", "Xn", "Ys", "x_offset", "x_scale", "coef", "y_scale", "g0_theta",
               "g0_L", "g0_z", "g0_alpha", "spread_n"],
    "data.npz": ["queries", "parameters", "starts", "endpoints", "start"],
}  # fmt: skip


@examples(60)
@given(data=st.data())
def test_skill_load_tampered_arrays(toy_skill, data):
    src, original = toy_skill.path, toy_skill.skill
    name = data.draw(st.sampled_from(sorted(SKILL_ARRAYS)), label="file")
    with scratch() as tmp:
        folder = _copy_skill(src, tmp / "s")
        arrays = npz_arrays((folder / name).read_bytes())
        keys = [k for k in SKILL_ARRAYS[name] if k in arrays]
        key = data.draw(st.sampled_from(keys), label="array")
        new = _tamper_array(data, arrays[key])
        if new is None:
            del arrays[key]
        else:
            arrays[key] = new
        (folder / name).write_bytes(npz_bytes(arrays))
        ok, skill = attempt("Skill.load(npz)", Skill.load, folder)
        if ok:
            check_loaded_skill(skill, original)


@examples(60)
@given(data=st.data())
def test_skill_load_tampered_json(toy_skill, data):
    src, original = toy_skill.path, toy_skill.skill
    with scratch() as tmp:
        folder = _copy_skill(src, tmp / "s")
        meta = json.loads((folder / "skill.json").read_text(encoding="utf-8"))
        how = data.draw(st.sampled_from(["mutate", "mutate", "mutate", "bytes"]), label="how")
        if how == "mutate":
            (folder / "skill.json").write_text(_mutate_json(data, meta), encoding="utf-8")
        else:
            raw = (folder / "skill.json").read_bytes()
            (folder / "skill.json").write_bytes(_mutate_bytes(data, raw))
        ok, skill = attempt("Skill.load(json)", Skill.load, folder)
        if ok:
            check_loaded_skill(skill, original)


@examples(50)
@given(
    n=st.integers(2, 7),
    m=st.integers(1, 3),
    data=st.data(),
    optimize=st.booleans(),
    mean=st.sampled_from(["zero", "constant", "linear"]),
)
def test_gp_fit_predict(n, m, data, optimize, mean):
    base = np.random.default_rng(n * 10 + m)
    X = base.uniform(-0.2, 0.2, (n, 3))
    Y = base.normal(size=(n, m))
    kind = data.draw(st.sampled_from(["X cell", "Y cell", "X scale", "Y scale", "dup", "shape"]))
    value = data.draw(any_floats, label="value")
    with np.errstate(all="ignore"):
        if kind == "X cell":
            X[data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, 2))] = value
        elif kind == "Y cell":
            Y[data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, m - 1))] = value
        elif kind == "X scale":
            X = X * value
        elif kind == "Y scale":
            Y = Y * value
        elif kind == "dup":
            X[:] = X[0]
        else:
            X = data.draw(weird_arrays, label="X")
    gp = GaussianProcess(optimize=optimize, mean=mean, n_restarts=0, max_iter=20)
    ok, _ = attempt("gp.fit", gp.fit, X, Y)
    if not ok:
        return
    queries = [np.asarray(X, dtype=float), np.zeros((2, 3)), np.full((1, 3), 0.1)]
    queries.append(np.array([[data.draw(any_floats)] * 3]))
    for q in queries:
        ok, out = attempt("gp.predict", gp.predict, q, return_std=True)
        if ok:
            mean_, std = out
            assert_finite(mean_, "GP mean")
            assert_finite(std, "GP std")
            assert np.all(std >= 0)
    ok, out = attempt("gp.predict_one", gp.predict_one, queries[1][0], return_std=True)
    if ok:
        assert_finite(out[0]), assert_finite(out[1])


@pytest.fixture(scope="module")
def saved_gp(tmp_path_factory) -> dict[str, Any]:
    rng = np.random.default_rng(3)
    X = rng.uniform(-0.2, 0.2, (8, 3))
    gp = GaussianProcess(n_restarts=0).fit(X, np.column_stack([X.sum(1), np.sin(5 * X[:, 0])]))
    folder = tmp_path_factory.mktemp("gp")
    gp.save(folder / "gp.json")
    return Quiet(name="saved GP", doc=json.loads((folder / "gp.json").read_text(encoding="utf-8")))


@examples(40)
@given(data=st.data())
def test_gp_load_tampered_json(saved_gp, data):
    with scratch() as tmp:
        path = tmp / "gp.json"
        path.write_text(_mutate_json(data, saved_gp.doc), encoding="utf-8")
        ok, gp = attempt("GaussianProcess.load(json)", GaussianProcess.load, path)
        if ok:
            ok, out = attempt("gp.predict", gp.predict, np.zeros((2, 3)), return_std=True)
            if ok:
                assert_finite(out[0], "GP mean"), assert_finite(out[1], "GP std")


@examples(50)
@given(
    positions=hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 30), st.integers(1, 3)),
        elements=st.floats(-2, 2) | st.sampled_from(SPECIAL_FLOATS),
    )
    | weird_arrays,
    dt=bad_floats | st.sampled_from([1 / 120, 0.01, 0.1]),
    n_basis=st.integers(-2, 40),
    integrator=st.sampled_from(["rk4", "exact", "euler", "dmp", "", "RK4", None, 3]),
)
def test_dmp_fit(positions, dt, n_basis, integrator):
    ok, dmp = attempt("DMP.fit", DMP.fit, positions, dt, n_basis, integrator=integrator)
    if ok:
        ok, y = attempt("dmp.rollout", dmp.rollout, dmp.duration / 50)
        if ok:
            assert_finite(y, "rollout")
        steps = dmp.duration / dt if dt > 0 else math.inf
        if 1 <= steps <= 1e5:
            ok, y = attempt("dmp.rollout", dmp.rollout, dt)
            if ok:
                assert_finite(y, "rollout at the demonstration's rate")


VALID_DMP = DMP.fit(
    0.5 * (10 * np.linspace(0, 1, 61) ** 3 - 15 * np.linspace(0, 1, 61) ** 4
           + 6 * np.linspace(0, 1, 61) ** 5)[:, None] * np.array([[1.0, -0.4]]),
    1 / 60,
    8,
)  # fmt: skip


@examples(50)
@given(data=st.data())
def test_dmp_from_dict_and_json(data):
    text = _mutate_json(data, VALID_DMP.to_dict())
    for fn in (DMP.from_json, lambda t: DMP.from_dict(json.loads(t))):
        try:
            parsed_ok = True
            ok, dmp = attempt("DMP.from_json", fn, text)
        except RecursionError:
            if fn is DMP.from_json:
                raise
            parsed_ok = False  # json.loads in the test itself: not gpdmp's business
        if parsed_ok and ok:
            ok, y = attempt("dmp.rollout", dmp.rollout, dmp.duration / 50)
            if ok:
                assert_finite(y, "rollout")


rollout_floats = st.sampled_from(SPECIAL_FLOATS) | st.floats(1e-3, 5.0)


@examples(50)
@given(
    dt=rollout_floats,
    duration=st.none() | rollout_floats,
    goal=st.none() | weird_arrays | st.lists(any_floats, min_size=2, max_size=2),
    y0=st.none() | st.lists(any_floats, min_size=2, max_size=2),
    t_end=st.none() | rollout_floats,
    integrator=st.sampled_from([None, "rk4", "exact", "euler", "bogus"]),
)
def test_dmp_rollout_arguments(dt, duration, goal, y0, t_end, integrator):
    tau = VALID_DMP.duration if duration is None else duration
    end = tau if t_end is None else t_end
    with np.errstate(all="ignore"):
        steps = end / dt if dt != 0 else math.inf
    if math.isfinite(steps) and 2e4 < steps <= 1e7 and dt > 0 and end > 0:
        return  # legal but large: not a fuzz case (memory), the limit itself is tested
    ok, traj = attempt(
        "dmp.trajectory",
        VALID_DMP.trajectory,
        dt,
        duration,
        goal,
        integrator=integrator,
        t_end=t_end,
        y0=y0,
    )
    if ok:
        for name in ("t", "y", "yd", "ydd", "x", "goal"):
            assert_finite(getattr(traj, name), f"trajectory.{name}")


@examples(30)
@given(data=st.data(), suffix=st.sampled_from([".json", ".npz"]))
def test_dmp_load_damaged_file(data, suffix):
    with scratch() as tmp:
        path = VALID_DMP.save(tmp / f"d{suffix}")
        path.write_bytes(_mutate_bytes(data, path.read_bytes()))
        ok, dmp = attempt("DMP.load", DMP.load, path)
        if ok:
            assert_finite(dmp.rollout(dmp.duration / 50))


@examples(50)
@given(data=st.data())
def test_workspace_from_dict_and_load(toy_skill, data):
    skill = toy_skill.skill
    text = _mutate_json(data, skill.workspace.to_dict())
    with scratch() as tmp:
        path = tmp / "w.json"
        path.write_text(text, encoding="utf-8")
        ok, ws = attempt("Workspace.load", Workspace.load, path)
    if ok:
        lo, hi = ws.bounds()
        assert_finite(lo, "workspace bounds"), assert_finite(hi, "workspace bounds")
        inside = ws.contains(np.vstack([skill.queries, FAR_TARGET]))
        assert inside.dtype == bool
        assert not inside[-1], "a workspace that contains a point 5 m away"
        assert_finite(ws.signed_distance(skill.queries[0]), "signed distance")


# ============================================================================= reach
@pytest.fixture(scope="module")
def reach_run(tmp_path_factory) -> dict[str, Any]:
    robot = KinematicRobot()
    target = np.array([0.2, -0.15, 0.05])
    q0, goal = robot.read_arm(), robot.kinematics.inverse_kinematics(target)
    s = np.linspace(0.0, 1.0, 145)[:, None]
    dmp = DMP.fit(q0 + (goal - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), 1 / 120)

    class OneMovement:
        def query(self, target_m):
            return dmp

    ctl = ReachController(robot, OneMovement(), KnownTargetEstimator(target))
    outcome = ctl.run()
    assert outcome.success, outcome.reason
    folder = tmp_path_factory.mktemp("log")
    ctl.log.save(folder / "log.json")
    ctl.log.save(folder / "log.npz")
    return Quiet(
        name="reach log",
        json=json.loads((folder / "log.json").read_text(encoding="utf-8")),
        npz=(folder / "log.npz").read_bytes(),
    )


@examples(40)
@given(data=st.data(), fmt=st.sampled_from(["json", "npz", "bytes"]))
def test_reach_log_load(reach_run, data, fmt):
    with scratch() as tmp:
        if fmt == "json":
            path = tmp / "l.json"
            path.write_text(_mutate_json(data, reach_run["json"]), encoding="utf-8")
        elif fmt == "npz":
            path = tmp / "l.npz"
            arrays = npz_arrays(reach_run["npz"])
            key = data.draw(st.sampled_from(sorted(arrays)), label="array")
            new = _tamper_array(data, arrays[key])
            if new is None:
                del arrays[key]
            else:
                arrays[key] = new
            path.write_bytes(npz_bytes(arrays))
        else:
            path = tmp / "l.npz"
            path.write_bytes(_mutate_bytes(data, reach_run["npz"]))
        ok, log = attempt("ReachLog.load", ReachLog.load, path)
        if ok:
            assert math.isfinite(log.rate_hz) and log.rate_hz > 0, "a log with a bad rate"
            assert 0 <= len(log) <= log.capacity


@examples(50)
@given(
    changes=st.dictionaries(
        st.sampled_from([f.name for f in __import__("dataclasses").fields(ReachConfig)])
        | st.just("no_such_setting"),
        bad_scalars | json_trees,
        min_size=1,
        max_size=3,
    )
)
def test_reach_config_from_dict(changes):
    d = ReachConfig().to_dict()
    d.update(changes)
    ok, cfg = attempt("ReachConfig.from_dict", ReachConfig.from_dict, d)
    if ok:
        for k, v in cfg.to_dict().items():
            if isinstance(v, float | int) and not isinstance(v, bool):
                assert math.isfinite(v), f"{k} = {v} accepted"
        assert cfg.to_dict() == ReachConfig.from_dict(cfg.to_dict()).to_dict()


@examples(15)
@given(doc=json_trees)
def test_reach_config_from_any_json(doc):
    attempt("ReachConfig.from_dict", ReachConfig.from_dict, doc)


@examples(50)
@given(data=st.data())
def test_target_path_from_csv(data):
    path0 = TargetPath([0.0, 0.5, 1.0], [[0.2, -0.15, 0.05], [0.2, -0.1, 0.05], [0.18, -0.1, 0.06]])
    with scratch() as tmp:
        path = tmp / "p.csv"
        path0.to_csv(path)
        path.write_bytes(_mutate_text(data, path.read_text(encoding="utf-8")))
        ok, tp = attempt("TargetPath.from_csv", TargetPath.from_csv, path)
    if ok:
        for t in (-1.0, 0.0, 0.25, 0.7, 2.0, float(tp.times_s[-1])):
            assert_finite(tp.position(t), "target position")
        assert_finite(tp.max_speed_m_s, "target speed")


# ============================================================================= vision
@pytest.fixture(scope="module")
def calibration_dict() -> Quiet:
    intr = CameraIntrinsics(300.0, 301.0, 159.5, 119.5, 320, 240, (0.01, -0.02, 0.0, 0.0, 0.0))
    cam = CameraCalibration(intr, 0.12, 5, (0.1, 0.1, 0.12, 0.13, 0.11))
    cal = StereoCalibration(
        cam, cam, np.eye(3), np.array([-0.06, 0.0, 0.0]), 0.2, 5, Chessboard(9, 6, 0.025)
    )
    return Quiet(name="calibration", doc=cal.to_dict())


@examples(50)
@given(data=st.data())
def test_stereo_calibration_load(calibration_dict, data):
    with scratch() as tmp:
        path = tmp / "cal.json"
        if data.draw(st.booleans(), label="as bytes"):
            raw = json.dumps(calibration_dict.doc).encode()
            path.write_bytes(_mutate_bytes(data, raw))
        else:
            path.write_text(_mutate_json(data, calibration_dict.doc), encoding="utf-8")
        ok, cal = attempt("StereoCalibration.load", StereoCalibration.load, path)
    if ok:
        for eye in (cal.left, cal.right):
            k = eye.intrinsics
            assert_finite([k.fx, k.fy, k.cx, k.cy, *k.dist, eye.rms_px], "intrinsics")
        assert_finite(cal.rotation, "rotation"), assert_finite(cal.translation_m, "translation")
        assert_finite(cal.baseline_m, "baseline")
        assert cal.baseline_m > 0, "a stereo rig without a baseline"


@examples(30)
@given(data=st.data())
def test_read_image_damaged(data):
    import cv2

    from gpdmp.perception import read_image

    img = (np.arange(24 * 32 * 3) % 251).astype(np.uint8).reshape(24, 32, 3)
    ok_png, png = cv2.imencode(".png", img)
    assert ok_png
    with scratch() as tmp:
        path = tmp / "i.png"
        path.write_bytes(_mutate_bytes(data, png.tobytes()))
        ok, out = attempt("read_image", read_image, path)
    if ok:
        assert out.dtype == np.uint8 and out.ndim in (2, 3)


# ============================================================================= summary
def test_zz_fuzz_summary(capsys):
    """Print how many bad inputs this module tried (run the module alone to see all)."""
    total = sum(TRIED.values())
    lines = [f"{k}: {v}" for k, v in sorted(TRIED.items())]
    with capsys.disabled():
        print(f"\n[gpdmp fuzz] {total} adversarial calls in this process:\n  " + "\n  ".join(lines))
    out = os.environ.get("GPDMP_FUZZ_COUNT_FILE")
    if out:
        Path(out).write_text(json.dumps(dict(TRIED), indent=1), encoding="utf-8")
    assert all(v >= 0 for v in TRIED.values())
