"""Coordinate trajectories prepared as OpenSim 4.6's InverseDynamicsTool does.

Written from a reading of opensim-core (``InverseDynamicsTool::run``,
``Storage::pad``/``lowpassIIR``/``resample``, ``Signal::Pad``/``LowpassIIR``,
``GCVSpline``) and Simbody (``SplineFitter::fitFromErrorVariance``,
``gcvspl``/``splder``). The steps, in OpenSim's order:

1. **Pad** (only when filtering): ``n // 2`` samples are added at each end by
   point reflection about the end sample, ``x[-k] = 2 x[0] - x[k]`` and
   ``x[n-1+k] = 2 x[n-1] - x[n-1-k]`` (k = 1 .. n//2), which keeps the value
   and the slope at the ends. The time column is padded by the same rule, so
   the padded times run from ``2 t[0] - t[n//2]`` to ``2 t[-1] - t[-1-n//2]``.
2. **Resample if the sampling is not uniform**: ``Storage::lowpassIIR``
   takes ``dt = min(diff(t))``; when the mean interval exceeds it by more
   than machine epsilon (always the case for times printed with 8 decimals,
   e.g. 60 Hz data) the padded columns are replaced by a natural quintic
   spline through them sampled at ``t[0], t[0] + dt, t[0] + 2 dt, ...``
   (times accumulated by repeated addition, last sample ``<=`` the last
   time). This shifts the sample times slightly (by -5e-7 s at t = 0 for
   the 60 Hz example), and those shifted times are the frames at which
   OpenSim reports inverse dynamics (see :meth:`CoordinateSplines.frame_times`).
3. **Low-pass** with a third-order Butterworth IIR filter (bilinear
   transform with pre-warping, ``wa = tan(pi fc dt)``), run forward then
   backward (zero phase, sixth order in effect). Each pass starts by copying
   the first three samples unfiltered; that end transient is why step 1
   pads. A cutoff at or above half the sampling rate is lowered to 0.49 of
   the sampling rate, with a warning.
4. **Degrees to radians** for the rotational coordinates when the file is
   in degrees (after filtering, as OpenSim does).
5. **Spline**: ``GCVSplineSet(5, storage)`` fits each column with
   Woltring's GCVSPL in the "known error variance" mode with variance 0.
   The smoothing parameter then falls to its lower bound (1e-15 relative),
   so the fit is, to round-off, the *interpolating natural quintic spline*:
   third and fourth derivatives zero at both end knots, and outside the
   knots the natural extension (a polynomial of degree 2). q, qdot and
   qddot are its value and first two derivatives.

With a cutoff of ``None`` or below zero (OpenSim: ``< 0`` disables the
filter) steps 1 to 3 are skipped and the spline goes through the samples as
they are.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np
from mrsolve.models.exceptions import OptionError

from .storage import Table

__all__ = [
    "cutoff_frequency",
    "frames_needed",
    "DEG_TO_RAD",
    "NaturalSpline",
    "CoordinateSplines",
    "pad",
    "lowpass_iir",
    "resample",
    "lowpass_storage",
    "degrees_to_radians",
    "prepare_coordinates",
    "prepare_table",
    "coordinate_trajectories",
]

#: SimTK_DEGREE_TO_RADIAN rounded to double [rad/deg].
DEG_TO_RAD = 1.7453292519943295e-2
#: SimTK::Eps: the threshold on (mean - min) sample interval above which
#: OpenSim resamples before filtering [s].
_UNIFORM_EPS = float(np.finfo(float).eps)
#: Storage::MAX_RESAMPLE_SIZE: resampling never makes more samples than this.
_MAX_RESAMPLE_SIZE = 100_000
#: GCVSplineSet(5, ...) in InverseDynamicsTool and in Storage::lowpassIIR.
COORDINATE_SPLINE_DEGREE = 5


class NaturalSpline:
    """Interpolating natural spline of odd degree ``2m - 1`` through
    ``(x[i], y[i, :])``, as OpenSim's ``GCVSpline`` with error variance 0.

    Natural means derivatives ``m .. 2m-2`` vanish at both end knots (degree
    5: third and fourth; degree 3: second), and outside ``[x[0], x[-1]]``
    the spline continues as the degree ``m - 1`` polynomial that matches
    the end (what Simbody's ``splder`` evaluates there).

    Args:
        x: Knots, strictly increasing, shape ``(n,)`` with ``n >= 2m``.
        y: Values, shape ``(n,)`` or ``(n, k)``.
        degree: 1, 3, 5 or 7.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray, degree: int = 5):
        if degree not in (1, 3, 5, 7):
            raise ValueError(f"spline degree {degree}; expected 1, 3, 5 or 7")
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        m = (degree + 1) // 2
        if x.ndim != 1 or y.shape[0] != x.size:
            raise ValueError(f"{x.size} knots but values of shape {y.shape}")
        if x.size < 2 * m:
            raise ValueError(
                f"a degree-{degree} spline needs at least {2 * m} samples, got {x.size}"
            )
        if not np.all(np.diff(x) > 0):
            raise ValueError("spline knots must strictly increase")
        zeros = np.zeros(y.shape[1:])
        ends = [(d, zeros) for d in range(m, 2 * m - 1)]
        bc = (ends, ends) if ends else None
        self.degree = degree
        self.x = x
        self._m = m
        # Fitting needs SciPy's interpolation (slow to import); a solve
        # whose geometry is cached never fits.
        from scipy.interpolate import make_interp_spline

        self._b = make_interp_spline(x, y, k=degree, bc_type=bc, axis=0)
        # Derivatives 0 .. m-1 at the ends, for the natural extension.
        self._ends = [
            [self._b(x[0], nu=j) for j in range(m)],
            [self._b(x[-1], nu=j) for j in range(m)],
        ]

    def __call__(self, t: float | np.ndarray, nu: int = 0) -> np.ndarray:
        """The ``nu``-th derivative at ``t``; shape ``t.shape + y.shape[1:]``."""
        if nu < 0:
            raise ValueError("derivative order must be >= 0")
        t = np.asarray(t, dtype=float)
        flat = t.reshape(-1)
        tail = self._ends[0][0].shape
        if nu <= self.degree:
            out = np.array(self._b(flat, nu=nu), dtype=float).reshape(flat.shape + tail)
        else:
            out = np.zeros(flat.shape + tail)
        for ends, knot, outside in (
            (self._ends[0], self.x[0], flat < self.x[0]),
            (self._ends[1], self.x[-1], flat > self.x[-1]),
        ):
            if not outside.any():
                continue
            h = (flat[outside] - knot).reshape((-1,) + (1,) * len(tail))
            ext = np.zeros(h.shape[:1] + tail)
            for j in range(nu, self._m):
                ext = ext + ends[j] * h ** (j - nu) / math.factorial(j - nu)
            out[outside] = ext
        return out.reshape(t.shape + tail)


def _pad_once(x: np.ndarray, n_pad: int) -> np.ndarray:
    size = x.shape[0]
    head = 2.0 * x[0] - x[np.arange(n_pad, 0, -1)]
    tail = 2.0 * x[-1] - x[np.arange(size - 2, size - 2 - n_pad, -1)]
    return np.concatenate([head, x, tail], axis=0)


def _pad_array(x: np.ndarray, n_pad: int) -> np.ndarray:
    size = x.shape[0]
    if n_pad <= 0:
        return x
    if n_pad < size:
        return _pad_once(x, n_pad)
    # A pad longer than the signal is built by repeated reflection
    # (Signal::Pad), each step at most size - 1 long.
    new_size = size + 2 * n_pad
    step = size - 1
    while size < new_size:
        x = _pad_once(x, step)
        size = x.shape[0]
        step = min((new_size - size) // 2, size - 1)
    return x


def pad(times: np.ndarray, values: np.ndarray, n_pad: int) -> tuple[np.ndarray, np.ndarray]:
    """Storage::pad: add ``n_pad`` samples at each end by point reflection.

    Args:
        times: Sample times, shape ``(n,)`` [s].
        values: Samples, shape ``(n,)`` or ``(n, m)``.
        n_pad: Samples to add at each end (OpenSim's ID uses ``n // 2``).

    Returns:
        ``(times, values)`` with ``n + 2 n_pad`` samples; times padded by the
        same reflection rule [s].
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if n_pad < 0:
        raise ValueError(f"pad size {n_pad} is negative")
    if n_pad > 0 and times.size < 2:
        raise ValueError("padding needs at least 2 samples")
    return _pad_array(times, n_pad), _pad_array(values, n_pad)


def lowpass_iir(values: np.ndarray, dt: float, cutoff_hz: float) -> np.ndarray:
    """Signal::LowpassIIR: third-order Butterworth, forward then backward.

    Args:
        values: Uniformly sampled signal(s), shape ``(n,)`` or ``(n, m)``,
            ``n >= 4``.
        dt: Sample interval [s].
        cutoff_hz: Cutoff frequency [Hz] (> 0); at or above half the
            sampling rate it is lowered to 0.49 of the sampling rate.

    Returns:
        The filtered signal, same shape. Each pass copies its first three
        input samples to the output unfiltered, as OpenSim does.
    """
    x = np.asarray(values, dtype=float)
    n = x.shape[0]
    if not dt > 0:
        raise ValueError(f"sample interval {dt} s must be > 0")
    if n < 4:
        raise ValueError(f"too few samples to filter: {n} (need at least 4)")
    if not cutoff_hz > 0:
        raise ValueError(f"cutoff {cutoff_hz} Hz must be > 0")
    fs = 1.0 / dt
    if cutoff_hz >= 0.5 * fs:
        warnings.warn(
            f"cutoff {cutoff_hz} Hz is not below half the sampling rate {fs} Hz; "
            f"using 0.49 of it ({0.49 * fs} Hz) as OpenSim does",
            stacklevel=2,
        )
        cutoff_hz = 0.49 * fs
    wa = math.tan(2.0 * math.pi * cutoff_hz * dt / 2.0)
    wa2 = wa * wa
    wa3 = wa * wa * wa
    denom = (wa + 1.0) * (wa * wa + wa + 1.0)
    a = (wa3 / denom, 3.0 * wa3 / denom, 3.0 * wa3 / denom, wa3 / denom)
    b1 = (3.0 * wa3 + 2.0 * wa2 - 2.0 * wa - 3.0) / denom
    b2 = (3.0 * wa3 - 2.0 * wa2 - 2.0 * wa + 3.0) / denom
    b3 = (wa - 1.0) * (wa2 - wa + 1.0) / denom

    def one_pass(s: np.ndarray) -> np.ndarray:
        f = s.copy()
        for i in range(3, n):
            f[i] = (
                a[0] * s[i]
                + a[1] * s[i - 1]
                + a[2] * s[i - 2]
                + a[3] * s[i - 3]
                - b1 * f[i - 1]
                - b2 * f[i - 2]
                - b3 * f[i - 3]
            )
        return f

    return one_pass(one_pass(x)[::-1])[::-1].copy()


def resample(
    times: np.ndarray, values: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Storage::resample: natural quintic spline sampled every ``dt``.

    The new times are ``t[0], t[0] + dt, ...`` accumulated by addition while
    ``<= t[-1]``; ``dt`` is raised if it would make more than 100000 samples.

    Returns:
        ``(times [s], values, dt [s])``.
    """
    times = np.asarray(times, dtype=float)
    first, last = float(times[0]), float(times[-1])
    if (last - first) / dt > _MAX_RESAMPLE_SIZE:
        dt = (last - first) / _MAX_RESAMPLE_SIZE
    spline = NaturalSpline(times, values, COORDINATE_SPLINE_DEGREE)
    grid = []
    x = first
    while x <= last:
        grid.append(x)
        x += dt
    new_times = np.array(grid)
    return new_times, spline(new_times), dt


def lowpass_storage(
    times: np.ndarray, values: np.ndarray, cutoff_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """Storage::lowpassIIR: resample when not uniform, then :func:`lowpass_iir`.

    Returns:
        ``(times [s], filtered values)``; the times differ from the input
        when resampling happened.
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if times.size < 2:
        raise ValueError("too few samples to filter")
    dt_min = float(np.min(np.diff(times)))
    dt_mean = (times[-1] - times[0]) / (times.size - 1)
    if dt_min < _UNIFORM_EPS:
        raise ValueError("sample times are not increasing; cannot resample")
    if dt_mean - dt_min > _UNIFORM_EPS:
        times, values, dt_min = resample(times, values, dt_min)
    return times, lowpass_iir(values, dt_min, cutoff_hz)


def _rotational_mask(labels: Sequence[str], rotational_labels: Collection[str]) -> np.ndarray:
    rot = set(rotational_labels)
    return np.array([lab in rot for lab in labels], dtype=bool)


def degrees_to_radians(
    values: np.ndarray, labels: Sequence[str], rotational_labels: Collection[str]
) -> np.ndarray:
    """Columns named in ``rotational_labels`` times pi/180 (others as they are).

    Args:
        values: Shape ``(n, m)``, rotational columns in [deg].
        labels: The ``m`` column labels.
        rotational_labels: Labels of rotational coordinates (labels not in
            ``labels`` are ignored).

    Returns:
        A new array, rotational columns in [rad].
    """
    out = np.array(values, dtype=float)
    mask = _rotational_mask(labels, rotational_labels)
    if out.shape[-1] != mask.size:
        raise ValueError(f"{mask.size} labels for {out.shape[-1]} columns")
    out[:, mask] *= DEG_TO_RAD
    return out


@dataclass(frozen=True, eq=False)
class CoordinateSplines:
    """Coordinates after OpenSim's ID preparation, as splines.

    Attributes:
        times: Times of the prepared samples [s]: the padded (and, when
            OpenSim resamples, resampled) grid, or the input times when not
            filtered. OpenSim's ID reports its results at these times.
        values: The prepared samples, shape ``(len(times), m)``; rotational
            coordinates in [rad] when converted, else in the input's units.
        labels: Column labels (may be empty when built from bare arrays).
        cutoff_hz: The low-pass cutoff used [Hz], or ``None``.
        spline: The natural quintic spline through ``(times, values)``.
    """

    times: np.ndarray
    values: np.ndarray
    labels: tuple[str, ...]
    cutoff_hz: float | None
    spline: NaturalSpline

    def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Value (0), first (1) or second (2) time derivative at ``t`` [s];
        shape ``(len(t), m)``, in [unit], [unit/s], [unit/s^2]."""
        return self.spline(np.asarray(t, dtype=float), nu=derivative)

    def frame_times(self, t0: float, t1: float) -> np.ndarray:
        """The times at which OpenSim's InverseDynamicsTool, given the time
        range ``[t0, t1]`` [s], reports results: the grid samples from the
        last one at or before ``max(t0, times[0])`` to the last one at or
        before ``min(t1, times[-1])`` (``Storage::findIndex``)."""
        start = max(t0, float(self.times[0]))
        final = min(t1, float(self.times[-1]))
        i0 = max(int(np.searchsorted(self.times, start, side="right")) - 1, 0)
        i1 = max(int(np.searchsorted(self.times, final, side="right")) - 1, 0)
        return self.times[i0 : i1 + 1].copy()


def cutoff_frequency(cutoff_hz: float | None) -> float | None:
    """The one rule for a low-pass cutoff [Hz]: ``None`` or a negative value
    means no filter (OpenSim: below zero disables it) and gives None; a
    positive value is the cutoff; 0 and NaN are refused (OptionError)."""
    if cutoff_hz is None:
        return None
    value = float(cutoff_hz)
    if math.isnan(value) or value == 0:
        raise OptionError(
            "cutoff",
            cutoff_hz,
            "a cutoff > 0 Hz, or a negative value (or None) for no filter; 0 Hz would "
            "flatten the motion",
        )
    return value if value > 0 else None


def frames_needed(cutoff_hz: float | None) -> int:
    """The fewest samples :func:`prepare_coordinates` takes: the quintic
    spline needs 6 knots; with a cutoff the pad of ``n // 2`` at each end
    makes them, from 4 samples on (padded to 8)."""
    knots = COORDINATE_SPLINE_DEGREE + 1
    if cutoff_frequency(cutoff_hz) is None:
        return knots
    return next(n for n in range(2, knots + 1) if n + 2 * (n // 2) >= knots)


def prepare_coordinates(
    times: np.ndarray,
    values: np.ndarray,
    cutoff_hz: float | None,
    *,
    labels: Sequence[str] = (),
    rotational_labels: Collection[str] = (),
    in_degrees: bool = False,
) -> CoordinateSplines:
    """Pad, low-pass, convert and spline coordinates as OpenSim's ID does.

    Args:
        times: Sample times, strictly increasing, shape ``(n,)`` [s].
        values: Coordinates, shape ``(n, m)`` ([rad] or [deg], [m]).
        cutoff_hz: Low-pass cutoff [Hz]; ``None`` or negative: no filter.
        labels: Column labels, needed to find ``rotational_labels``.
        rotational_labels: Rotational coordinates, converted from [deg] to
            [rad] when ``in_degrees``.
        in_degrees: Whether the rotational columns of ``values`` are in [deg].

    Returns:
        The :class:`CoordinateSplines`.
    """
    # Copies: the arrays are made read-only below and must not be the caller's.
    t = np.array(times, dtype=float).reshape(-1)
    y = np.array(values, dtype=float)
    if y.ndim == 1:
        y = y.reshape(-1, 1)
    if y.shape[0] != t.size:
        raise ValueError(f"{t.size} times but values of shape {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("times and values must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("times must strictly increase")
    labels = tuple(labels)
    if in_degrees and rotational_labels and len(labels) != y.shape[1]:
        raise ValueError(
            f"{len(labels)} labels for {y.shape[1]} columns; labels are needed to convert "
            "the rotational columns to radians"
        )
    cutoff = cutoff_frequency(cutoff_hz)
    if cutoff is not None:
        t, y = pad(t, y, t.size // 2)
        t, y = lowpass_storage(t, y, cutoff)
    if in_degrees and rotational_labels:
        y = degrees_to_radians(y, labels, rotational_labels)
    spline = NaturalSpline(t, y, COORDINATE_SPLINE_DEGREE)
    t.setflags(write=False)
    y.setflags(write=False)
    return CoordinateSplines(t, y, labels, cutoff, spline)


def prepare_table(
    table: Table, cutoff_hz: float | None, rotational_labels: Collection[str] = ()
) -> CoordinateSplines:
    """:func:`prepare_coordinates` for a :class:`Table` (e.g. an IK ``.mot``);
    the table's ``in_degrees`` flag says whether to convert."""
    return prepare_coordinates(
        table.times,
        table.data,
        cutoff_hz,
        labels=table.labels,
        rotational_labels=rotational_labels,
        in_degrees=table.in_degrees,
    )


def coordinate_trajectories(
    times: np.ndarray,
    values: np.ndarray,
    cutoff_hz: float | None,
    eval_times: np.ndarray,
    *,
    labels: Sequence[str] = (),
    rotational_labels: Collection[str] = (),
    in_degrees: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, qdot, qddot at ``eval_times`` after OpenSim's ID preparation.

    Args:
        times: Sample times, shape ``(n,)`` [s].
        values: Coordinates, shape ``(n, m)``.
        cutoff_hz: Low-pass cutoff [Hz]; ``None`` or negative: no filter.
        eval_times: Where to evaluate, shape ``(k,)`` [s]. To reproduce
            OpenSim's ID frames use
            ``prepare_coordinates(...).frame_times(t0, t1)``.
        labels, rotational_labels, in_degrees: See :func:`prepare_coordinates`.

    Returns:
        ``(q, qd, qdd)``, each ``(k, m)``: [rad] or [m], per [s], per [s^2].
    """
    splines = prepare_coordinates(
        times,
        values,
        cutoff_hz,
        labels=labels,
        rotational_labels=rotational_labels,
        in_degrees=in_degrees,
    )
    te = np.asarray(eval_times, dtype=float)
    return splines.evaluate(te, 0), splines.evaluate(te, 1), splines.evaluate(te, 2)
