"""Memory the Gaussian processes may use: what the system and the process limits allow."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

__all__ = ["available_memory", "kernel_memory_bytes"]


def _available_memory() -> int | None:
    """Bytes of memory available to this process (None if unknown)."""
    found: list[int] = []
    with contextlib.suppress(OSError, ValueError, IndexError):
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
    with contextlib.suppress(OSError, ValueError):
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            found.append(max(0, int(limit) - used))
    if not found:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    room = _rlimit_room()
    if room is not None:
        found.append(room)
    return min(found) if found else None


def _process_vm() -> dict[str, int]:
    """``VmSize`` and ``VmData`` of /proc/self/status, bytes (empty where unknown)."""
    out: dict[str, int] = {}
    with contextlib.suppress(OSError, ValueError, IndexError):
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                key = line.split(":", 1)[0]
                if key in ("VmSize", "VmData"):
                    out[key] = int(line.split()[1]) * 1024
    return out


def _rlimit_room() -> int | None:
    """Bytes this process can still map under ``RLIMIT_AS`` / ``RLIMIT_DATA`` (None: no limit).

    The soft limit minus the current address-space size (``VmSize``) or data
    segment (``VmData``); where the current size is unknown, the limit itself.
    """
    try:
        import resource
    except ImportError:  # not POSIX
        return None
    vm: dict[str, int] | None = None
    room: list[int] = []
    for name, key in (("RLIMIT_AS", "VmSize"), ("RLIMIT_DATA", "VmData")):
        which = getattr(resource, name, None)
        if which is None:
            continue
        try:
            soft, _ = resource.getrlimit(which)
        except (OSError, ValueError):
            continue
        if soft == resource.RLIM_INFINITY or soft < 0:
            continue
        if vm is None:
            vm = _process_vm()
        room.append(max(0, int(soft) - vm.get(key, 0)))
    return min(room) if room else None


def kernel_memory_bytes(n: int, n_inputs: int, n_groups: int, optimize: bool) -> int:
    """Estimated peak memory (bytes) of a fit: the n x n matrices it holds at once.

    ``n_groups`` stored Cholesky factors plus the kernel matrix being factorized;
    the optimizer holds ``n_inputs`` squared-difference matrices plus four working ones.
    """
    per = 8 * int(n) * int(n)
    return per * max(int(n_groups) + 1, (int(n_inputs) + 4) if optimize else 0)


available_memory = _available_memory
