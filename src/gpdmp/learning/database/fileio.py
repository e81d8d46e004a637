"""What the file writers share: one joint set per file, atomic output, demonstration labels."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gpdmp._io import atomic_write
from gpdmp.errors import DatabaseError
from gpdmp.learning.database.records import Demonstration

# --------------------------------------------------------------------------- files


def _common_joints(demos: Sequence[Demonstration], fmt: str) -> tuple[str, ...]:
    if not demos:
        raise DatabaseError(f"nothing to export: no demonstrations ({fmt})")
    names = demos[0].joint_names
    for d in demos[1:]:
        if d.joint_names != names:
            raise DatabaseError(
                f"cannot export to {fmt}: demonstrations have different joints "
                f"({names} vs {d.joint_names}); export them separately"
            )
    return names  # type: ignore[return-value]


def _atomic_output(path: Path, mode: str, **kwargs: Any) -> contextlib.AbstractContextManager[Any]:
    """Temporary file, fsync, rename (shared :func:`gpdmp._io.atomic_write`)."""
    return atomic_write(path, mode, error_cls=DatabaseError, **kwargs)


def _demo_label(demo: Demonstration, i: int) -> int:
    return demo.id if demo.id is not None else i + 1
