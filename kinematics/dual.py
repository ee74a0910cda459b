"""Values carried with their first derivatives (forward-mode differentiation).

The ellipsoid wrap (:mod:`.wrap_ellipsoid`) is a chain of many small
geometric steps over arrays of segments; writing every step once on
:class:`Dual` numbers gives each step's value and its derivatives with
respect to the segment's end points from the same formula. Iterative steps
(roots of polynomials) are solved on values; their derivatives come from
the implicit function theorem or from the iterations themselves. (The
torus, built on the complex-step-safe cylinder, uses complex steps.)

A :class:`Dual` holds ``value`` of shape ``S`` and ``grad`` of shape
``(K,) + S``: the derivative of every entry with respect to K inputs, the
input axis first so that the value's own axes broadcast as NumPy does.
Reductions and indexing take the value's axes counted from the end
(``axis=-1``), which are the same axes in both arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Dual",
    "absolute",
    "arccos",
    "concat",
    "cos",
    "cross",
    "dot",
    "norm",
    "normalize",
    "sin",
    "sqrt",
    "stack",
    "variables",
    "where",
]

# WrapMath::NormalizeOrZero: vectors shorter than this (SimTK::Eps) become 0.
_NORMALIZE_EPS = np.finfo(float).eps


@dataclass(frozen=True, eq=False)
class Dual:
    """A value and its derivatives with respect to K inputs.

    Attributes:
        value: (...) array.
        grad: (K, ...) derivatives of every entry of `value`.
    """

    value: np.ndarray
    grad: np.ndarray

    # NumPy arrays on the left of an operator defer to Dual's reflected methods.
    __array_ufunc__ = None

    @property
    def shape(self) -> tuple[int, ...]:
        return self.value.shape

    def __getitem__(self, key) -> Dual:
        key = key if isinstance(key, tuple) else (key,)
        return Dual(self.value[key], self.grad[(slice(None), *key)])

    def __neg__(self) -> Dual:
        return Dual(-self.value, -self.grad)

    def __add__(self, other) -> Dual:
        if isinstance(other, Dual):
            v = self.value + other.value
            return Dual(v, _grad(self, v.ndim) + _grad(other, v.ndim))
        v = self.value + other
        if v.shape == self.value.shape:
            return Dual(v, self.grad)
        return Dual(v, np.broadcast_to(_grad(self, v.ndim), (self.k, *v.shape)))

    __radd__ = __add__

    def __sub__(self, other) -> Dual:
        return self + (-other)

    def __rsub__(self, other) -> Dual:
        return (-self) + other

    def __mul__(self, other) -> Dual:
        if isinstance(other, Dual):
            v = self.value * other.value
            return Dual(v, _grad(self, v.ndim) * other.value + self.value * _grad(other, v.ndim))
        v = self.value * other
        return Dual(v, _grad(self, v.ndim) * other)

    __rmul__ = __mul__

    def __truediv__(self, other) -> Dual:
        if isinstance(other, Dual):
            inv = 1.0 / other.value
            v = self.value * inv
            return Dual(v, (_grad(self, v.ndim) - v * _grad(other, v.ndim)) * inv)
        v = self.value / other
        return Dual(v, _grad(self, v.ndim) / other)

    def __rtruediv__(self, other) -> Dual:
        v = other / self.value
        return Dual(v, -v / self.value * _grad(self, v.ndim))

    @property
    def k(self) -> int:
        """The number of inputs the derivatives are taken with respect to."""
        return self.grad.shape[0]

    def sum(self, axis: int = -1) -> Dual:
        """Sum over a value axis (counted from the end)."""
        if axis >= 0:
            raise ValueError("Dual.sum takes value axes counted from the end (axis < 0)")
        return Dual(self.value.sum(axis=axis), self.grad.sum(axis=axis))

    def take(self, index: np.ndarray) -> Dual:
        """Entries ``[..., index[...]]`` of the last value axis: one per
        leading position (`index` has the leading shape)."""
        idx = np.expand_dims(index, -1)
        v = np.take_along_axis(self.value, idx, axis=-1)[..., 0]
        g = np.take_along_axis(self.grad, np.broadcast_to(idx, (1, *idx.shape)), axis=-1)
        return Dual(v, g[..., 0])

    def put(self, mask: np.ndarray, other: Dual) -> Dual:
        """A copy with the leading positions `mask` replaced by `other`
        (which holds exactly those positions, in order)."""
        v, g = self.value.copy(), self.grad.copy()
        v[mask] = other.value
        g[:, mask] = other.grad
        return Dual(v, g)


def variables(*arrays: np.ndarray) -> tuple[Dual, ...]:
    """Each of `arrays` ((..., m) each, same leading shape) as independent
    inputs: K = the sum of their last dimensions, in the order given."""
    total = sum(a.shape[-1] for a in arrays)
    out, k = [], 0
    for a in arrays:
        a = np.asarray(a, dtype=float)
        m = a.shape[-1]
        g = np.zeros((total, *a.shape))
        for i in range(m):
            g[k + i, ..., i] = 1.0
        out.append(Dual(a, g))
        k += m
    return tuple(out)


def _grad(d: Dual, ndim: int) -> np.ndarray:
    """d's derivatives shaped to broadcast against values of `ndim` axes (the
    input axis stays first: missing value axes are inserted after it)."""
    missing = ndim - d.grad.ndim + 1
    if missing <= 0:
        return d.grad
    return d.grad.reshape((d.k,) + (1,) * missing + d.value.shape)


def _lift(x, like: Dual) -> Dual:
    if isinstance(x, Dual):
        return x
    x = np.asarray(x, dtype=float)
    return Dual(x, np.zeros((like.grad.shape[0], *x.shape)))


def where(cond: np.ndarray, a, b) -> Dual:
    """Elementwise choice ``a if cond else b`` (either may be a constant)."""
    ref = a if isinstance(a, Dual) else b
    a, b = _lift(a, ref), _lift(b, ref)
    v = np.where(cond, a.value, b.value)
    return Dual(v, np.where(cond, _grad(a, v.ndim), _grad(b, v.ndim)))


def stack(items, axis: int = -1) -> Dual:
    """Stack Duals along a new value axis (counted from the end)."""
    if axis >= 0:
        raise ValueError("stack takes value axes counted from the end (axis < 0)")
    ref = next(x for x in items if isinstance(x, Dual))
    items = [_lift(x, ref) for x in items]
    shape = np.broadcast_shapes(*(x.value.shape for x in items))
    return Dual(
        np.stack([np.broadcast_to(x.value, shape) for x in items], axis=axis),
        np.stack(
            [np.broadcast_to(_grad(x, len(shape)), (ref.k, *shape)) for x in items], axis=axis
        ),
    )


def concat(items, axis: int = -1) -> Dual:
    """Join Duals along an existing value axis (counted from the end)."""
    if axis >= 0:
        raise ValueError("concat takes value axes counted from the end (axis < 0)")
    return Dual(
        np.concatenate([x.value for x in items], axis=axis),
        np.concatenate([x.grad for x in items], axis=axis),
    )


# The elementary functions also take plain arrays (then they are NumPy's), so
# that one formula serves values alone and values with derivatives.


def absolute(x):
    if not isinstance(x, Dual):
        return np.abs(x)
    return Dual(np.abs(x.value), np.sign(x.value) * x.grad)


def sqrt(x):
    if not isinstance(x, Dual):
        return np.sqrt(x)
    v = np.sqrt(x.value)
    return Dual(v, x.grad / (2.0 * v))


def cos(x):
    if not isinstance(x, Dual):
        return np.cos(x)
    return Dual(np.cos(x.value), -np.sin(x.value) * x.grad)


def sin(x):
    if not isinstance(x, Dual):
        return np.sin(x)
    return Dual(np.sin(x.value), np.cos(x.value) * x.grad)


def arccos(x: Dual) -> Dual:
    """acos of `x` clipped to [-1, 1] (rounding can push a cosine past 1)."""
    c = np.clip(x.value, -1.0, 1.0)
    s = np.sqrt(1.0 - c * c)
    return Dual(np.arccos(c), -x.grad / np.where(s > 0, s, np.inf))


def dot(a: Dual, b) -> Dual:
    """Dot product over the last value axis."""
    return (a * b).sum(-1)


def cross(a: Dual, b) -> Dual:
    """Cross product of (..., 3) vectors."""
    if not isinstance(a, Dual):
        return -cross(b, a)
    return stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ]
    )


def norm(a: Dual) -> Dual:
    """Euclidean norm over the last axis; a zero vector gets zero derivatives
    (the norm of a difference that vanishes identically, as ``|p - r1|`` when
    the tangent point is the path point itself)."""
    n = np.sqrt((a.value * a.value).sum(-1))
    safe = np.where(n > 0, n, np.inf)
    return Dual(n, (a.grad * a.value).sum(-1) / safe)


def normalize(a: Dual) -> Dual:
    """``a / |a|`` over the last axis, or 0 where |a| < eps (as OpenSim's
    WrapMath::NormalizeOrZero)."""
    n = norm(a)
    tiny = n.value < _NORMALIZE_EPS
    inv = 1.0 / Dual(np.where(tiny, 1.0, n.value), n.grad)
    unit = a * Dual(inv.value[..., None], inv.grad[..., None])
    return where(tiny[..., None], 0.0, unit)
