"""Checks of output files and folders before a long computation, and cleanup on error."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from gpdmp.apps.cli.errors import UserError


def _parent_folder(p: Path) -> Path:
    return p.parent if str(p.parent) else Path(".")


def _check_writable_folder(folder: Path, option: str, path: str) -> None:
    """Prove ``folder`` writable by creating (and removing) a temporary file in it."""
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise UserError(
            f"{option} {path!r}: cannot write in the folder {str(folder)!r} ({exc.strerror or exc})"
        ) from None


def _check_output_folder(path: str, option: str) -> Path:
    """Check an output folder before any long computation; create nothing.

    The folder may exist (then it must be a writable folder) or not (then its
    parent folder must exist and be writable: parent folders are never created).
    Create it with :func:`_created_folder` when the results are ready.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UserError(
            f"{option} {path!r} exists and is not a folder (an output folder is needed)"
        )
    if out.is_dir():
        _check_writable_folder(out, option, path)
        return out
    parent = _parent_folder(out)
    if not parent.is_dir():
        raise UserError(
            f"{option} {path!r}: cannot create the output folder: "
            f"the folder {str(parent)!r} does not exist"
        )
    _check_writable_folder(parent, option, path)
    return out


@contextmanager
def _created_folder(out: Path, create: bool = True) -> Iterator[Path]:
    """Create the output folder ``out`` (not its parents); remove it again on error if empty.

    With ``create=False`` the code inside creates it; it is still removed on error
    if it did not exist before and is empty.
    """
    created = not out.exists()
    if create:
        out.mkdir(exist_ok=True)
    try:
        yield out
    except BaseException:
        if created:
            try:
                out.rmdir()  # only if empty: complete files written so far stay
            except OSError:
                pass
        raise


def _check_output_file(path: str, option: str, suffixes: tuple[str, ...] | None = None) -> None:
    """Check an output file's suffix and folder, before any long computation; create nothing."""
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise UserError(f"{option} must end in {' or '.join(suffixes)}, got {path!r}")
    if p.is_dir():
        raise UserError(f"{option} {path!r} is a folder, expected a file name")
    if p.exists() and not p.is_file():
        raise UserError(f"{option} {path!r} exists and is not a regular file")
    parent = _parent_folder(p)
    if not parent.is_dir():
        raise UserError(f"{option} {path!r}: the folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{option} {path!r}: the folder {str(parent)!r} is not writable")


def _is_url(target: Any) -> bool:
    from gpdmp.learning.database import is_database_url

    return is_database_url(target)


@contextmanager
def _new_database(path: str) -> Iterator[None]:
    """Remove the database file (and SQLite's side files) on error if it did not exist before."""
    created = not _is_url(path) and not os.path.lexists(path)
    try:
        yield
    except BaseException:
        if created:
            for suffix in ("", "-journal", "-wal", "-shm"):
                try:
                    os.unlink(path + suffix)
                except OSError:
                    pass
        raise


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two path spellings name one file (resolved paths, or the same inode)."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.resolve() == pb.resolve():
            return True
        return pa.exists() and pb.exists() and os.path.samefile(pa, pb)
    except OSError:
        return False
