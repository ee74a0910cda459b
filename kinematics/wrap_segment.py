"""How one straight path segment wraps over one wrap surface: the interface
every wrap type implements.

Each wrap type has a single-segment function with the signature
``wrap_<type>(obj, p, s, method) -> SegmentWrap``, ``obj`` the wrap object
(:class:`~mrsolve.models.model.WrapCylinder`, ...), ``p`` and ``s`` the
segment's ends (3,) in the wrap object's frame [m], and ``method`` the
PathWrap's ``hybrid``, ``midpoint`` or ``axial``. They transcribe OpenSim
4.6's ``WrapObject::wrapLine`` of that type:

- :func:`~mrsolve.kinematics.wrap_cylinder.wrap_cylinder`,
- :func:`~mrsolve.kinematics.wrap_sphere.wrap_sphere`,
- ``wrap_ellipsoid`` in ``kinematics/wrap_ellipsoid.py`` and ``wrap_torus``
  in ``kinematics/wrap_torus.py``.

A function may take a keyword ``several_wraps: bool = False`` (whether the
path has more than one PathWrap, which changes OpenSim's cylinder, also
inside the torus); the callers pass it to those that do.

:func:`wrap_segment` dispatches on the wrap object's type. The path-level
procedure (which segment of a path wraps, several wraps in turn) is in
:mod:`mrsolve.kinematics.path_wrapping`; it calls the single-segment
function once per distinct segment and frame, and takes the segment
gradients for the derivatives (its tangent points then move with the wrap
body). The cylinder and sphere also have a vectorized form on many rows at
once, :class:`WrapRows`, safe for complex steps (so the path's derivatives
follow the tangent points through several wraps);
:func:`segment_wrap_from_rows` turns such a form into the single-segment
function with exact gradients.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from mrsolve.models.model import WrapCylinder, WrapEllipsoid, WrapObject, WrapSphere, WrapTorus

from .wrap_math import COMPLEX_STEP, norm, rotate

__all__ = [
    "DRAW_STEP",
    "SegmentWrap",
    "Status",
    "STATUS_CODES",
    "STATUS_NAMES",
    "WrapRows",
    "segment_caller",
    "segment_function",
    "segment_wrap_from_rows",
    "wrap_segment",
]

# OpenSim's WrapObject::WrapAction, in its order (noWrap, insideRadius,
# wrapped, mandatoryWrap).
Status = Literal["no_wrap", "wrapped", "mandatory", "inside"]
STATUS_CODES: dict[str, int] = {"no_wrap": 0, "inside": 1, "wrapped": 2, "mandatory": 3}
STATUS_NAMES: tuple[Status, ...] = ("no_wrap", "inside", "wrapped", "mandatory")
# Spacing of the surface points drawn along a wrap [m] (OpenSim's 2 mm).
DRAW_STEP = 0.002


@dataclass(frozen=True, eq=False)
class SegmentWrap:
    """How one straight path segment p->s wraps over one wrap surface,
    everything in the WRAP OBJECT's frame [m].

    Attributes:
        status: OpenSim's code: ``no_wrap`` (the segment does not wrap),
            ``inside`` (p or s lies inside the surface: no wrap),
            ``wrapped`` (a wrap, though another segment of the path may wrap
            with less added length) or ``mandatory`` (the segment crosses the
            surface: this segment must wrap).
        r1: (3,) first tangent point (the path leaves p, touches the surface
            at r1).
        r2: (3,) second tangent point (leaves the surface at r2 towards s).
        length: Length on the surface from r1 to r2 [m] (OpenSim's
            ``wrap_path_length``).
        surface_points: (k, 3) points along the surface path r1..r2, for
            drawing.
        dlength_dp: (3,) d(|p - r1| + length + |r2 - s|)/dp [-].
        dlength_ds: (3,) the same w.r.t. s [-].

    Without a wrap (``no_wrap``, ``inside``) r1, r2 and the gradients are
    NaN, length is 0 and surface_points is empty.
    """

    status: Status
    r1: np.ndarray
    r2: np.ndarray
    length: float
    surface_points: np.ndarray
    dlength_dp: np.ndarray
    dlength_ds: np.ndarray

    @property
    def wraps(self) -> bool:
        return self.status in ("wrapped", "mandatory")

    @staticmethod
    def unwrapped(status: Status) -> SegmentWrap:
        """The result for a segment that does not wrap."""
        nan = np.full(3, np.nan)
        return SegmentWrap(status, nan, nan, 0.0, np.zeros((0, 3)), nan, nan)


@dataclass(frozen=True, eq=False)
class WrapRows:
    """Many segments wrapped at once: the batch form of :class:`SegmentWrap`,
    in which the vectorized wrap algorithms answer (arrays may be complex, see
    :mod:`~mrsolve.kinematics.wrap_math`).

    Attributes:
        status: (n,) :data:`STATUS_CODES`.
        r1, r2: (n, 3) tangent points, wrap frame [m] (NaN without a wrap).
        length: (n,) length on the surface [m] (0 without a wrap).
        screw_axis, screw_angle, screw_shift: the surface path as a screw
            about an axis through the wrap frame's origin: r(t) =
            Rot(axis, t angle) r1 + t shift, t in [0, 1] ((n, 3), (n,) [rad],
            (n, 3) [m]); None where the type gives `points` instead.
        points: Per row, (k, 3) surface points [m], or None.
    """

    status: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    length: np.ndarray
    screw_axis: np.ndarray | None = None
    screw_angle: np.ndarray | None = None
    screw_shift: np.ndarray | None = None
    points: tuple[np.ndarray, ...] | None = None

    def surface_points(self, i: int) -> np.ndarray:
        """(k, 3) points from r1 to r2 of row `i`, about DRAW_STEP apart [m]."""
        if self.status[i] < STATUS_CODES["wrapped"]:
            return np.zeros((0, 3))
        if self.points is not None:
            return self.points[i]
        steps = max(int(abs(float(np.real(self.length[i]))) / DRAW_STEP), 1)
        t = np.linspace(0.0, 1.0, steps + 1)
        r1 = np.real(self.r1[i])
        axis = np.broadcast_to(np.real(self.screw_axis[i]), (t.size, 3))
        turned = rotate(np.broadcast_to(r1, (t.size, 3)), axis, t * np.real(self.screw_angle[i]))
        return turned + t[:, None] * np.real(self.screw_shift[i])


def segment_wrap_from_rows(rows: Callable[[np.ndarray, np.ndarray], WrapRows], p, s) -> SegmentWrap:
    """A :class:`SegmentWrap` from a vectorized, complex-step safe wrap
    algorithm `rows(p_rows, s_rows)`: the segment itself and its six
    complex-step perturbations in one call, so the gradients are exact."""
    p, s = np.asarray(p, dtype=float), np.asarray(s, dtype=float)
    step = 1j * COMPLEX_STEP * np.eye(3)
    zero = np.zeros((3, 3))
    p_rows = np.concatenate([p[None], p + step, p + zero]).astype(complex)
    s_rows = np.concatenate([s[None], s + zero, s + step]).astype(complex)
    out = rows(p_rows, s_rows)
    status = STATUS_NAMES[int(out.status[0])]
    if status not in ("wrapped", "mandatory"):
        return SegmentWrap.unwrapped(status)
    total = norm(p_rows - out.r1) + out.length + norm(out.r2 - s_rows)
    grad = np.imag(total[1:]) / COMPLEX_STEP
    return SegmentWrap(
        status,
        np.real(out.r1[0]),
        np.real(out.r2[0]),
        float(np.real(out.length[0])),
        out.surface_points(0),
        grad[:3],
        grad[3:],
    )


SegmentFunction = Callable[..., SegmentWrap]

# Wrap type -> (module, function); the modules are imported on first use.
_FUNCTIONS: dict[type, tuple[str, str]] = {
    WrapCylinder: ("mrsolve.kinematics.wrap_cylinder", "wrap_cylinder"),
    WrapSphere: ("mrsolve.kinematics.wrap_sphere", "wrap_sphere"),
    WrapEllipsoid: ("mrsolve.kinematics.wrap_ellipsoid", "wrap_ellipsoid"),
    WrapTorus: ("mrsolve.kinematics.wrap_torus", "wrap_torus"),
}


def segment_function(obj: WrapObject, source: str = "") -> SegmentFunction:
    """The single-segment function of `obj`'s type (`source`, the model file,
    is kept for the callers' messages)."""
    module_name, name = _FUNCTIONS[type(obj)]
    return getattr(importlib.import_module(module_name), name)


def wrap_segment(
    obj: WrapObject, p, s, method: str = "hybrid", *, several_wraps: bool = False
) -> SegmentWrap:
    """Wrap the segment p->s (wrap frame [m]) over `obj`, whatever its type.

    Args:
        obj: The wrap object.
        p, s: (3,) the segment's ends in the wrap frame [m].
        method: The PathWrap's method (``hybrid``, ``midpoint``, ``axial``).
        several_wraps: Whether the path has more than one PathWrap. OpenSim's
            cylinder (also inside the torus) then refines its tangent points;
            passed to the functions that take it.
    """
    call = segment_caller(obj, method, several_wraps)
    return call(np.asarray(p, dtype=float), np.asarray(s, dtype=float))


def segment_caller(
    obj: WrapObject, method: str, several_wraps: bool, source: str = ""
) -> Callable[[np.ndarray, np.ndarray], SegmentWrap]:
    """``f(p, s) -> SegmentWrap`` for `obj` with the PathWrap's `method`,
    passing `several_wraps` to the functions that take it (see
    :func:`segment_function` for `source`)."""
    fn = segment_function(obj, source)
    if "several_wraps" in inspect.signature(fn).parameters:
        return lambda p, s: fn(obj, p, s, method, several_wraps=several_wraps)
    return lambda p, s: fn(obj, p, s, method)
