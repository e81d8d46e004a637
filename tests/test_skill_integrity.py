"""A saved skill is what was saved, and nothing non-finite ever leaves a skill.

Every test here edits a saved skill the way a damaged disk or a user with an editor
would, or breaks a skill's state in memory, and checks that the skill refuses with a
:class:`~gpdmp.errors.SkillError` instead of answering with NaN, zero deviations or a
workspace that contains everything.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import threading
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError, UncertainQueryError
from gpdmp.learning.database import Demonstration
from gpdmp.learning.skill import HASH_KEY, Skill, content_hash

TARGET = np.array([0.16, 0.02, 0.1])


def _dmps(scale: float = 1.0) -> tuple[np.ndarray, list[DMP]]:
    t = np.linspace(0.0, 1.0, 61)[:, None]
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    targets = np.array([[x, y, 0.1] for x in (0.1, 0.15, 0.2) for y in (-0.1, 0.0, 0.1)])
    goals = np.column_stack([targets[:, 0] * 3, targets[:, 1] * 2])
    return targets, [DMP.fit(mj * g * scale, 1 / 60, 6) for g in goals]


@pytest.fixture(scope="module")
def skill() -> Skill:
    return Skill.from_dmps(*_dmps())


@pytest.fixture
def saved(skill, tmp_path) -> Path:
    return skill.save(tmp_path / "skill")


# ----------------------------------------------------------------------------- helpers
def _edit_json(path: Path, edit: Callable[[dict], None], *, rehash: bool) -> None:
    meta = json.loads((path / "skill.json").read_text())
    edit(meta)
    if rehash:
        _rehash(path, meta)
    (path / "skill.json").write_text(json.dumps(meta))


def _edit_npz(path: Path, name: str, edit: Callable[[dict], None], *, rehash: bool) -> None:
    arrays = dict(np.load(path / name, allow_pickle=False))
    edit(arrays)
    np.savez(path / name, **arrays)
    if rehash:
        meta = json.loads((path / "skill.json").read_text())
        _rehash(path, meta)
        (path / "skill.json").write_text(json.dumps(meta))


def _rehash(path: Path, meta: dict) -> None:
    """What a deliberate editor would do: recompute the hash after the edit."""
    data = dict(np.load(path / "data.npz", allow_pickle=False))
    gp = dict(np.load(path / "gp.npz", allow_pickle=False))
    meta[HASH_KEY] = content_hash(meta, data, gp)


def _set(key: str, value) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        d[key] = value

    return edit


def _set_item(key: str, index, value) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        d[key][index] = value

    return edit


# ----------------------------------------------------------------------------- the hash
def test_save_writes_a_content_hash_and_load_is_bit_identical(skill, saved) -> None:
    meta = json.loads((saved / "skill.json").read_text())
    assert isinstance(meta[HASH_KEY], str) and len(meta[HASH_KEY]) == 64
    back = Skill.load(saved)
    a, b = skill.query(TARGET), back.query(TARGET)
    assert np.array_equal(a.goal, b.goal) and np.array_equal(a.goal_std_rad, b.goal_std_rad)
    assert np.array_equal(a.dmp.weights, b.dmp.weights) and a.duration_s == b.duration_s


@pytest.mark.parametrize(
    ("name", "edit"),
    [
        ("skill.json", _set("max_relative_std", 0.9)),
        ("skill.json", _set("demo_ids", [7] * 9)),
        ("data.npz", _set_item("starts", (0, 0), 0.125)),
        ("gp.npz", _set_item("g0_alpha", (0, 0), 1.5)),
        ("gp.npz", _set("extra", np.zeros(2))),
    ],
)
def test_any_change_is_a_hash_mismatch(saved, name, edit) -> None:
    if name == "skill.json":
        _edit_json(saved, edit, rehash=False)
    else:
        _edit_npz(saved, name, edit, rehash=False)
    with pytest.raises(
        SkillError, match=r"skill file .* was modified or damaged \(hash mismatch\)"
    ):
        Skill.load(saved)


def test_an_old_skill_without_a_hash_loads_with_validation(skill, saved) -> None:
    _edit_json(saved, lambda m: m.pop(HASH_KEY), rehash=False)
    back = Skill.load(saved)
    assert np.array_equal(back.query(TARGET).goal, skill.query(TARGET).goal)
    # ... and is still validated
    _edit_npz(saved, "gp.npz", _set_item("g0_alpha", (0, 0), np.nan), rehash=False)
    with pytest.raises(SkillError, match="NaN"):
        Skill.load(saved)


def test_a_wrong_typed_hash_is_refused(saved) -> None:
    _edit_json(saved, _set(HASH_KEY, 12), rehash=False)
    with pytest.raises(SkillError, match="hash mismatch"):
        Skill.load(saved)


# ------------------------------------------------- validation stands without the hash
@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_set_item("g0_alpha", (0, 0), np.nan), "'g0_alpha' contains NaN"),
        (_set_item("g0_theta", 0, np.nan), "'g0_theta' contains NaN"),
        (_set_item("g0_L", (2, 1), np.nan), "'g0_L' contains NaN"),
        (_set_item("y_scale", 0, 0.0), "'y_scale' must be positive"),
        (_set_item("y_scale", 1, -1.0), "'y_scale' must be positive"),
        (_set_item("g0_L", (0, 0), 1e-9), "factor of group 'goal' does not match"),
    ],
)
def test_a_rehashed_edit_of_the_gp_is_refused(saved, edit, message) -> None:
    """NaN in g0_alpha/g0_theta gave NaN goals; NaN in g0_L or y_scale = 0 gave
    zero deviations (the refusal off). Refused even when the editor recomputes the hash."""
    _edit_npz(saved, "gp.npz", edit, rehash=True)
    with pytest.raises(SkillError, match=message):
        Skill.load(saved)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_set_item("parameters", (0, 0), np.inf), "'parameters' contains NaN or inf"),
        (_set_item("parameters", (0, 0), 1e6), "goal holds 1e\\+06 rad"),
        (_set_item("parameters", (0, -1), -1.0), "duration is -1 s"),
        (_set_item("queries", (0, 0), 1e5), "queries hold 1e\\+05 m"),
        (_set("start", np.zeros(3)), "'start' must be a float array of shape \\(2,\\)"),
        (_set("queries", np.zeros((9, 2))), "'queries' must be a float array"),
        (_set("queries", np.array(["a"] * 9)), "'queries' must be a float array"),
    ],
)
def test_a_rehashed_edit_of_the_data_is_refused(saved, edit, message) -> None:
    _edit_npz(saved, "data.npz", edit, rehash=True)
    with pytest.raises(SkillError, match=message):
        Skill.load(saved)


def test_training_data_must_agree_between_the_gp_and_the_skill(saved) -> None:
    _edit_npz(saved, "data.npz", _set_item("queries", (0, 0), 0.1001), rehash=True)
    with pytest.raises(SkillError, match="training data differ"):
        Skill.load(saved)


def _radii(value: float) -> Callable[[dict], None]:
    def edit(m: dict) -> None:
        m["workspace"]["radii_m"] = [[value] * 3 for _ in m["workspace"]["radii_m"]]

    return edit


def _nested_layout(m: dict) -> None:
    m["settings"] = {"x": json.loads("[" * 500 + "]" * 500)}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_radii(1e6), "workspace radius 1e\\+06 m is above the plausible 10 m"),
        (_set("version", "abc"), "invalid version 'abc'"),
        (_set("version", True), "invalid version True"),
        (_set("max_relative_std", "0.5"), "'max_relative_std' must be a positive"),
        (_set("max_relative_std", 0.0), "'max_relative_std' must be a positive"),
        (_set("max_goal_std_rad", -1), "'max_goal_std_rad' must be null or a positive"),
        (_set("demo_ids", 5), "'demo_ids' must be a list"),
        (_set("demo_ids", ["a"] * 9), "'demo_ids' must be a list"),
        (_set("demo_ids", [None] * 3), "3 demo_ids for 9"),
        (_set("refine_steps", 1.5), "'refine_steps' must be an integer"),
        (_set("refine", "yes"), "'refine' must be true or false"),
        (_set("query_kind", 3), "'query_kind' must be"),
        (_set("layout", {"n_joints": "2", "n_basis": 6, "joint_names": ["a", "b"]}), "n_joints"),
        (_set("layout", [1, 2]), "'layout' must be an object"),
        (_set("settings", "x"), "'settings' must be an object"),
        (_set("template", None), "'template' must be an object"),
        (_set("workspace", {"format": "gpdmp-workspace", "version": "2"}), "invalid version"),
        (_nested_layout, "nested too deeply"),
    ],
)
def test_a_rehashed_edit_of_skill_json_is_refused(saved, edit, message) -> None:
    _edit_json(saved, edit, rehash=True)
    with pytest.raises(SkillError, match=message):
        Skill.load(saved)


def test_deeply_nested_skill_json_is_a_skill_error(saved) -> None:
    (saved / "skill.json").write_text("[" * 30_000 + "]" * 30_000)  # 60 kB
    with pytest.raises(SkillError, match="nested too deeply"):
        Skill.load(saved)


def test_a_fifo_in_place_of_data_npz_is_refused_without_blocking(saved) -> None:
    os.unlink(saved / "data.npz")
    os.mkfifo(saved / "data.npz")
    box: list[BaseException | None] = []

    def load() -> None:
        try:
            Skill.load(saved)
            box.append(None)
        except BaseException as exc:
            box.append(exc)

    t = threading.Thread(target=load, daemon=True)
    t.start()
    t.join(20.0)
    assert not t.is_alive(), "Skill.load blocked on a FIFO"
    assert isinstance(box[0], SkillError) and "not a regular file" in str(box[0])


def test_a_huge_declared_array_in_gp_npz_is_refused(saved, tmp_path) -> None:
    import io
    import zipfile

    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        head, {"descr": "<f8", "fortran_order": False, "shape": (1_600_000_000,)}
    )
    with zipfile.ZipFile(saved / "gp.npz", "a") as zf:
        zf.writestr("huge.npy", head.getvalue() + bytes(64))
    with pytest.raises(SkillError, match="declares 12800000000 bytes"):
        Skill.load(saved)


# ----------------------------------------------------------------------------- queries
def _broken_copy(skill: Skill, how: str) -> Skill:
    s = skill.copy()
    g = s.gp._groups[0]  # the goal group
    if how == "alpha":
        g.alpha_y[0, 0] = np.nan
        s.gp._A[0, 0] = np.nan
    elif how == "L":
        g.L[3, 1] = np.nan
    return s


@pytest.mark.parametrize("how", ["alpha", "L"])
def test_a_broken_gp_never_gives_a_nonfinite_answer(skill, how) -> None:
    s = _broken_copy(skill, how)
    for call in (
        lambda: s.query(TARGET),
        lambda: s.query(TARGET, extrapolate=True),
        lambda: s.query_batch(np.stack([TARGET, TARGET + 0.01])),
        lambda: s.trajectory(TARGET),
    ):
        with pytest.raises(SkillError, match="non-finite"):
            call()


def test_the_refusal_works_when_the_prior_is_broken(skill) -> None:
    """A zero or NaN prior deviation made the limit 0 or NaN: every query was accepted."""
    for bad in (0.0, np.nan):
        s = skill.copy()
        ys = np.full_like(s.gp._ys, bad)  # every deviation becomes 0 (or NaN)
        s.gp._pre = dataclasses.replace(s.gp._pre, y_scale=ys)
        s.gp._ys = ys
        s._update_prior()
        with pytest.raises((UncertainQueryError, SkillError)):
            s.query(TARGET)
        with pytest.raises((UncertainQueryError, SkillError)):
            s.query_batch(TARGET[None])


def test_max_std_must_be_positive_and_finite(skill) -> None:
    for bad in (np.nan, 0.0, -1.0, np.inf):
        with pytest.raises(SkillError, match="max_std must be a positive"):
            skill.query(TARGET, max_std=bad)


def test_a_nonfinite_or_zero_duration_is_refused(skill) -> None:
    p = skill.parameters[0].copy()
    for bad in (np.inf, np.nan, 0.0):
        p[-1] = bad
        with pytest.raises(SkillError, match="predicted duration"):
            skill.dmp_from_parameters(p)


def _demos(**change) -> list[Any]:
    """Demonstrations; the changed one is a plain record, past the database's own checks.

    ``Demonstration`` itself refuses such values (plausibility limits); the skill
    must refuse them too when they come from any other object with the same fields.
    """
    t = np.linspace(0.0, 1.0, 61)[:, None]
    out = []
    for i, x in enumerate((0.1, 0.15, 0.2, 0.12)):
        q = np.hstack([t * x, t * (1 - x)])
        kw = {"rate_hz": 60.0, "endpoint": np.array([x, 0.0, 0.1])}
        if i == 2:
            q = q * change.get("scale", 1.0)
            kw["rate_hz"] = change.get("rate_hz", 60.0)
            if change:
                out.append(SimpleNamespace(positions=q, joint_names=("a", "b"), **kw))
                out[-1].camera_endpoint = None
                continue
        out.append(Demonstration(q, joint_names=("a", "b"), **kw))
    return out


def test_absurd_demonstrations_through_the_api_give_a_clear_error() -> None:
    """1e300 rad or 1e-300 Hz (the importer refuses them; the API must too, not NaN)."""
    with pytest.raises(SkillError, match=r"joint values must be finite and within \+-100 rad"):
        Skill.from_demonstrations(_demos(scale=1e300), n_basis=5)
    with pytest.raises(SkillError, match="rate 1e-300 Hz is not in"):
        Skill.from_demonstrations(_demos(rate_hz=1e-300), n_basis=5)
    targets, dmps = _dmps()
    big = _dmps(scale=1e300)[1]
    with pytest.raises(SkillError, match=r"dmps\[4\]: the goal holds"):
        Skill.from_dmps(targets, dmps[:4] + big[4:5] + dmps[5:])
    slow = DMP.fit(np.linspace(0, 1, 61)[:, None] * [1.0, 2.0], 1e300, 6)
    with pytest.raises(SkillError, match=r"dmps\[0\]: the duration is 6e\+301 s"):
        Skill.from_dmps(targets, [slow, *dmps[1:]])
    with pytest.raises(SkillError, match="queries hold"):
        Skill.from_dmps(targets * 1e6, dmps)


def test_a_valid_skill_round_trips_through_copytree(skill, saved, tmp_path) -> None:
    """Copying the folder (new mtimes, new place) keeps the hash valid."""
    other = tmp_path / "copy"
    shutil.copytree(saved, other)
    assert np.array_equal(Skill.load(other).query(TARGET).goal, skill.query(TARGET).goal)
