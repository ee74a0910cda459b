"""OpenSim's one-argument Function types, evaluated with NumPy alone.

Each type is a small frozen dataclass named after its OpenSim class, with

* ``value(x)`` and ``derivative(x, order)`` (order 1 or 2, analytic), where
  ``x`` is a float (a float is returned) or an array of any shape (an array of
  that shape is returned);
* ``to_dict()``, a JSON-serialisable dict whose ``"type"`` is the OpenSim
  class name, inverted by :func:`function_from_dict`.

:mod:`mrsolve.models.function_xml` reads them from ``.osim`` elements.

The functions carry no units of their own: ``x`` is whatever the owner feeds
them (a coordinate in rad or m, or time in s) and the value has the owner's
units (rad or m for a TransformAxis, m for a path point location); the k-th
derivative has units value/x^k.

Everything reproduces OpenSim 4.6 (values and derivatives agree to about
1e-15 relative; GCVSpline see below), including how each type behaves outside
its x range and OpenSim's small tolerances:

* ``SimmSpline`` is the cubic interpolating spline of SIMM (Forsythe, Malcolm
  and Moler, *Computer Methods for Mathematical Computations*, 1977): not
  natural; the third derivative at each end equals that of the cubic through
  the four end points. Three points give the interpolating parabola, two
  points a straight line. Outside the x range it continues along the tangent
  at the end point (second derivative 0 there). ``NaturalCubicSpline`` (and
  ``natCubicSpline``) elements are read as ``SimmSpline``, as OpenSim 4.6
  does (it renames the type on reading).
* ``PiecewiseLinearFunction`` extrapolates along its first/last segment,
  ``PiecewiseConstantFunction`` holds its first/last value; on (x_i, x_i+1)
  the latter is y_i.
* ``GCVSpline`` is supported with ``error_variance`` 0 only (the default, and
  what OpenSim writes): the natural interpolating spline of degree
  2*half_order - 1 (1, 3, 5 or 7), extended outside the x range by a
  polynomial of degree half_order - 1, as Woltring's GCVSPL does. Smoothing
  (error_variance other than 0) is not supported. OpenSim ignores the
  ``weights`` and ``coefficients`` properties, and so does this module.
  Fitting solves a dense system of 2*half_order*(n-1) equations, which is
  fine for the few hundred points such functions have. On evenly spread
  knots it agrees with OpenSim to about 1e-13 relative. On strongly clustered
  knots the fit is ill-conditioned and OpenSim's own fit loses digits: on the
  knee spline knots (spacings from 1.7e-4 to 1.9) its cubic's f'' is off by
  2e-7 relative from the exact (rational arithmetic) solution, this module's
  by 1e-11.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# From OpenSim's SimmMacros.h: knot spacings are taken to be at least
# TINY_NUMBER, and an x within ROUNDOFF_ERROR of an end knot counts as that knot.
_TINY_NUMBER = 1e-7
_ROUNDOFF_ERROR = 2e-13


def _floats(values: ArrayLike, name: str) -> tuple[float, ...]:
    """``values`` as a tuple of finite floats; ValueError otherwise."""
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite numbers")
    return tuple(float(v) for v in arr)


def _finite(value: float, name: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, not {value!r}")
    return v


def _knots(x: ArrayLike, y: ArrayLike, minimum: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Validated (x, y) of a tabulated function: equal lengths, at least
    ``minimum`` points, x strictly increasing."""
    xs, ys = _floats(x, "x"), _floats(y, "y")
    if len(xs) != len(ys):
        raise ValueError(f"x has {len(xs)} values but y has {len(ys)}")
    if len(xs) < minimum:
        raise ValueError(f"needs at least {minimum} points (x, y), has {len(xs)}")
    if any(b <= a for a, b in zip(xs[:-1], xs[1:], strict=True)):
        raise ValueError("x must be strictly increasing")
    return xs, ys


def _opensim_interval(knots: FloatArray, x: FloatArray) -> NDArray[np.intp]:
    """Index k with knots[k] <= x <= knots[k+1], chosen the way OpenSim's
    bisection chooses it (which matters when x is exactly an interior knot of
    a discontinuous function). x is clipped into the knot range first."""
    shape = np.shape(x)
    x = np.clip(x, knots[0], knots[-1])
    # Strictly between two knots the interval is unique: a sorted search finds
    # it. On a knot (or NaN) the bisection's path decides, so it is replayed
    # for those elements only.
    x = np.atleast_1d(x)
    k = np.searchsorted(knots, x, side="right") - 1
    tie = ~(x > knots[k])
    if tie.any():
        k[tie] = _bisection_interval(knots, x[tie])
    return k.reshape(shape)


def _bisection_interval(knots: FloatArray, x: FloatArray) -> NDArray[np.intp]:
    """OpenSim's bisection for the interval of each x (within the knot range)."""
    n = knots.size
    lo = np.zeros(x.shape, dtype=np.intp)
    hi = np.full(x.shape, n, dtype=np.intp)
    k = np.zeros(x.shape, dtype=np.intp)
    active = np.ones(x.shape, dtype=bool)
    while active.any():
        k = np.where(active, (lo + hi) // 2, k)
        left = active & (x < knots[k])
        right = active & ~left & (x > knots[np.minimum(k + 1, n - 1)])
        hi = np.where(left, k, hi)
        lo = np.where(right, k, lo)
        active = left | right
    return k


def _with_ends(x: FloatArray, knots: FloatArray, ends, inside: FloatArray) -> FloatArray:
    """``inside``, except below / above the knots and within ROUNDOFF_ERROR of
    the first / last knot, where ``ends`` (four values, in that order of
    precedence) apply: how OpenSim's splines treat the ends."""
    below, above = x < knots[0], x > knots[-1]
    at_first = np.abs(x - knots[0]) <= _ROUNDOFF_ERROR
    at_last = np.abs(x - knots[-1]) <= _ROUNDOFF_ERROR
    # Nested where: np.select costs ~50 us per call, which the one-pose
    # evaluations of inverse kinematics pay hundreds of times per frame.
    out = np.where(at_last, ends[3], inside)
    out = np.where(at_first, ends[2], out)
    out = np.where(above, ends[1], out)
    return np.where(below, ends[0], out)


def solve_tridiagonal(
    sub: FloatArray, diag: FloatArray, sup: FloatArray, rhs: FloatArray
) -> FloatArray:
    """Solve a tridiagonal system by elimination without pivoting.
    ``sub[i]`` multiplies unknown i-1 in row i (sub[0] unused), ``sup[i]``
    unknown i+1 in row i (sup[-1] unused); `rhs` (n,) or (n, k) columns."""
    n = diag.size
    d, r = diag.astype(float), rhs.astype(float)
    for i in range(1, n):
        w = sub[i] / d[i - 1]
        d[i] -= w * sup[i - 1]
        r[i] -= w * r[i - 1]
    out = np.empty_like(r)
    out[-1] = r[-1] / d[-1]
    for i in range(n - 2, -1, -1):
        out[i] = (r[i] - sup[i] * out[i + 1]) / d[i]
    return out


class Function:
    """Base of the OpenSim function types: a function of one variable."""

    type_name: ClassVar[str]

    def value(self, x: ArrayLike) -> float | FloatArray:
        """f(x); a float for a scalar x, else an array shaped like x."""
        xa = np.asarray(x, dtype=float)
        out = self._eval(xa, 0)
        return float(out) if xa.ndim == 0 else out

    def derivative(self, x: ArrayLike, order: int = 1) -> float | FloatArray:
        """d^order f / dx^order at x (order 1 or 2); a float for a scalar x,
        else an array shaped like x."""
        if order not in (1, 2):
            raise ValueError(f"derivative order must be 1 or 2, not {order!r}")
        xa = np.asarray(x, dtype=float)
        out = self._eval(xa, order)
        return float(out) if xa.ndim == 0 else out

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        """The order-th derivative (0 = value) at every element of x."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form; ``function_from_dict`` inverts it."""
        out: dict[str, Any] = {"type": self.type_name}
        for f in fields(self):
            if not f.init:
                continue
            v = getattr(self, f.name)
            if isinstance(v, Function):
                v = v.to_dict()
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out


@dataclass(frozen=True)
class Constant(Function):
    """f(x) = constant (OpenSim's ``<value>``)."""

    type_name: ClassVar[str] = "Constant"
    constant: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "constant", _finite(self.constant, "value"))

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        return np.full(x.shape, self.constant if order == 0 else 0.0)


@dataclass(frozen=True)
class LinearFunction(Function):
    """f(x) = slope * x + intercept; OpenSim's ``<coefficients>`` are
    "slope intercept", by default "1 0"."""

    type_name: ClassVar[str] = "LinearFunction"
    slope: float = 1.0
    intercept: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "slope", _finite(self.slope, "slope"))
        object.__setattr__(self, "intercept", _finite(self.intercept, "intercept"))

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        if order == 0:
            return x * self.slope + self.intercept
        return np.full(x.shape, self.slope if order == 1 else 0.0)


@dataclass(frozen=True)
class PolynomialFunction(Function):
    """f(x) = c[0] x^(n-1) + c[1] x^(n-2) + ... + c[n-1]: coefficients from
    the highest power down, as in OpenSim; by default (1,)."""

    type_name: ClassVar[str] = "PolynomialFunction"
    coefficients: tuple[float, ...] = (1.0,)

    def __post_init__(self) -> None:
        c = _floats(self.coefficients, "coefficients")
        if not c:
            raise ValueError("needs at least one coefficient")
        object.__setattr__(self, "coefficients", c)

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        degree = len(self.coefficients) - 1
        out = np.zeros(x.shape)
        for i in range(degree - order + 1):
            power = degree - i
            c = self.coefficients[i] * math.perm(power, order)
            out = out * x + c
        return out


@dataclass(frozen=True)
class Sine(Function):
    """f(x) = amplitude * sin(omega * x + phase) + offset; omega in rad per
    unit of x (rad/s when x is time), phase in rad."""

    type_name: ClassVar[str] = "Sine"
    amplitude: float = 1.0
    omega: float = 1.0
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "phase", "offset"):
            object.__setattr__(self, name, _finite(getattr(self, name), name))

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        arg = self.omega * x + self.phase
        if order == 0:
            return self.amplitude * np.sin(arg) + self.offset
        return self.amplitude * self.omega**order * np.sin(arg + order * math.pi / 2)


@dataclass(frozen=True)
class StepFunction(Function):
    """Smooth step from ``start_value`` to ``end_value`` as x goes from
    ``transition_start_time`` to ``transition_end_time`` (units of x; the two
    may be in either order but must differ), along the quintic
    10s^3 - 15s^4 + 6s^5 of s = (x - start)/(end - start) (Simbody's
    Function::Step); constant before and after."""

    type_name: ClassVar[str] = "StepFunction"
    transition_start_time: float = 0.99
    transition_end_time: float = 1.01
    start_value: float = 0.0
    end_value: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _finite(getattr(self, f.name), f.name))
        if self.transition_start_time == self.transition_end_time:
            raise ValueError("transition_start_time and transition_end_time must differ")

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        x0, x1 = self.transition_start_time, self.transition_end_time
        inv = 1.0 / (x1 - x0)
        sign = math.copysign(1.0, inv)
        rise = self.end_value - self.start_value
        s = np.clip((x - x0) * inv, 0.0, 1.0)
        if order == 0:
            inside = self.start_value + rise * (s**3 * (10.0 + s * (6.0 * s - 15.0)))
        elif order == 1:
            inside = rise * inv * 30.0 * (s * (s - 1.0)) ** 2
        else:
            inside = rise * inv**2 * 60.0 * s * (1.0 + s * (2.0 * s - 3.0))
        before = (x - x0) * sign <= 0
        after = (x - x1) * sign >= 0
        if order == 0:
            return np.where(before, self.start_value, np.where(after, self.end_value, inside))
        return np.where(before | after, 0.0, inside)


@dataclass(frozen=True)
class SimmSpline(Function):
    """OpenSim's (and SIMM's) cubic interpolating spline through (x, y), with
    the Forsythe-Malcolm-Moler end conditions (see the module docstring);
    at least 2 points, x strictly increasing. Linear outside the x range."""

    type_name: ClassVar[str] = "SimmSpline"
    x: tuple[float, ...]
    y: tuple[float, ...]
    _xs: FloatArray = field(init=False, repr=False, compare=False)
    _ys: FloatArray = field(init=False, repr=False, compare=False)
    _coef: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        xs, ys = _knots(self.x, self.y, 2)
        object.__setattr__(self, "x", xs)
        object.__setattr__(self, "y", ys)
        xa, ya = np.array(xs), np.array(ys)
        object.__setattr__(self, "_xs", xa)
        object.__setattr__(self, "_ys", ya)
        object.__setattr__(self, "_coef", self._coefficients(xa, ya))

    @staticmethod
    def _coefficients(x: FloatArray, y: FloatArray) -> FloatArray:
        """(n, 3) array of b, c, d: on [x_k, x_k+1],
        f = y_k + b_k t + c_k t^2 + d_k t^3 with t = x - x_k; row n-1 holds
        the slope and half the curvature at the last knot."""
        n = x.size
        h = np.maximum(_TINY_NUMBER, np.diff(x))
        slope = np.diff(y) / h
        out = np.zeros((n, 3))
        if n == 2:
            out[:, 0] = slope[0]
            return out
        # Unknowns sigma_k = f''(x_k) / 6; interior rows are the usual
        # continuity of f' at each interior knot.
        sub, diag, sup, rhs = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        sub[1:-1], sup[1:-1] = h[:-1], h[1:]
        diag[1:-1] = 2.0 * (h[:-1] + h[1:])
        rhs[1:-1] = np.diff(slope)
        # End rows: sigma_1 - sigma_0 (and sigma_n-2 - sigma_n-1) fixed by the
        # third divided difference of the four end points; 0 for 3 points.
        diag[0], sup[0] = -h[0], h[0]
        sub[-1], diag[-1] = h[-1], -h[-1]
        if n > 3:

            def span(i: int, j: int) -> float:
                return max(_TINY_NUMBER, x[j] - x[i])

            first = (slope[2] - slope[1]) / span(1, 3) - (slope[1] - slope[0]) / span(0, 2)
            last = (slope[-1] - slope[-2]) / span(n - 3, n - 1) - (slope[-2] - slope[-3]) / span(
                n - 4, n - 2
            )
            rhs[0] = first * h[0] ** 2 / span(0, 3)
            rhs[-1] = -last * h[-1] ** 2 / span(n - 4, n - 1)
        sigma = solve_tridiagonal(sub, diag, sup, rhs)
        out[:-1, 0] = slope - h * (sigma[1:] + 2.0 * sigma[:-1])
        out[-1, 0] = slope[-1] + h[-1] * (sigma[-2] + 2.0 * sigma[-1])
        out[:, 1] = 3.0 * sigma
        out[:-1, 2] = (sigma[1:] - sigma[:-1]) / h
        return out

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        xs, ys, coef = self._xs, self._ys, self._coef
        b, c, d = coef[:, 0], coef[:, 1], coef[:, 2]
        k = _opensim_interval(xs, x)
        t = x - xs[k]
        if order == 0:
            inside = ys[k] + t * (b[k] + t * (c[k] + t * d[k]))
            ends = (ys[0] + (x - xs[0]) * b[0], ys[-1] + (x - xs[-1]) * b[-1], ys[0], ys[-1])
        elif order == 1:
            inside = b[k] + t * (2.0 * c[k] + 3.0 * t * d[k])
            ends = (b[0], b[-1], b[0], b[-1])
        else:
            inside = 2.0 * c[k] + 6.0 * t * d[k]
            ends = (0.0, 0.0, 2.0 * c[0], 2.0 * c[-1])
        return _with_ends(x, xs, ends, inside)


@dataclass(frozen=True)
class PiecewiseLinearFunction(Function):
    """Straight lines between the points (x, y), continued along the first
    and last segments outside the x range; at least 1 point, x strictly
    increasing. The second derivative is 0."""

    type_name: ClassVar[str] = "PiecewiseLinearFunction"
    x: tuple[float, ...]
    y: tuple[float, ...]
    _xs: FloatArray = field(init=False, repr=False, compare=False)
    _ys: FloatArray = field(init=False, repr=False, compare=False)
    _slope: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        xs, ys = _knots(self.x, self.y, 1)
        object.__setattr__(self, "x", xs)
        object.__setattr__(self, "y", ys)
        xa, ya = np.array(xs), np.array(ys)
        slope = np.zeros(xa.size)
        if xa.size > 1:
            slope[:-1] = np.diff(ya) / np.maximum(_TINY_NUMBER, np.diff(xa))
            slope[-1] = slope[-2]
        object.__setattr__(self, "_xs", xa)
        object.__setattr__(self, "_ys", ya)
        object.__setattr__(self, "_slope", slope)

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        if order == 2:
            return np.zeros(x.shape)
        xs, ys, b = self._xs, self._ys, self._slope
        k = _opensim_interval(xs, x)
        if order == 0:
            inside = ys[k] + (x - xs[k]) * b[k]
            ends = (ys[0] + (x - xs[0]) * b[0], ys[-1] + (x - xs[-1]) * b[-1], ys[0], ys[-1])
        else:
            inside = b[k]
            ends = (b[0], b[-1], b[0], b[-1])
        return _with_ends(x, xs, ends, inside)


@dataclass(frozen=True)
class PiecewiseConstantFunction(Function):
    """y_k on (x_k, x_k+1), y_0 up to x_0 and y_n-1 from x_n-1 on; at a knot,
    the value OpenSim's bisection picks. At least 1 point, x strictly
    increasing. Derivatives are 0."""

    type_name: ClassVar[str] = "PiecewiseConstantFunction"
    x: tuple[float, ...]
    y: tuple[float, ...]
    _xs: FloatArray = field(init=False, repr=False, compare=False)
    _ys: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        xs, ys = _knots(self.x, self.y, 1)
        object.__setattr__(self, "x", xs)
        object.__setattr__(self, "y", ys)
        object.__setattr__(self, "_xs", np.array(xs))
        object.__setattr__(self, "_ys", np.array(ys))

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        if order > 0:
            return np.zeros(x.shape)
        xs, ys = self._xs, self._ys
        first = (x < xs[0]) | (np.abs(x - xs[0]) <= _ROUNDOFF_ERROR)
        last = (x > xs[-1]) | (np.abs(x - xs[-1]) <= _ROUNDOFF_ERROR)
        inside = ys[_opensim_interval(xs, x)]
        return np.where(first, ys[0], np.where(last, ys[-1], inside))


@dataclass(frozen=True)
class GCVSpline(Function):
    """Natural interpolating spline of degree 2*half_order - 1 (half_order 1
    to 4: linear, cubic, quintic, heptic) through (x, y), as OpenSim's
    GCVSpline with error_variance 0; needs at least 2*half_order points, x
    strictly increasing. Outside the x range it is the polynomial of degree
    half_order - 1 that matches the end point's lower derivatives."""

    type_name: ClassVar[str] = "GCVSpline"
    half_order: int
    x: tuple[float, ...]
    y: tuple[float, ...]
    _xs: FloatArray = field(init=False, repr=False, compare=False)
    _origin: FloatArray = field(init=False, repr=False, compare=False)
    _scale: FloatArray = field(init=False, repr=False, compare=False)
    _poly: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        m = self.half_order
        if isinstance(m, bool) or not isinstance(m, int | np.integer) or not 1 <= m <= 4:
            raise ValueError(f"half_order must be 1, 2, 3 or 4, not {m!r}")
        m = int(m)
        object.__setattr__(self, "half_order", m)
        xs, ys = _knots(self.x, self.y, 2 * m)
        object.__setattr__(self, "x", xs)
        object.__setattr__(self, "y", ys)
        xa = np.array(xs)
        h = np.diff(xa)
        pieces = self._pieces(xa, np.array(ys), m)
        # Segments 0 and n extend the spline outside the range: the end
        # point's Taylor polynomial of degree m-1, in the units of the
        # neighbouring piece.
        left = np.zeros(2 * m)
        left[:m] = pieces[0, :m]
        right = np.zeros(2 * m)
        for r in range(m):
            right[r] = sum(pieces[-1, j] * math.comb(j, r) for j in range(r, 2 * m))
        object.__setattr__(self, "_xs", xa)
        object.__setattr__(self, "_origin", np.concatenate([xa[:1], xa[:-1], xa[-1:]]))
        object.__setattr__(self, "_scale", np.concatenate([h[:1], h, h[-1:]]))
        object.__setattr__(self, "_poly", np.vstack([left, pieces, right]))

    @property
    def degree(self) -> int:
        """Polynomial degree of the pieces, 2*half_order - 1."""
        return 2 * self.half_order - 1

    @staticmethod
    def _pieces(x: FloatArray, y: FloatArray, m: int) -> FloatArray:
        """(n-1, 2m) coefficients a of the pieces: on [x_i, x_i+1],
        f = sum_k a[i, k] u^k with u = (x - x_i) / (x_i+1 - x_i)."""
        n, p = x.size, 2 * m
        h = np.diff(x)

        def deriv_row(r: int, u: float) -> FloatArray:
            """d^r/du^r of the monomials u^k at u."""
            row = np.zeros(p)
            for j in range(r, p):
                row[j] = math.perm(j, r) * u ** (j - r)
            return row

        rows, rhs = [], []

        def equation(coeffs: dict[int, FloatArray], value: float) -> None:
            row = np.zeros(p * (n - 1))
            for piece, c in coeffs.items():
                row[piece * p : (piece + 1) * p] = c
            rows.append(row)
            rhs.append(value)

        for i in range(n - 1):
            equation({i: deriv_row(0, 0.0)}, y[i])
            equation({i: deriv_row(0, 1.0)}, y[i + 1])
        for i in range(n - 2):
            g = min(h[i], h[i + 1])  # keeps both sides of a row at most 1
            for r in range(1, p - 1):
                equation(
                    {
                        i: deriv_row(r, 1.0) * (g / h[i]) ** r,
                        i + 1: -deriv_row(r, 0.0) * (g / h[i + 1]) ** r,
                    },
                    0.0,
                )
        for r in range(m, p - 1):  # natural end conditions
            equation({0: deriv_row(r, 0.0)}, 0.0)
            equation({n - 2: deriv_row(r, 1.0)}, 0.0)
        return np.linalg.solve(np.array(rows), np.array(rhs)).reshape(n - 1, p)

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        seg = np.searchsorted(self._xs, x, side="right")
        h = self._scale[seg]
        u = (x - self._origin[seg]) / h
        poly = self._poly[seg]
        p = poly.shape[-1]
        out = np.zeros(x.shape)
        for j in range(p - 1, order - 1, -1):
            out = out * u + poly[..., j] * math.perm(j, order)
        return out / h**order


@dataclass(frozen=True)
class MultiplierFunction(Function):
    """f(x) = scale * function(x)."""

    type_name: ClassVar[str] = "MultiplierFunction"
    function: Function
    scale: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.function, Function):
            raise ValueError(f"function must be a Function, not {type(self.function).__name__}")
        object.__setattr__(self, "scale", _finite(self.scale, "scale"))

    def _eval(self, x: FloatArray, order: int) -> FloatArray:
        return self.function._eval(x, order) * self.scale


_TYPES: dict[str, type[Function]] = {
    cls.type_name: cls
    for cls in (
        Constant,
        LinearFunction,
        PolynomialFunction,
        Sine,
        StepFunction,
        SimmSpline,
        PiecewiseLinearFunction,
        PiecewiseConstantFunction,
        GCVSpline,
        MultiplierFunction,
    )
}


def function_from_dict(d: dict[str, Any]) -> Function:
    """Rebuild a function from ``Function.to_dict()``; ValueError if ``d`` is
    not such a dict."""
    try:
        cls = _TYPES[d["type"]]
    except (KeyError, TypeError):
        raise ValueError(f"not a function dict: {d!r}") from None
    kwargs = {k: v for k, v in d.items() if k != "type"}
    if "function" in kwargs:
        kwargs["function"] = function_from_dict(kwargs["function"])
    try:
        return cls(**kwargs)
    except TypeError as e:
        raise ValueError(f"bad {d['type']} dict: {e}") from None


__all__ = [
    "Constant",
    "Function",
    "GCVSpline",
    "LinearFunction",
    "MultiplierFunction",
    "PiecewiseConstantFunction",
    "PiecewiseLinearFunction",
    "PolynomialFunction",
    "SimmSpline",
    "Sine",
    "StepFunction",
    "function_from_dict",
]
