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
* :func:`load_json` reads JSON (a file or a text) with bounded size and nesting depth.

Bounded resources: :func:`load_npz` and :func:`load_json` read regular files only (a
FIFO, a device or a socket is refused before it is opened, and the file is opened with
``O_NONBLOCK`` so that a FIFO swapped in meanwhile never blocks), and :func:`load_npz`
reads the declared size of every member (the zip directory and each ``.npy`` header,
without decompressing the data) and refuses an archive whose arrays would need more
than ``max_bytes`` (default :data:`MAX_NPZ_BYTES`) before allocating anything.

Stale temporary files: the temporary names are ``.<name>.gpdmp-<pid>-<random>.tmp``
(``.old`` for the folder of a replaced skill). A writer killed with SIGKILL cannot
remove its file; the next :func:`atomic_write` or :func:`make_temp_dir` in the same
folder removes every such entry whose writer process is dead, or that has not been
modified for :data:`STALE_TEMP_AGE_S` seconds (see :func:`clean_stale_temps`).

Imports only the standard library, numpy and :mod:`gpdmp.errors`.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import stat
import struct
import tempfile
import threading
import time
import zipfile
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from gpdmp.errors import GpdmpError

__all__ = [
    "MAX_JSON_BYTES",
    "MAX_JSON_DEPTH",
    "MAX_NPZ_BYTES",
    "STALE_TEMP_AGE_S",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "clean_stale_temps",
    "current_umask",
    "load_json",
    "load_npz",
    "make_temp_dir",
    "npz_declared_sizes",
    "require_ndim",
]

#: Default limit of the total decompressed size of the arrays of one ``.npz`` file
#: (bytes): 4 GiB, far above any skill, GP or database file of the experiment.
MAX_NPZ_BYTES = 4 * 2**30
#: Default limit of a JSON text (bytes).
MAX_JSON_BYTES = 64 * 2**20
#: Default limit of the nesting depth of a JSON document (objects and arrays).
MAX_JSON_DEPTH = 64
#: A temporary file of ours untouched for this long (seconds) is stale even if a
#: process of its writer's PID still runs (the PID may have been reused).
STALE_TEMP_AGE_S = 3600.0
_TMP_TAG = ".gpdmp-"
# .<name>.gpdmp-<pid>-<random><suffix>
_TMP_RE = re.compile(r"^\.(?P<name>.+)\.gpdmp-(?P<pid>\d+)-[A-Za-z0-9_]+(?P<suffix>\.tmp|\.old)$")
_NPY_MAGIC = b"\x93NUMPY"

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


def _open_regular(path: Path, error_cls: type[GpdmpError], what: str) -> IO[bytes]:
    """Open a regular file for reading; anything else (FIFO, device, socket) is refused.

    ``os.stat`` first (a FIFO is never opened), then ``O_NONBLOCK`` and ``fstat`` on
    the open descriptor (a FIFO swapped in meanwhile neither blocks nor passes).
    """
    st = os.stat(path)  # FileNotFoundError etc. pass through
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(21, "Is a directory", str(path))
    if not stat.S_ISREG(st.st_mode):
        raise error_cls(
            f"{str(path)!r} is not a regular file (a FIFO, device or socket), expected a {what}"
        )
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise error_cls(f"{str(path)!r} is not a regular file, expected a {what}")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _npy_header(fp: IO[bytes]) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    version = np.lib.format.read_magic(fp)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(fp)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(fp)
    return np.lib.format._read_array_header(fp, version)  # type: ignore[attr-defined]


def npz_declared_sizes(
    zf: zipfile.ZipFile,
) -> dict[str, tuple[tuple[int, ...], np.dtype[Any], int]]:
    """Shape, dtype and declared data size (bytes) of every ``.npy`` member of an open zip.

    Only the few bytes of each header are decompressed. Raises ``ValueError`` for a
    member that is not an ``.npy`` array or whose header does not fit the zip's
    declared uncompressed size (a damaged or forged file).
    """
    out: dict[str, tuple[tuple[int, ...], np.dtype[Any], int]] = {}
    for info in zf.infolist():
        if not info.filename.endswith(".npy"):
            continue
        with zf.open(info) as fp:
            shape, _, dtype = _npy_header(fp)
            header_len = fp.tell()
        if dtype.hasobject:
            raise ValueError(f"member {info.filename!r} holds Python objects (pickle)")
        nbytes = math.prod(int(v) for v in shape) * int(dtype.itemsize)
        if header_len + nbytes != info.file_size:
            raise ValueError(
                f"member {info.filename!r} declares {nbytes} bytes of data but the archive "
                f"{info.file_size - header_len}"
            )
        out[info.filename[:-4]] = (tuple(int(v) for v in shape), dtype, nbytes)
    return out


def _read_members(
    zf: zipfile.ZipFile, limit: int, path: Path, error_cls: type[GpdmpError], what: str
) -> dict[str, np.ndarray]:
    """Every ``.npy`` member, sizes checked before anything is decompressed or allocated.

    The zip's declared sizes (central directory) are summed first; each member's
    ``.npy`` header must then agree with its declared size before its data is read.
    """
    members = [i for i in zf.infolist() if i.filename.endswith(".npy")]
    total = sum(i.file_size for i in members)
    if total > limit:
        big = max(members, key=lambda i: i.file_size)
        raise error_cls(
            f"{str(path)!r}: the arrays of this {what} declare {_gib(total)} "
            f"(largest {big.filename[:-4]!r}, {_gib(big.file_size)}), above the limit of "
            f"{_gib(limit)}: refused before reading (damaged or forged file?)"
        )
    arrays: dict[str, np.ndarray] = {}
    for info in members:
        with zf.open(info) as fp:
            shape, fortran, dtype = _npy_header(fp)
            if dtype.hasobject:
                raise ValueError(f"member {info.filename!r} holds Python objects (pickle)")
            nbytes = math.prod(int(v) for v in shape) * int(dtype.itemsize)
            if fp.tell() + nbytes != info.file_size:
                raise ValueError(
                    f"member {info.filename!r} declares {nbytes} bytes of data but the "
                    f"archive {info.file_size - fp.tell()}"
                )
            buf = bytearray(nbytes)
            view = memoryview(buf)
            got = 0
            while got < nbytes:
                k = fp.readinto(view[got:])
                if not k:
                    raise EOFError(f"member {info.filename!r} is truncated")
                got += k
            arr = np.frombuffer(buf, dtype=dtype)
            arrays[info.filename[:-4]] = arr.reshape(shape, order="F" if fortran else "C")
    return arrays


def _gib(n: int) -> str:
    return f"{n / 2**30:.3g} GiB"


def load_npz(
    path: str | os.PathLike[str],
    error_cls: type[GpdmpError],
    what: str,
    *,
    required: Sequence[str] = (),
    max_bytes: int | None = None,
) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` archive into memory (``allow_pickle=False``).

    Parameters
    ----------
    path
        The ``.npz`` file (a regular file: a FIFO or a device is refused, never waited on).
    error_cls
        The error type raised for a damaged, truncated or foreign file.
    what
        What the file should be, for the message (``"gpdmp skill data file"``).
    required
        Array names that must be present.
    max_bytes
        Limit of the total size of the ``.npy`` members (bytes, as the archive declares
        them, headers included; checked before anything is decompressed, and every
        member's header must agree with its declared size); default
        :data:`MAX_NPZ_BYTES`.

    Returns
    -------
    dict
        Name -> array, all read (the file is closed on return).

    Raises
    ------
    error_cls
        If the file is not a regular file or not a readable ``.npz`` archive, holds
        pickled objects, is a single ``.npy`` array, declares arrays larger than
        ``max_bytes`` in total, or lacks a required array.
    OSError
        File-system errors (missing file, a folder, no permission) unchanged.
    """
    path = Path(path)
    limit = MAX_NPZ_BYTES if max_bytes is None else int(max_bytes)
    try:
        with _open_regular(path, error_cls, what) as fh:
            if fh.read(len(_NPY_MAGIC)) == _NPY_MAGIC:
                raise error_cls(f"{str(path)!r} is a single .npy array, not a {what}")
            fh.seek(0)
            with zipfile.ZipFile(fh) as zf:
                arrays = _read_members(zf, limit, path, error_cls, what)
    except GpdmpError:
        raise
    except _FILESYSTEM:
        raise
    except (*_DAMAGED, OSError, MemoryError, OverflowError) as exc:
        kind = "zlib.error" if isinstance(exc, zlib.error) else type(exc).__name__
        raise error_cls(
            f"{str(path)!r} is not a readable {what} (damaged, truncated or not an .npz "
            f"archive: {kind}: {exc})"
        ) from exc
    missing = [k for k in required if k not in arrays]
    if missing:
        raise error_cls(f"{str(path)!r} is not a {what}: missing arrays {missing}")
    return arrays


def require_ndim(
    arrays: dict[str, np.ndarray],
    name: str,
    ndim: int,
    error_cls: type[GpdmpError],
    what: str,
) -> np.ndarray:
    """``arrays[name]`` checked to have ``ndim`` dimensions (e.g. a 0-d array where 1-d is due).

    Raises ``error_cls`` naming the array, its shape and ``what`` (the file) otherwise.
    """
    arr = arrays[name]
    if arr.ndim != ndim:
        raise error_cls(
            f"{what}: array {name!r} must have {ndim} dimension(s), got shape {arr.shape}"
        )
    return arr


def _json_depth(value: Any) -> int:
    """Nesting depth of a parsed JSON value (iterative: no recursion limit)."""
    depth = 0
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            depth = max(depth, d)
            stack.extend((x, d + 1) for x in v.values())
        elif isinstance(v, list):
            depth = max(depth, d)
            stack.extend((x, d + 1) for x in v)
    return depth


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed in this JSON (NaN and infinity are refused)")


def load_json(
    path_or_text: str | bytes | os.PathLike[str],
    *,
    max_depth: int = MAX_JSON_DEPTH,
    max_bytes: int = MAX_JSON_BYTES,
    error_cls: type[GpdmpError] = GpdmpError,
    what: str = "JSON document",
    allow_nan: bool = False,
) -> Any:
    """Parse JSON with a bounded size and nesting depth.

    Parameters
    ----------
    path_or_text
        A path (:class:`pathlib.Path` or any ``os.PathLike``: the file is read, a
        regular file only) or the JSON text itself (``str`` or ``bytes``). A plain
        ``str`` is always JSON text: wrap a file name in ``Path``.
    max_depth
        Largest nesting depth of objects and arrays (``{"a": [1]}`` has depth 2).
    max_bytes
        Largest size of the text, bytes (a file is refused by its size before reading).
    error_cls
        The error raised for bad JSON (too large, too deep, not JSON, not UTF-8).
    what
        What the text should be, for the message (``"skill.json"``).
    allow_nan
        Accept the non-standard ``NaN``/``Infinity`` literals (default: refused).

    Returns
    -------
    The parsed value.

    Raises
    ------
    error_cls
        Too large, too deeply nested, not UTF-8, not JSON, or not a regular file.
    OSError
        File-system errors (missing file, no permission) unchanged.
    """
    where = ""
    if isinstance(path_or_text, (str, bytes, bytearray)):
        raw = path_or_text
        if len(raw) > max_bytes:
            raise error_cls(f"the {what} is {len(raw)} bytes, above the limit of {max_bytes}")
    else:
        path = Path(path_or_text)
        where = f"{str(path)!r}: "
        with _open_regular(path, error_cls, what) as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > max_bytes:
                raise error_cls(
                    f"{where}the {what} is {size} bytes, above the limit of {max_bytes}"
                )
            raw = fh.read(max_bytes + 1)
        if len(raw) > max_bytes:
            raise error_cls(f"{where}the {what} is above the limit of {max_bytes} bytes")
    try:
        text = raw.decode("utf-8") if isinstance(raw, (bytes, bytearray)) else raw
    except UnicodeDecodeError as exc:
        raise error_cls(f"{where}the {what} is not UTF-8 text ({exc})") from None
    opens = text.count("[") + text.count("{")
    try:
        value = json.loads(text, parse_constant=None if allow_nan else _no_constant)
    except RecursionError:
        raise error_cls(
            f"{where}the {what} is nested too deeply (more than {max_depth} levels)"
        ) from None
    except ValueError as exc:  # JSONDecodeError and the refused constants
        hint = ""
        if isinstance(path_or_text, str) and os.path.exists(path_or_text):
            hint = " (a str is JSON text: pass a pathlib.Path to read a file)"
        raise error_cls(f"{where}not a JSON {what} (invalid JSON: {exc}){hint}") from None
    if opens > max_depth and _json_depth(value) > max_depth:
        raise error_cls(f"{where}the {what} is nested too deeply (more than {max_depth} levels)")
    return value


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
    clean_stale_temps(parent)
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path.name), suffix=".tmp", dir=parent)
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
    """A new empty folder ``parent/.name.gpdmp-<pid>-XXXX<suffix>`` with normal permissions.

    Stale temporary entries of dead writers in ``parent`` are removed first
    (:func:`clean_stale_temps`).
    """
    clean_stale_temps(parent)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=_tmp_prefix(name), suffix=suffix))
    try:
        os.chmod(tmp, 0o777 & ~current_umask())
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.rmdir()
        raise
    return tmp


def _tmp_prefix(name: str) -> str:
    return f".{name}{_TMP_TAG}{os.getpid()}-"


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # exists (another user's) or cannot tell: keep it
    return True


def clean_stale_temps(
    folder: str | os.PathLike[str], *, max_age_s: float | None = None
) -> list[Path]:
    """Remove our stale temporary files and folders in ``folder``; returns what was removed.

    Only entries named like ours (``.<name>.gpdmp-<pid>-<random>.tmp`` / ``.old``) are
    considered, never other files. One is stale when the process ``<pid>`` no longer
    exists, or when it was not modified for ``max_age_s`` seconds (default
    :data:`STALE_TEMP_AGE_S`; a PID can be reused). An ``.old`` folder (the previous
    version of a replaced skill) is removed only when ``<name>`` exists again, so an
    interrupted replacement never loses the only copy. Errors are ignored (best effort).
    """
    age = STALE_TEMP_AGE_S if max_age_s is None else float(max_age_s)
    removed: list[Path] = []
    now = time.time()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(".") or _TMP_TAG not in entry.name:
            continue
        m = _TMP_RE.match(entry.name)
        if m is None:
            continue
        try:
            st = entry.stat(follow_symlinks=False)
            stale = not _pid_alive(int(m["pid"])) or now - st.st_mtime > age
            if not stale:
                continue
            if m["suffix"] == ".old" and not os.path.lexists(os.path.join(folder, m["name"])):
                continue
            if stat.S_ISDIR(st.st_mode):
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
            removed.append(Path(entry.path))
        except OSError:
            continue
    return removed
