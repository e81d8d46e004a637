"""Deprecated module paths: the modules that moved into the layer subpackages (version 0.2).

``import gpdmp.skill`` still works and warns once with the new path
(``gpdmp.learning.skill``); the names re-exported from :mod:`gpdmp` never moved.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

#: old module path -> the module it moved to
MOVED: dict[str, str] = {
    "gpdmp.dmp": "gpdmp.core.dmp",
    "gpdmp.gp": "gpdmp.core.gp",
    "gpdmp.gp_sparse": "gpdmp.core.gp_sparse",
    "gpdmp.gp_sklearn": "gpdmp.core.gp_sklearn",
    "gpdmp.rotation": "gpdmp.core.rotation",
    "gpdmp.uncertainty": "gpdmp.core.uncertainty",
    "gpdmp.database": "gpdmp.learning.database",
    "gpdmp.skill": "gpdmp.learning.skill",
    "gpdmp.workspace": "gpdmp.learning.workspace",
    "gpdmp.follow": "gpdmp.learning.follow",
    "gpdmp.arm": "gpdmp.robot.arm",
    "gpdmp.safety": "gpdmp.robot.safety",
    "gpdmp.redundancy": "gpdmp.robot.redundancy",
    "gpdmp.vision": "gpdmp.perception",
    "gpdmp.arm_teacher": "gpdmp.teach.arm",
    "gpdmp.experiment": "gpdmp.apps.experiment",
    "gpdmp.arm_experiment": "gpdmp.apps.arm_experiment",
    "gpdmp.evaluation": "gpdmp.apps.evaluation",
    "gpdmp.plots": "gpdmp.apps.plots",
    "gpdmp.viz": "gpdmp.apps.viz",
    "gpdmp.cli": "gpdmp.apps.cli",
}


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(
            f"{spec.name} moved to {self.new}; import it from there (the old path goes in 1.0)",
            DeprecationWarning,
            stacklevel=4,
        )
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        """The module is the new one, already executed."""


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(
        self, fullname: str, path: object, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(new))


def install() -> None:
    """Put the finder of the moved paths on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
