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
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The tests' own data (``tests/data``, each folder with its license and provenance)."""
    return DATA
