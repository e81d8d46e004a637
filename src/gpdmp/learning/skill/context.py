"""The task parameters of a skill beyond the position: yaw, full pose or metadata columns.

A skill's context (:meth:`Skill.from_demonstrations`, ``context=``) extends the
GP's 3-D query by columns: ``"position_yaw"`` adds (cos yaw, sin yaw) of the final
tool frame, ``"pose"`` the 3 tangent coordinates of its rotation in a
:class:`gpdmp.core.rotation.TangentChart`, a list of metadata keys those numbers.
:class:`SkillContext` holds the training columns and the demonstrated range, turns
a query's orientation or values into columns and checks them against the range.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.core import rotation as rot
from gpdmp.errors import OutsideWorkspaceError, SkillError
from gpdmp.learning.workspace import ContextRange

CONTEXTS = ("position", "position_yaw", "pose")


def _context_spec(context: Any) -> tuple[str, tuple[str, ...]]:
    """(kind, keys) of a ``context=`` argument: a built-in name or a list of metadata keys."""
    if isinstance(context, str):
        if context not in CONTEXTS:
            raise SkillError(
                f"context must be 'position', 'position_yaw', 'pose' or a list of metadata "
                f"keys, got {context!r}"
            )
        return context, ()
    try:
        keys = tuple(context)
    except TypeError:
        raise SkillError(
            f"context must be a name or a list of metadata keys, got {context!r}"
        ) from None
    if not keys or not all(isinstance(k, str) and k for k in keys) or len(set(keys)) != len(keys):
        raise SkillError(f"context keys must be distinct non-empty strings, got {context!r}")
    return "keys", keys


def _context_width(kind: str, keys: Sequence[str]) -> int:
    return {"position": 0, "position_yaw": 2, "pose": 3}.get(kind, len(keys))


def _demo_rotations(demos: Sequence[Any], arm: Any | None) -> np.ndarray:
    """The final tool rotation of each demonstration (n, 3, 3): the arm's, else the metadata's."""
    if arm is not None and hasattr(arm, "tip_pose"):
        q_end = np.stack([np.asarray(d.positions, dtype=float)[-1] for d in demos])
        return np.asarray(arm.tip_pose(q_end), dtype=float)[:, :3, :3]
    out = []
    for d in demos:
        quat = (getattr(d, "metadata", None) or {}).get("final_quat_wxyz")
        if quat is None:
            raise SkillError(
                f"demonstration {d.id} has no final hand orientation: its metadata lacks "
                "'final_quat_wxyz' and no robot with tip_pose was given (robot=...)"
            )
        out.append(rot.to_matrix(np.asarray(quat, dtype=float)))
    return np.stack(out)


def _demo_yaws(demos: Sequence[Any], arm: Any | None) -> np.ndarray:
    """The final tool yaw of each demonstration (n,), rad."""
    if arm is not None and hasattr(arm, "tip_pose"):
        return np.asarray(rot.yaw_of(_demo_rotations(demos, arm)), dtype=float)
    out = []
    for d in demos:
        meta = getattr(d, "metadata", None) or {}
        if "final_yaw_rad" in meta:
            out.append(float(meta["final_yaw_rad"]))
        elif "final_quat_wxyz" in meta:
            out.append(float(rot.yaw_of(_demo_rotations([d], None)[0])))
        else:
            raise SkillError(
                f"demonstration {d.id} has no final yaw: its metadata lacks 'final_yaw_rad' "
                "and no robot with tip_pose was given (robot=...)"
            )
    return np.asarray(out, dtype=float)


def _demo_keys(demos: Sequence[Any], keys: Sequence[str]) -> np.ndarray:
    out = np.empty((len(demos), len(keys)))
    for i, d in enumerate(demos):
        meta = getattr(d, "metadata", None) or {}
        for j, k in enumerate(keys):
            v = meta.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SkillError(
                    f"demonstration {d.id}: the context key {k!r} must be a finite number in "
                    f"its metadata, got {v!r}"
                )
            out[i, j] = float(v)
    return out


def _fit_context_range(
    kind: str, keys: Sequence[str], cols: np.ndarray, chart: Any | None
) -> ContextRange | None:
    if kind == "position":
        return None
    if kind == "position_yaw":
        return ContextRange.fit_yaw(rot.cs_to_yaw(cols))
    if kind == "pose":
        # the log map's norm is the geodesic angle from the chart's reference
        ref = rot.to_quaternion(chart.reference)
        return ContextRange.fit_pose(ref, np.linalg.norm(cols, axis=1))
    return ContextRange.fit_columns(keys, cols)


@dataclass
class SkillContext:
    """A skill's context: its kind, training columns, tangent chart and demonstrated range.

    Attributes
    ----------
    kind
        ``"position"`` (no columns: the paper's query), ``"position_yaw"``,
        ``"pose"`` or ``"keys"``.
    keys
        The metadata keys of a ``"keys"`` context, else ().
    columns
        The training context columns (n, k) (k = 0 for ``"position"``).
    chart
        The :class:`gpdmp.core.rotation.TangentChart` of a ``"pose"`` context, else None.
    range
        The demonstrated range (:class:`gpdmp.learning.workspace.ContextRange`), None
        for ``"position"``.
    """

    kind: str
    keys: tuple[str, ...]
    columns: np.ndarray
    chart: Any | None = None
    range: ContextRange | None = None

    @classmethod
    def build(
        cls,
        context: Any,
        n: int,
        columns: Any | None = None,
        chart: Any | None = None,
        context_range: ContextRange | None = None,
    ) -> SkillContext:
        """The context of ``n`` training queries, checked (SkillError on a bad one)."""
        kind, keys = _context_spec(context)
        width = _context_width(kind, keys)
        cols = np.zeros((n, 0)) if columns is None else columns
        cols = np.asarray(cols, dtype=float)
        if cols.shape != (n, width) or not np.all(np.isfinite(cols)):
            raise SkillError(
                f"the context {kind!r} needs finite context columns of shape ({n}, {width}), "
                f"got {cols.shape}"
            )
        if kind == "pose" and chart is None:
            raise SkillError("a 'pose' skill needs its tangent chart")
        return cls(kind, keys, cols, chart, context_range)

    @property
    def width(self) -> int:
        """Number k of context columns."""
        return self.columns.shape[1]

    def add(self, columns: np.ndarray) -> None:
        """Append the columns (p, k) of new demonstrations and refit the range."""
        self.columns = np.vstack([self.columns, columns])
        self.range = _fit_context_range(self.kind, self.keys, self.columns, self.chart)

    def rows(
        self,
        n: int,
        yaw_rad: Any | None,
        quat_wxyz: Any | None,
        context: Any | None,
        *,
        batch: bool = True,
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """(context columns (n, k), wanted yaws (n,), wanted rotations (n, 3, 3)) of a query.

        None for what the skill's context does not use; a SkillError for a
        missing or unexpected value.
        """
        kind = self.kind
        given = [
            name
            for name, v in (("yaw_rad", yaw_rad), ("quat_wxyz", quat_wxyz), ("context", context))
            if v is not None
        ]
        if kind == "position":
            if given:
                raise SkillError(
                    f"this skill was learned from positions only; it takes no {given[0]} "
                    "(learn it with context='position_yaw' or 'pose' to reach an orientation)"
                )
            return None, None, None
        if kind == "keys":
            if yaw_rad is not None or quat_wxyz is not None:
                raise SkillError(
                    f"this skill's context is the metadata keys {list(self.keys)}; "
                    "it takes no orientation"
                )
            return self._key_rows(n, context, batch), None, None
        if context is not None:
            raise SkillError(f"a {kind!r} skill takes yaw_rad or quat_wxyz, not context=")
        if yaw_rad is not None and quat_wxyz is not None:
            raise SkillError("give the orientation as yaw_rad or quat_wxyz, not both")
        if yaw_rad is None and quat_wxyz is None:
            raise SkillError(
                f"this skill was learned with the context {kind!r}: the query needs the hand's "
                "orientation (yaw_rad=... or quat_wxyz=...)"
            )
        yaws = rots = None
        if yaw_rad is not None:
            y = np.asarray(yaw_rad, dtype=float).reshape(-1)
            if y.shape != (n,) or not np.all(np.isfinite(y)):
                raise SkillError(f"yaw_rad must be {n} finite angle(s) in rad, got {yaw_rad!r}")
            yaws = rot.wrap_angle(y)
            if kind == "pose":
                rots = rot.top_grasp(yaws)
        else:
            q = (
                np.asarray(quat_wxyz, dtype=float).reshape(-1, 4)
                if np.size(quat_wxyz) % 4 == 0
                else None
            )
            if q is None or q.shape != (n, 4):
                raise SkillError(f"quat_wxyz must be {n} quaternion(s) (w, x, y, z)")
            rots = rot.to_matrix(q)  # RotationError (a GpdmpError) for a zero or NaN quaternion
            yaws = np.asarray(rot.yaw_of(rots), dtype=float).reshape(n)
        if kind == "position_yaw":
            return rot.yaw_to_cs(yaws).reshape(n, 2), yaws, rots
        return np.asarray(self.chart.to_vector(rots), dtype=float).reshape(n, 3), yaws, rots

    def _key_rows(self, n: int, context: Any | None, batch: bool) -> np.ndarray:
        """The context columns (n, k) of a ``"keys"`` query (a sequence or a mapping)."""
        if context is None:
            raise SkillError(f"this skill needs context= values for {list(self.keys)}")
        if isinstance(context, Mapping):
            missing = [k for k in self.keys if k not in context]
            extra = [k for k in context if k not in self.keys]
            if missing or extra:
                raise SkillError(
                    f"context: missing keys {missing}, unknown keys {extra}; the skill's "
                    f"keys are {list(self.keys)}"
                )
            context = [context[k] for k in self.keys]
        try:
            c = np.asarray(context, dtype=float)
        except (TypeError, ValueError):
            raise SkillError(f"context values must be numbers, got {context!r}") from None
        k = len(self.keys)
        c = c.reshape(1, k) if c.shape == (k,) and not (batch and n != 1) else c
        if c.shape != (n, k) or not np.all(np.isfinite(c)):
            raise SkillError(
                f"context must be {k} finite numbers per target ({list(self.keys)}), "
                f"got shape {np.shape(context)}"
            )
        return c

    def inside(
        self,
        cols: np.ndarray,
        yaws: np.ndarray | None,
        rots: np.ndarray | None,
        extrapolate: bool,
        x: np.ndarray,
    ) -> np.ndarray:
        """Whether each query's context is inside the demonstrated range (n,); raises
        OutsideWorkspaceError for the first outside one unless ``extrapolate``."""
        r = self.range
        if r is None:
            return np.ones(len(cols), dtype=bool)
        if r.kind == "position_yaw":
            out = r.yaw_outside_rad(yaws)
        elif r.kind == "pose":
            out = r.angle_outside_rad(rots)
        else:
            out = r.columns_outside(cols)
        out = np.asarray(out, dtype=float).reshape(len(cols))
        ok = out <= 0.0
        if not extrapolate and not ok.all():
            i = int(np.argmax(~ok))
            p = x[i]
            where = f"target ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m"
            if len(cols) > 1:
                where = f"{int((~ok).sum())} of {len(cols)} targets; #{i}, {where}"
            if r.kind in ("position_yaw", "pose"):
                what = (
                    f"yaw {math.degrees(float(yaws[i])):.1f} deg is "
                    f"{math.degrees(float(out[i])):.1f} deg"
                )
                if r.kind == "pose":
                    what = (
                        f"orientation (yaw {math.degrees(float(yaws[i])):.1f} deg) is "
                        f"{math.degrees(float(out[i])):.1f} deg"
                    )
            else:
                what = f"context {cols[i].tolist()} is {float(out[i]):.3g}"
            raise OutsideWorkspaceError(
                f"{where}: the {what} outside the demonstrated range ({r.describe()}) "
                "(pass extrapolate=True to answer anyway)"
            )
        return ok

    def training_orientations(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The demonstrations' yaws (n,) and rotations (n, 3, 3) from the context columns."""
        if self.kind == "position_yaw":
            return np.asarray(rot.cs_to_yaw(self.columns), dtype=float), None
        if self.kind == "pose":
            rots = self.chart.to_rotation(self.columns)
            return np.asarray(rot.yaw_of(rots), dtype=float), rots
        return None, None

    def demo_columns(self, demos: Iterable[Any], kinematics: Any | None = None) -> np.ndarray:
        """The context columns (n, k) of demonstrations, as this skill computes them.

        From each demonstration's metadata (``final_yaw_rad``, ``final_quat_wxyz`` or
        the skill's keys), or from the final posture through the skill's kinematics
        when it has ``tip_pose``; (n, 0) for a position skill.
        """
        demos = list(demos)
        arm = kinematics if hasattr(kinematics, "tip_pose") else None
        if self.kind == "position_yaw":
            return np.asarray(rot.yaw_to_cs(_demo_yaws(demos, arm)), dtype=float).reshape(-1, 2)
        if self.kind == "pose":
            return np.asarray(
                self.chart.to_vector(_demo_rotations(demos, arm)), dtype=float
            ).reshape(-1, 3)
        if self.kind == "keys":
            return _demo_keys(demos, self.keys)
        return np.zeros((len(demos), 0))

    def samples(self, m: int) -> np.ndarray:
        """``m`` context rows spread over the demonstrated range (m, k)."""
        m = max(1, m)
        r = self.range
        if self.kind == "position_yaw" and r is not None:
            half = min(r.half_span_rad - r.margin_rad, math.pi)
            yaws = r.center_rad + np.linspace(-half, half, m, endpoint=half < math.pi)
            return np.asarray(rot.yaw_to_cs(yaws), dtype=float).reshape(-1, 2)
        # pose / keys: demonstrated context rows, evenly spread along the first column
        order = np.argsort(self.columns[:, 0], kind="stable")
        pick = order[np.unique(np.linspace(0, len(order) - 1, m).round().astype(int))]
        return self.columns[pick]

    def describe(self, row: Any) -> str:
        """A query row's context in words: the yaw (deg), the quaternion or the key values."""
        c = np.asarray(row, dtype=float).reshape(-1)[3:]
        if self.kind == "position_yaw":
            return f"yaw {math.degrees(float(rot.cs_to_yaw(c))):.1f} deg"
        if self.kind == "pose":
            r = self.chart.to_rotation(c)
            q = rot.to_quaternion(r)
            return f"yaw {math.degrees(float(rot.yaw_of(r))):.1f} deg, quat " + " ".join(
                f"{v:.4f}" for v in q
            )
        if self.kind == "keys":
            return ", ".join(f"{k}={v:.4g}" for k, v in zip(self.keys, c, strict=True))
        return ""

    def to_meta(self) -> dict[str, Any]:
        """The ``context`` record of skill.json (chart and range as dicts)."""
        return {
            "kind": self.kind,
            "keys": list(self.keys),
            "chart": None if self.chart is None else self.chart.to_dict(),
            "range": None if self.range is None else self.range.to_dict(),
        }


def load_context(meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray], n: int) -> SkillContext:
    """The context of a loaded skill (a skill saved without one: ``"position"``)."""
    ctx = meta.get("context")
    if ctx is None:
        if "context" in arrays:
            raise SkillError("data.npz has context columns but skill.json no context")
        return SkillContext.build("position", n)
    if not isinstance(ctx, dict):
        raise SkillError("skill.json: 'context' must be an object")
    kind = ctx.get("kind")
    context: Any = list(ctx.get("keys") or []) if kind == "keys" else kind
    _context_spec(context)
    cols = arrays.get("context")
    if cols is None or cols.dtype.kind != "f" or cols.ndim != 2:
        raise SkillError("data.npz: the context columns are missing or not a 2-D float array")
    chart = None if ctx.get("chart") is None else rot.TangentChart.from_dict(ctx["chart"])
    rng = None if ctx.get("range") is None else ContextRange.from_dict(ctx["range"])
    if rng is None or rng.kind != kind:
        raise SkillError("skill.json: the context's range is missing or of another kind")
    return SkillContext.build(context, n, cols, chart, rng)
