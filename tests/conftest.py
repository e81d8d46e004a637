"""Shared test settings."""

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED = REPO_ROOT.parent / "shared"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The project's ``../shared`` folder (paper, reference notes, OpenCV images)."""
    if not SHARED.is_dir():
        raise RuntimeError(f"../shared not found next to the repository ({SHARED})")
    return SHARED
