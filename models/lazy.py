"""Package attributes imported on first use (PEP 562), so that importing a
package (``mrsolve.models``, ``mrsolve.kinematics``) loads none of its
modules until one of its names is asked for: the command line then pays
only for the modules a command uses (SciPy's spatial and optimization
modules take a third of a second to import). An export named like its
module (``mrsolve.ocp.static_optimization``) is the exported function,
whether or not the module has been imported (``import a.b as m`` then binds
the function too; import such modules by ``from a.b import name``)."""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: dict[str, tuple[str, ...]]
) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """(``__getattr__``, ``__dir__``, ``__all__``) for `package` exporting
    the names of each module: ``{".module": ("name", ...)}``."""
    where = {name: module for module, names in exports.items() for name in names}

    def getattr_(name: str):
        try:
            module = where[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        return getattr(importlib.import_module(module, package), name)

    def dir_() -> list[str]:
        return sorted(where)

    # An export named like a submodule (``inverse_dynamics``) stays the
    # export: importing the submodule does not replace it on the package.
    sys.modules[package].__class__ = _exporting(frozenset(where))
    return getattr_, dir_, sorted(where)


def _exporting(names: frozenset[str]) -> type:
    """A module type on which importing a submodule does not bind its name
    when that name is one of the exported `names`."""

    class Package(types.ModuleType):
        def __setattr__(self, name, value):
            if name in names and isinstance(value, types.ModuleType):
                return
            super().__setattr__(name, value)

    return Package
