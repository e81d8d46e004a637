"""Files by suffix: ``.csv``, ``.npz`` or another movement database."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.csv_file import read_csv, write_csv
from gpdmp.learning.database.limits import PlausibilityLimits
from gpdmp.learning.database.npz_file import read_npz, write_npz
from gpdmp.learning.database.records import Demonstration


def write_movements(demos: Sequence[Demonstration], path: str | os.PathLike[str]) -> None:
    """Write to ``.csv`` or ``.npz`` according to the suffix."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        write_csv(demos, path)
    elif suffix == ".npz":
        write_npz(demos, path)
    else:
        raise DatabaseError(f"unknown export format {suffix!r}: use a .csv or .npz file name")


def read_movements(
    path: str | os.PathLike[str], *, limits: PlausibilityLimits | None = None
) -> list[Demonstration]:
    """Read every demonstration of a ``.csv``, ``.npz`` or movement database file.

    The format is chosen by suffix (``.csv``, ``.npz``; anything else is opened
    as a movement database, ``readonly=True``: the file is never changed).
    ``limits`` as in :func:`read_csv` (default :data:`DEFAULT_LIMITS`).
    """
    p = Path(path)
    if not p.is_file():
        raise DatabaseError(f"no such file: {p}")
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return read_csv(p, limits=limits)
    if suffix == ".npz":
        return read_npz(p, limits=limits)
    from gpdmp.learning.database.store import MovementDatabase  # the store imports this module

    with MovementDatabase.open(p, readonly=True, limits=limits) as other:
        demos = other.all()
    return demos
