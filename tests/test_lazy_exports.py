"""The packages' lazy exports (:mod:`mrsolve.models.lazy`): every exported
name is what the package documents, also an export named like its
submodule after that submodule is imported (``from mrsolve.ocp import
static_optimization`` is the function, not the module)."""

from __future__ import annotations

import importlib
import pkgutil
import sys
import types

import pytest

PACKAGES = ("mrsolve.models", "mrsolve.kinematics", "mrsolve.ocp")


@pytest.mark.parametrize("name", PACKAGES)
def test_exports_named_like_submodules_stay_exports(name):
    package = importlib.import_module(name)
    submodules = {m.name for m in pkgutil.iter_modules(package.__path__)}
    colliding = sorted(set(package.__all__) & submodules)
    for export in colliding:
        importlib.import_module(f"{name}.{export}")  # binds nothing over the export
        value = getattr(package, export)
        assert not isinstance(value, types.ModuleType), export
        assert value is getattr(sys.modules[f"{name}.{export}"], export)


@pytest.mark.parametrize("name", PACKAGES)
def test_every_export_resolves(name):
    package = importlib.import_module(name)
    for export in package.__all__:
        assert getattr(package, export) is not None
