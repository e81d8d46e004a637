"""Reading a Rerun ``.rrd`` recording back: entity path -> :class:`RrdEntity`."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.apps.viz._common import TIMELINE, _rerun_chunk
from gpdmp.errors import VizError


@dataclass(frozen=True)
class RrdEntity:
    """One entity of an ``.rrd`` file, as :func:`read_rrd` returns it.

    Attributes
    ----------
    path
        The entity path (without the leading ``/``).
    time_s
        (R,) the ``time`` (seconds) of its R rows on the timeline, in time order;
        empty for an entity with static data only.
    components
        Component name (e.g. ``"Points3D:positions"``) -> list of R values, each
        a numpy array (float32 positions, uint8 image bytes, ...) or None where
        that row has no value (e.g. a ``Clear`` row).
    static
        Component name -> its static value (numpy array), e.g. colours and radii
        logged once, or a path logged as a whole.
    """

    path: str
    time_s: np.ndarray
    components: dict[str, list[Any]]
    static: dict[str, Any]

    def __len__(self) -> int:
        """Rows on the timeline."""
        return len(self.time_s)

    def values(self, component: str) -> list[Any]:
        """The rows' values of ``component`` (``KeyError`` naming the ones there are)."""
        if component not in self.components:
            raise KeyError(
                f"{self.path} has no timed component {component!r} "
                f"(it has {sorted(self.components)}; static: {sorted(self.static)})"
            )
        return self.components[component]


def _to_numpy(value: Any) -> Any:
    if value is None:
        return None
    try:
        return np.asarray(value)
    except (TypeError, ValueError):  # ragged lists of lists
        return value


def read_rrd(path_rrd: str | os.PathLike[str]) -> dict[str, RrdEntity]:
    """Read an ``.rrd`` file's first recording back: entity path -> :class:`RrdEntity`.

    Rows of one entity from several chunks are merged in time order. Needs
    rerun-sdk >= 0.46 (``rerun.chunk.RrdReader``).

    Raises
    ------
    VizError
        No rerun-sdk, a missing file, or a file Rerun cannot read.
    """
    chunk_mod = _rerun_chunk()
    path = Path(path_rrd).expanduser()
    if not path.is_file():
        raise VizError(f"{path} does not exist" if not path.exists() else f"{path} is not a file")
    try:
        chunks = list(chunk_mod.RrdReader(str(path)).store().stream().to_chunks())
    except Exception as exc:
        raise VizError(f"{path}: not a readable Rerun recording ({exc})") from exc
    rows: dict[str, list[tuple[float, int, dict[str, Any]]]] = {}
    static: dict[str, dict[str, Any]] = {}
    order = 0
    for chunk in chunks:
        entity = str(chunk.entity_path).lstrip("/")
        if entity.startswith("__"):
            continue
        batch = chunk.to_record_batch()
        names = [nm for nm in batch.schema.names if ":" in nm]
        cols = {nm: batch.column(nm).to_pylist() for nm in names}
        static.setdefault(entity, {})
        rows.setdefault(entity, [])
        if TIMELINE not in batch.schema.names:
            for nm in names:
                static[entity][nm] = _to_numpy(cols[nm][-1])
            continue
        t = batch.column(TIMELINE).cast("int64").to_numpy(zero_copy_only=False) * 1e-9
        for r in range(batch.num_rows):
            rows[entity].append((float(t[r]), order, {nm: cols[nm][r] for nm in names}))
            order += 1
    out: dict[str, RrdEntity] = {}
    for entity, items in rows.items():
        items.sort(key=lambda it: (it[0], it[1]))
        names = sorted({nm for _, _, row in items for nm in row})
        comps = {nm: [_to_numpy(row.get(nm)) for _, _, row in items] for nm in names}
        times = np.array([t for t, _, _ in items], dtype=float)
        out[entity] = RrdEntity(entity, times, comps, static[entity])
    return out
