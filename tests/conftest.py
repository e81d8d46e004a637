"""Shared test settings."""

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
# Small linear-algebra problems are much faster single-threaded, and two test
# workers share two cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED = REPO_ROOT.parent / "shared"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The project's ``../shared`` folder (paper, reference notes, OpenCV images)."""
    if not SHARED.is_dir():
        raise RuntimeError(f"../shared not found next to the repository ({SHARED})")
    return SHARED
