"""gpdmp's own files as readers: ``.npz`` archives and other movement databases.

``robot`` / ``task`` (``--robot``, ``--task``) label every imported demonstration
(old files record none).

(gpdmp's CSV long format is read by the ``csv`` reader, which recognises its
first line.)
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

from gpdmp.formats.base import Reader, register_reader, relabel, robot_label
from gpdmp.learning.database import Demonstration, MovementDatabase, PlausibilityLimits, read_npz

__all__ = ["DatabaseFileReader", "NpzReader"]

_SQLITE_MAGIC = b"SQLite format 3\x00"


@register_reader
class NpzReader(Reader):
    """A ``.npz`` written by ``gpdmp db export`` (:func:`gpdmp.learning.database.write_npz`)."""

    name = "npz"
    summary = "gpdmp .npz archive (gpdmp db export --out FILE.npz)"

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        robot: str | None = None,
        task: str | None = None,
        limits: PlausibilityLimits | None = None,
    ) -> None:
        super().__init__(path)
        self._labels = (robot_label(robot), task)
        self._demos = read_npz(self.path, limits=limits)  # validated whole, here

    @classmethod
    def detect(cls, path: Path) -> bool:
        return path.is_file() and path.suffix.lower() == ".npz"

    def count(self) -> int:
        return len(self._demos)

    def __iter__(self) -> Iterator[Demonstration]:
        for i, demo in enumerate(self._demos):
            self.fraction = (i + 1) / len(self._demos)
            yield relabel(demo, *self._labels)


@register_reader
class DatabaseFileReader(Reader):
    """Another gpdmp movement database (opened read-only; one demonstration at a time)."""

    name = "db"
    summary = "another gpdmp movement database (SQLite)"

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        robot: str | None = None,
        task: str | None = None,
        limits: PlausibilityLimits | None = None,
    ) -> None:
        super().__init__(path)
        self._labels = (robot_label(robot), task)
        self._limits = limits
        with MovementDatabase.open(self.path, readonly=True, limits=limits) as db:
            self._ids = db.ids()

    @classmethod
    def detect(cls, path: Path) -> bool:
        if not path.is_file():
            return False
        with open(path, "rb") as f:
            return f.read(16) == _SQLITE_MAGIC

    def count(self) -> int:
        return len(self._ids)

    def __iter__(self) -> Iterator[Demonstration]:
        with MovementDatabase.open(self.path, readonly=True, limits=self._limits) as db:
            with db.snapshot():
                for i, ident in enumerate(self._ids):
                    self.fraction = (i + 1) / max(len(self._ids), 1)
                    yield relabel(db.get(ident), *self._labels)
