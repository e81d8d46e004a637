"""Private implementation of :mod:`gpdmp.sim` (the MuJoCo HOAP-3); import from ``gpdmp.sim``.

Importing this package picks the headless OpenGL backend before MuJoCo is
imported: ``MUJOCO_GL`` is left alone if set, otherwise it becomes ``egl``
(Mesa EGL) when libEGL is found and ``osmesa`` (software) when it is not.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

if "MUJOCO_GL" not in os.environ and sys.platform.startswith("linux"):
    os.environ["MUJOCO_GL"] = "egl" if ctypes.util.find_library("EGL") else "osmesa"
