"""NumPy-or-CasADi dispatch for the transcendental functions of the muscle model.

Every muscle formula in :mod:`mrsolve.muscles` is written once, with plain
arithmetic plus the functions below. Each function looks at its argument: a
CasADi value (``SX``, ``MX`` or ``DM``) is handed to ``casadi``, anything else
(float, sequence, ``numpy.ndarray``) to ``numpy``. CasADi is never imported
here unless a CasADi value is already in hand, so NumPy-only use of the
muscle model does not load it (the ``opensim`` Python package bundles its own
CasADi and cannot share a process with the ``casadi`` wheel).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = [
    "Value",
    "is_casadi",
    "as_value",
    "exp",
    "log",
    "sqrt",
    "tanh",
    "sinh",
    "arcsinh",
    "cos",
    "sin",
    "where",
    "clip",
]

#: A float, a ``numpy.ndarray`` or a CasADi ``SX``/``MX``/``DM``.
Value = Any


def is_casadi(*values: Value) -> bool:
    """Whether any of `values` is a CasADi type (``SX``, ``MX``, ``DM``)."""
    return any(type(v).__module__.startswith("casadi") for v in values)


def as_value(x: Value) -> Value:
    """`x` unchanged when it is a CasADi value, else as a float ndarray (so that
    lists and tuples take part in arithmetic)."""
    return x if is_casadi(x) else np.asarray(x, dtype=float)


def _dispatched(numpy_name: str, casadi_name: str) -> Callable[[Value], Value]:
    numpy_function = getattr(np, numpy_name)

    def function(x: Value) -> Value:
        if is_casadi(x):
            return getattr(sys.modules["casadi"], casadi_name)(x)
        return numpy_function(x)

    function.__name__ = numpy_name
    function.__qualname__ = numpy_name
    function.__doc__ = (
        f"Elementwise ``{numpy_name}``: ``casadi.{casadi_name}`` for CasADi "
        f"values, ``numpy.{numpy_name}`` otherwise."
    )
    return function


exp = _dispatched("exp", "exp")
log = _dispatched("log", "log")
sqrt = _dispatched("sqrt", "sqrt")
tanh = _dispatched("tanh", "tanh")
sinh = _dispatched("sinh", "sinh")
arcsinh = _dispatched("arcsinh", "asinh")
cos = _dispatched("cos", "cos")
sin = _dispatched("sin", "sin")


def clip(x: Value, lo: float, hi: float) -> Value:
    """Elementwise `x` limited to [lo, hi]: ``fmin(fmax(x, lo), hi)`` for
    CasADi values, ``numpy.clip`` otherwise."""
    if is_casadi(x):
        ca = sys.modules["casadi"]
        return ca.fmin(ca.fmax(x, lo), hi)
    return np.clip(x, lo, hi)


def where(condition: Value, x: Value, y: Value) -> Value:
    """Elementwise `x` where `condition` holds, else `y`: ``casadi.if_else``
    for CasADi values (the branch not taken does not reach the result, not
    even as NaN), ``numpy.where`` otherwise."""
    if is_casadi(condition, x, y):
        return sys.modules["casadi"].if_else(condition, x, y)
    return np.where(condition, x, y)
