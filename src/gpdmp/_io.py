"""Safe file input/output shared by every saver and loader (private, layer 0).

* :func:`load_npz` reads a whole ``.npz`` archive with ``allow_pickle=False`` and
  turns every way a damaged, truncated or foreign file can fail (``BadZipFile``,
  ``EOFError``, ``zlib.error``, ``ValueError``, missing arrays, ...) into the
  caller's :class:`~gpdmp.errors.GpdmpError` subclass with a message naming the
  file and what it should have been.
* :func:`atomic_write` (and :func:`atomic_write_bytes`, :func:`atomic_write_text`)
  write to a temporary file in the destination folder, ``fsync`` it and
  ``os.replace`` it over the destination: a reader sees the old file or the new
  one, never half of one, and a failed write leaves no temporary file behind.
  The new file gets the permissions of a normally created one (``0o666 & ~umask``,
  or the mode of the file it replaces), not the ``0o600`` of :func:`tempfile.mkstemp`.
* :func:`make_temp_dir` makes a temporary folder next to a destination with the
  permissions of a normal folder (``0o777 & ~umask``), for whole-folder saves.

Imports only the standard library, numpy and :mod:`gpdmp.errors`.
"""

from __future__ import annotations

import contextlib
import os
import stat
import struct
import tempfile
import threading
import zipfile
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from gpdmp.errors import GpdmpError

__all__ = [
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "current_umask",
    "load_npz",
    "make_temp_dir",
]

_UMASK_LOCK = threading.Lock()

# what a damaged or foreign archive raises from np.load or from reading a member
_DAMAGED = (zipfile.BadZipFile, zlib.error, EOFError, ValueError, KeyError, struct.error)
# real file-system errors pass through unchanged (the CLI prints them as one line)
_FILESYSTEM = (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)


def current_umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux)."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def load_npz(
    path: str | os.PathLike[str],
    error_cls: type[GpdmpError],
    what: str,
    *,
    required: Sequence[str] = (),
) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` archive into memory (``allow_pickle=False``).

    Parameters
    ----------
    path
        The ``.npz`` file.
    error_cls
        The error type raised for a damaged, truncated or foreign file.
    what
        What the file should be, for the message (``"gpdmp skill data file"``).
    required
        Array names that must be present.

    Returns
    -------
    dict
        Name -> array, all read (the file is closed on return).

    Raises
    ------
    error_cls
        If the file is not a readable ``.npz`` archive, holds pickled objects, is a
        single ``.npy`` array, or lacks a required array.
    OSError
        File-system errors (missing file, a folder, no permission) unchanged.
    """
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise error_cls(f"{str(path)!r} is a single .npy array, not a {what}")
        with data:
            arrays = {k: np.array(data[k]) for k in data.files}
    except GpdmpError:
        raise
    except _FILESYSTEM:
        raise
    except (*_DAMAGED, OSError) as exc:
        kind = "zlib.error" if isinstance(exc, zlib.error) else type(exc).__name__
        raise error_cls(
            f"{str(path)!r} is not a readable {what} (damaged, truncated or not an .npz "
            f"archive: {kind}: {exc})"
        ) from exc
    missing = [k for k in required if k not in arrays]
    if missing:
        raise error_cls(f"{str(path)!r} is not a {what}: missing arrays {missing}")
    return arrays


def _target_mode(path: Path) -> int:
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except OSError:
        return 0o666 & ~current_umask()


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike[str],
    mode: str = "wb",
    *,
    error_cls: type[GpdmpError] = GpdmpError,
    **open_kwargs: Any,
) -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on success move it over ``path``.

    The data is flushed and ``fsync``-ed before the rename; on any exception the
    temporary file is removed and ``path`` is untouched. The parent folder must
    exist (else ``error_cls``, naming it).

    Parameters
    ----------
    path
        The destination file.
    mode
        ``"w"``/``"wb"`` (any :func:`open` write mode without ``"a"``/``"+"``).
    error_cls
        Raised if ``path`` is an existing folder or its folder does not exist.
    **open_kwargs
        Passed to :func:`os.fdopen` (``encoding``, ``newline``).
    """
    path = Path(path)
    if "w" not in mode or "a" in mode or "+" in mode:
        raise ValueError(f"atomic_write needs a plain write mode, got {mode!r}")
    if path.is_dir():
        raise error_cls(f"{str(path)!r} is a directory, expected a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise error_cls(f"cannot write {str(path)!r}: the folder {str(parent)!r} does not exist")
    file_mode = _target_mode(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, file_mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(
    path: str | os.PathLike[str], data: bytes, *, error_cls: type[GpdmpError] = GpdmpError
) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`); returns the path."""
    with atomic_write(path, "wb", error_cls=error_cls) as f:
        f.write(data)
    return Path(path)


def atomic_write_text(
    path: str | os.PathLike[str],
    text: str,
    *,
    encoding: str = "utf-8",
    error_cls: type[GpdmpError] = GpdmpError,
) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write`); returns the path."""
    with atomic_write(path, "w", encoding=encoding, newline="", error_cls=error_cls) as f:
        f.write(text)
    return Path(path)


def make_temp_dir(parent: str | os.PathLike[str], name: str, suffix: str = ".tmp") -> Path:
    """A new empty folder ``parent/.name.XXXX<suffix>`` with normal folder permissions."""
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{name}.", suffix=suffix))
    try:
        os.chmod(tmp, 0o777 & ~current_umask())
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.rmdir()
        raise
    return tmp
