"""Saving and loading a skill: a folder of skill.json, data.npz and gp.npz; no pickle.

The folder is written under a temporary name and swapped into place (the previous
skill is put back if the swap fails), so a skill on disk is replaced whole or not
at all. ``skill.json`` holds a content hash (sha256 over it and every array): a
changed file is refused at load time, and every field is validated on its own.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp._io import atomic_write, atomic_write_text, load_json, load_npz, make_temp_dir
from gpdmp.core.dmp import DMP
from gpdmp.core.gp import GaussianProcess
from gpdmp.core.gp_sparse import gp_from_npz_arrays
from gpdmp.errors import GpdmpError, SkillError
from gpdmp.learning.skill.checks import (
    MAX_ANGLE_RAD,
    _check_parameters,
    _check_positions,
)
from gpdmp.learning.skill.context import load_context
from gpdmp.learning.skill.kinematics import DEFAULT_REFINE_STEPS, RefiningKinematics
from gpdmp.learning.skill.layout import ParameterLayout, SkillRobot
from gpdmp.learning.skill.refusal import DEFAULT_MAX_RELATIVE_STD, RefusalPolicy
from gpdmp.learning.workspace import Workspace

if TYPE_CHECKING:
    from gpdmp.learning.skill.model import Skill

#: Version of the folder layout written by :meth:`Skill.save`.
SKILL_FORMAT_VERSION = 1
_MAGIC = "gpdmp-skill"
#: Key of the content hash in skill.json (sha256 over skill.json and every array).
HASH_KEY = "content_sha256"


def _meta_and_data(skill: Skill) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """skill.json's record and data.npz's arrays of a skill (before the hash)."""
    meta: dict[str, Any] = {
        "format": _MAGIC,
        "version": SKILL_FORMAT_VERSION,
        "layout": skill.layout.to_dict(),
        "query_kind": skill.query_kind,
        "max_goal_std_rad": skill.max_goal_std_rad,
        "max_relative_std": skill.max_relative_std,
        "endpoint_outputs": skill.endpoint_outputs,
        "refine": skill.refine,
        "refine_steps": skill.refine_steps,
        "demo_ids": skill.demo_ids,
        "settings": skill.settings,
        "template": skill._template.to_dict(),
        "workspace": skill.workspace.to_dict(),
        "robot": None if skill.robot is None else skill.robot.to_dict(),
    }
    data = {
        "queries": skill._queries,
        "parameters": skill._parameters,
        "starts": skill._starts,
        "endpoints": skill._endpoints,
        "start": skill._template.y0,
    }
    if skill.context != "position":  # position skills keep the earlier layout
        meta["context"] = skill._context.to_meta()
        data["context"] = skill._context.columns
    return meta, data


def save(skill: Skill, path: str | os.PathLike[str]) -> Path:
    """:meth:`Skill.save`: write the folder under a temporary name and swap it into place."""
    path = Path(path)
    if path.exists():
        if not path.is_dir() or (any(path.iterdir()) and not (path / "skill.json").is_file()):
            raise SkillError(f"{str(path)!r} exists and is not a saved gpdmp skill")
    parent = path.parent if str(path.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(parent, path.name)
    old: Path | None = None
    try:
        meta, data = _meta_and_data(skill)
        gp_arrays = skill.gp.npz_arrays()
        meta = json.loads(json.dumps(meta))  # the form it has when read back
        meta[HASH_KEY] = content_hash(meta, data, gp_arrays)
        with atomic_write(tmp / "data.npz", "wb", error_cls=SkillError) as fh:
            np.savez(fh, **data)
        GaussianProcess._save_npz(tmp / "gp.npz", gp_arrays)
        atomic_write_text(tmp / "skill.json", json.dumps(meta, indent=1), error_cls=SkillError)
        if path.exists():
            old = make_temp_dir(parent, path.name, ".old")
            os.replace(path, old / "skill")
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            # the final rename failed: put the previous skill back where it was
            if (old / "skill").exists() and not path.exists():
                with contextlib.suppress(OSError):
                    os.replace(old / "skill", path)
            if not (old / "skill").exists():
                shutil.rmtree(old, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return path


def _read(path: Path) -> tuple[dict[str, Any], Any, Any]:
    """skill.json, data.npz and gp.npz of a saved skill, the format and hash checked."""
    where = str(path)
    if not (path / "skill.json").is_file():
        raise SkillError(f"{where!r} is not a saved gpdmp skill (no skill.json)")
    meta = load_json(path / "skill.json", error_cls=SkillError, what="skill.json", allow_nan=True)
    if not isinstance(meta, dict) or meta.get("format") != _MAGIC:
        raise SkillError(f"{where!r} is not a saved gpdmp skill")
    version = meta.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise SkillError(f"{where!r}: skill.json has an invalid version {version!r}")
    if version > SKILL_FORMAT_VERSION:
        raise SkillError(
            f"skill format version {version} is newer than this gpdmp's ({SKILL_FORMAT_VERSION})"
        )
    try:
        arrays = load_npz(
            path / "data.npz",
            SkillError,
            "gpdmp skill data file",
            required=("queries", "parameters", "starts", "endpoints", "start"),
        )
        gp_arrays = load_npz(
            path / "gp.npz", SkillError, "saved gpdmp Gaussian process", required=("meta",)
        )
    except OSError as exc:
        raise SkillError(f"{where!r} is an incomplete or damaged skill: {exc}") from exc
    stored = meta.get(HASH_KEY)
    if stored is not None:
        if not isinstance(stored, str) or stored != content_hash(meta, arrays, gp_arrays):
            raise SkillError(
                f"skill file {where!r} was modified or damaged (hash mismatch): "
                "skill.json, data.npz or gp.npz changed after it was saved"
            )
    return meta, arrays, gp_arrays


def _build(
    cls: type[Skill],
    path: Path,
    read: tuple[dict[str, Any], Any, Any],
    kinematics: RefiningKinematics | None,
) -> Skill:
    """The skill of validated files (KeyError, TypeError, ... on a malformed one)."""
    from gpdmp.learning.skill.model import Refinement, SkillData

    meta, arrays, gp_arrays = read
    _validate_meta(meta)
    lay = meta["layout"]
    layout = ParameterLayout(lay["n_joints"], lay["n_basis"], tuple(lay["joint_names"]))
    _validate_data(arrays, layout, meta)
    gp = gp_from_npz_arrays(gp_arrays, str(path / "gp.npz"))
    base = DMP.from_dict(meta["template"])
    if (base.n_dims, base.n_basis) != (layout.n_joints, layout.n_basis):
        raise SkillError("the template DMP does not match the layout")
    data = SkillData(
        layout=layout,
        template=DMP.from_parameters(base, y0=arrays["start"]),
        queries=arrays["queries"],
        parameters=arrays["parameters"],
        starts=arrays["starts"],
        endpoints=arrays["endpoints"],
        query_kind=meta["query_kind"],
        demo_ids=meta["demo_ids"],
    )
    refinement = Refinement(
        kinematics,
        bool(meta.get("endpoint_outputs", False)),
        bool(meta.get("refine", False)) and kinematics is not None,
        int(meta.get("refine_steps", DEFAULT_REFINE_STEPS)),
    )
    return cls(
        data,
        gp,
        Workspace.from_dict(meta["workspace"]),
        refusal=RefusalPolicy(
            meta["max_goal_std_rad"],
            float(meta.get("max_relative_std", DEFAULT_MAX_RELATIVE_STD)),
        ),
        refinement=refinement,
        context=load_context(meta, arrays, len(arrays["queries"])),
        robot=None if meta.get("robot") is None else SkillRobot.from_dict(meta["robot"]),
        settings=meta["settings"],
    )


def _check_gp(skill: Skill, where: str) -> None:
    """SkillError unless the loaded GP agrees with the skill's data and can refuse."""
    gp, layout = skill.gp, skill.layout
    n_out = layout.n_params + (3 if skill.endpoint_outputs else 0)
    if gp.n_outputs != n_out or gp.n_train != len(skill._queries):
        raise SkillError(f"{where!r}: the GP does not match the skill's data")
    Y = gp._Y
    if not (
        np.array_equal(gp._X, skill._gp_inputs())
        and np.array_equal(Y[:, : layout.n_params], skill._parameters)
    ):
        raise SkillError(f"{where!r}: the GP's training data differ from the skill's data")
    if not skill._prior_ok:
        raise SkillError(
            f"{where!r}: the GP's prior deviation of the goal "
            f"{skill._prior_std[layout.goal].tolist()} rad is not finite and positive, "
            "so the uncertainty refusal cannot work (a damaged skill)"
        )


def load(
    cls: type[Skill], path: str | os.PathLike[str], kinematics: RefiningKinematics | None
) -> Skill:
    """:meth:`Skill.load`: read, check the hash, validate every field, build, cross-check."""
    path = Path(path)
    where = str(path)
    read = _read(path)
    try:
        skill = _build(cls, path, read, kinematics)
    except (KeyError, TypeError, ValueError, OSError, AttributeError) as exc:
        if isinstance(exc, GpdmpError):
            raise SkillError(f"{where!r}: {exc}") from exc
        raise SkillError(f"{where!r} is an incomplete or damaged skill: {exc}") from exc
    _check_gp(skill, where)
    return skill


def content_hash(
    meta: Mapping[str, Any], data: Mapping[str, np.ndarray], gp_arrays: Mapping[str, np.ndarray]
) -> str:
    """The sha256 (hex) of a saved skill: skill.json without its hash, then every array.

    Canonical order: skill.json as ``json.dumps(sort_keys=True)`` without
    :data:`HASH_KEY`, then the arrays of ``data.npz`` and of ``gp.npz``, each sorted by
    name, each as its name, dtype, shape and C-order bytes.
    """
    h = hashlib.sha256(b"gpdmp-skill-hash-v1\0skill.json\0")
    body = {k: v for k, v in meta.items() if k != HASH_KEY}
    h.update(json.dumps(body, sort_keys=True, separators=(",", ":")).encode("utf-8"))
    for fname, arrs in (("data.npz", data), ("gp.npz", gp_arrays)):
        h.update(f"\0{fname}\0{len(arrs)}\0".encode())
        for name in sorted(arrs):
            a = np.asarray(arrs[name])
            h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
            flat = np.ascontiguousarray(a).reshape(-1)
            h.update(memoryview(flat.view(np.uint8)))
    return h.hexdigest()


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_pos(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < math.inf


def _validate_meta(meta: Mapping[str, Any]) -> None:
    """Types and ranges of skill.json's fields (SkillError naming the first bad one)."""

    def bad(key: str, value: Any, want: str) -> SkillError:
        return SkillError(f"skill.json: {key!r} must be {want}, got {value!r}"[:300])

    lay = meta["layout"]
    if not isinstance(lay, dict):
        raise bad("layout", lay, "an object")
    for key in ("n_joints", "n_basis"):
        if not _is_int(lay.get(key)) or not 1 <= lay[key] <= 10_000:
            raise bad(f"layout.{key}", lay.get(key), "an integer in 1..10000")
    names = lay.get("joint_names")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise bad("layout.joint_names", names, "a list of names")
    if meta["query_kind"] not in ("endpoint", "camera_endpoint"):
        raise bad("query_kind", meta["query_kind"], "'endpoint' or 'camera_endpoint'")
    v = meta["max_goal_std_rad"]
    if v is not None and not _is_pos(v):
        raise bad("max_goal_std_rad", v, "null or a positive finite number (rad)")
    v = meta.get("max_relative_std", DEFAULT_MAX_RELATIVE_STD)
    if not _is_pos(v):
        raise bad("max_relative_std", v, "a positive finite number")
    for key in ("endpoint_outputs", "refine"):
        if not isinstance(meta.get(key, False), bool):
            raise bad(key, meta.get(key), "true or false")
    v = meta.get("refine_steps", DEFAULT_REFINE_STEPS)
    if not _is_int(v) or not 1 <= v <= 1000:
        raise bad("refine_steps", v, "an integer in 1..1000")
    ids = meta["demo_ids"]
    if not isinstance(ids, list) or not all(i is None or _is_int(i) for i in ids):
        raise bad("demo_ids", ids, "a list of integers or nulls")
    for key in ("settings", "template", "workspace"):
        if not isinstance(meta[key], dict):
            raise bad(key, meta[key], "an object")


def _validate_data(
    arrays: Mapping[str, np.ndarray], layout: ParameterLayout, meta: Mapping[str, Any]
) -> None:
    """Shapes, finiteness and plausibility of data.npz (SkillError naming the fault)."""
    q = arrays["queries"]
    n = q.shape[0] if q.ndim == 2 else -1
    d, p = layout.n_joints, layout.n_params
    shapes = {
        "queries": (n, 3),
        "parameters": (n, p),
        "starts": (n, d),
        "endpoints": (n, 3),
        "start": (d,),
    }
    for key, shape in shapes.items():
        a = arrays[key]
        if a.dtype.kind != "f" or a.shape != shape or n < 2:
            raise SkillError(
                f"data.npz: {key!r} must be a float array of shape {shape} (n >= 2), "
                f"got {a.dtype} {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise SkillError(f"data.npz: {key!r} contains NaN or inf")
    if len(meta["demo_ids"]) != n:
        raise SkillError(f"skill.json: {len(meta['demo_ids'])} demo_ids for {n} demonstrations")
    _check_positions(q, "data.npz: the queries")
    _check_positions(arrays["endpoints"], "data.npz: the endpoints")
    _check_parameters(arrays["parameters"], arrays["starts"], layout, "data.npz: demonstration")
    if not np.all(np.abs(arrays["start"]) <= MAX_ANGLE_RAD):
        raise SkillError(f"data.npz: the start posture is beyond +-{MAX_ANGLE_RAD:g} rad")
