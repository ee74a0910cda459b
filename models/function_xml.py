"""Reading OpenSim Function elements of `.osim` files into
:mod:`mrsolve.models.functions` objects.

:func:`parse_function` reads a function element and :func:`find_function`
finds the function of a TransformAxis, a MovingPathPoint location, a
CoordinateCouplerConstraint or a MultiplierFunction in OpenSim 3 and 4
documents. Malformed elements raise
:class:`~mrsolve.models.exceptions.ModelFileError` naming the file, the
element and its owner.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable
from typing import Any

from .exceptions import ModelFileError
from .functions import (
    Constant,
    Function,
    GCVSpline,
    LinearFunction,
    MultiplierFunction,
    PiecewiseConstantFunction,
    PiecewiseLinearFunction,
    PolynomialFunction,
    SimmSpline,
    Sine,
    StepFunction,
)

__all__ = ["find_function", "parse_function"]


class _Reader:
    """Reads the properties of one function element, reporting errors as
    ModelFileError(path, "<Tag> in owner", problem)."""

    def __init__(self, elem: ET.Element, path: str | os.PathLike[str], owner: str):
        self.elem, self.path, self.owner = elem, path, owner
        self.where = f"<{elem.tag}> in {owner}"

    def error(self, problem: str) -> ModelFileError:
        return ModelFileError(str(self.path), self.where, problem)

    def numbers(self, tag: str) -> list[float] | None:
        """Whitespace-separated numbers of child <tag>; None when absent."""
        child = self.elem.find(tag)
        if child is None:
            return None
        out = []
        for word in (child.text or "").split():
            try:
                v = float(word)
            except ValueError:
                raise self.error(f"<{tag}> holds {word!r}, which is not a number") from None
            if not math.isfinite(v):
                raise self.error(f"<{tag}> holds {word!r}; values must be finite")
            out.append(v)
        return out

    def number(self, tag: str, default: float) -> float:
        values = self.numbers(tag)
        if values is None:
            return default
        if len(values) != 1:
            raise self.error(f"<{tag}> must hold one number, holds {len(values)}")
        return values[0]

    def build(self, cls: Callable[..., Function], *args: Any) -> Function:
        try:
            return cls(*args)
        except ValueError as e:
            raise self.error(str(e)) from None


def _parse_constant(r: _Reader) -> Function:
    return r.build(Constant, r.number("value", 0.0))


def _parse_linear(r: _Reader) -> Function:
    c = r.numbers("coefficients")
    if c is None:
        return LinearFunction()
    if len(c) != 2:
        raise r.error(f"<coefficients> must hold 2 numbers (slope intercept), holds {len(c)}")
    return r.build(LinearFunction, c[0], c[1])


def _parse_polynomial(r: _Reader) -> Function:
    c = r.numbers("coefficients")
    return r.build(PolynomialFunction, (1.0,) if c is None else tuple(c))


def _parse_sine(r: _Reader) -> Function:
    defaults = {"amplitude": 1.0, "omega": 1.0, "phase": 0.0, "offset": 0.0}
    return r.build(Sine, *(r.number(k, v) for k, v in defaults.items()))


def _parse_step(r: _Reader) -> Function:
    defaults = {
        "transition_start_time": 0.99,
        "transition_end_time": 1.01,
        "start_value": 0.0,
        "end_value": 1.0,
    }
    return r.build(StepFunction, *(r.number(k, v) for k, v in defaults.items()))


def _xy(r: _Reader) -> tuple[list[float], list[float]]:
    return r.numbers("x") or [], r.numbers("y") or []


def _parse_tabulated(cls: Callable[..., Function]) -> Callable[[_Reader], Function]:
    def parse(r: _Reader) -> Function:
        return r.build(cls, *_xy(r))

    return parse


def _parse_gcv(r: _Reader) -> Function:
    m = r.number("half_order", 0.0)
    if m != int(m):
        raise r.error(f"<half_order> must be an integer, is {m}")
    variance = r.number("error_variance", 0.0)
    if variance != 0.0:
        raise r.error(
            f"error_variance {variance} (a smoothing spline) is not supported; only 0 "
            "(interpolation) is"
        )
    return r.build(GCVSpline, int(m), *_xy(r))


def _parse_multiplier(r: _Reader) -> Function:
    inner = find_function(r.elem, r.path, r.where)
    return r.build(MultiplierFunction, inner, r.number("scale", 1.0))


_PARSERS: dict[str, Callable[[_Reader], Function]] = {
    "Constant": _parse_constant,
    "LinearFunction": _parse_linear,
    "PolynomialFunction": _parse_polynomial,
    "Sine": _parse_sine,
    "StepFunction": _parse_step,
    "SimmSpline": _parse_tabulated(SimmSpline),
    # OpenSim 4.6 reads these old names as SimmSpline.
    "NaturalCubicSpline": _parse_tabulated(SimmSpline),
    "natCubicSpline": _parse_tabulated(SimmSpline),
    "PiecewiseLinearFunction": _parse_tabulated(PiecewiseLinearFunction),
    "PiecewiseConstantFunction": _parse_tabulated(PiecewiseConstantFunction),
    "GCVSpline": _parse_gcv,
    "MultiplierFunction": _parse_multiplier,
}


def parse_function(elem: ET.Element, path: str | os.PathLike[str], owner: str) -> Function:
    """The function that ``elem`` (e.g. a ``<SimmSpline>`` element) defines.

    Args:
        elem: The function element itself.
        path: The model file, for error messages.
        owner: What the function belongs to, for error messages (e.g.
            "joint knee_r translation1").

    Raises:
        ModelFileError: unsupported type, or malformed or missing numbers.
    """
    parser = _PARSERS.get(elem.tag)
    if parser is None:
        raise ModelFileError(
            str(path),
            f"<{elem.tag}> in {owner}",
            f"unsupported function type {elem.tag!r}; supported: {', '.join(_PARSERS)}",
        )
    return parser(_Reader(elem, path, owner))


def find_function(parent: ET.Element, path: str | os.PathLike[str], owner: str) -> Function:
    """The function held by ``parent``, in any of the forms .osim files use:

    * a ``<function>`` child wrapping the function element (OpenSim 3
      TransformAxis; MultiplierFunction in both formats);
    * a function element named "function" (OpenSim 4 TransformAxis,
      ``<LinearFunction name="function">``);
    * the function element as the one object child (``<x_location>`` of a
      MovingPathPoint): OpenSim object elements are the capitalised ones.

    Raises:
        ModelFileError: no function, several, or one :func:`parse_function`
            rejects.
    """
    wrapper = parent.find("function")
    if wrapper is not None:
        inner = list(wrapper)
        if len(inner) != 1:
            raise ModelFileError(
                str(path), owner, f"<function> must hold one function element, holds {len(inner)}"
            )
        return parse_function(inner[0], path, owner)
    candidates = [c for c in parent if c.get("name") == "function"]
    if not candidates:
        candidates = [c for c in parent if c.tag[:1].isupper()]
    if len(candidates) != 1:
        found = ", ".join(f"<{c.tag}>" for c in candidates) or "none"
        raise ModelFileError(
            str(path), owner, f"expected one function element in <{parent.tag}>, found {found}"
        )
    return parse_function(candidates[0], path, owner)
