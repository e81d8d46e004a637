"""Demonstrations from where users record them: LeRobot, ROS 2 bags, HDF5, any CSV.

One interface (:class:`~gpdmp.formats.base.Reader`) for every format, picked by
name or detected (:func:`open_reader`, :func:`detect_format`), and a streaming
import that validates everything before writing anything
(:func:`import_demonstrations`). Each format's dependency is an optional extra,
imported only when that format is used:

=========  =============================  ===================================
format     reads                          needs
=========  =============================  ===================================
lerobot    LeRobotDataset v3 folder       ``pip install 'gpdmp[lerobot]'`` (pyarrow)
rosbag     ROS 2 bag, SQLite3 or MCAP     ``pip install 'gpdmp[ros]'`` (rosbags)
hdf5       HDF5 (robomimic-style)         ``pip install 'gpdmp[hdf5]'`` (h5py)
csv        any CSV with a column mapping  -
npz, db    gpdmp's own files              -
=========  =============================  ===================================

:func:`~gpdmp.formats.lerobot.write_lerobot` writes a LeRobot v3 dataset
(``gpdmp db export --format lerobot``).
"""

from __future__ import annotations

from typing import Any

from gpdmp.formats.base import (
    FormatError,
    ImportReport,
    MissingDependencyError,
    Reader,
    available_formats,
    detect_format,
    import_demonstrations,
    open_reader,
    register_reader,
)
from gpdmp.formats.resample import estimate_rate, is_uniform, resample_uniform
from gpdmp.formats.segment import Segmentation, Segmenter

__all__ = [
    "FormatError",
    "ImportReport",
    "MissingDependencyError",
    "Reader",
    "Segmentation",
    "Segmenter",
    "available_formats",
    "detect_format",
    "estimate_rate",
    "import_demonstrations",
    "is_uniform",
    "open_reader",
    "register_reader",
    "resample_uniform",
    "write_lerobot",
]


def write_lerobot(*args: Any, **kwargs: Any) -> Any:
    """See :func:`gpdmp.formats.lerobot.write_lerobot` (imported on first use)."""
    from gpdmp.formats.lerobot import write_lerobot as impl

    return impl(*args, **kwargs)
