"""The transcriptions of :mod:`mrsolve.ocp.transcription` on problems whose
solutions are known exactly.

The defect and quadrature machinery of :class:`LegendreGaussRadau` and
:class:`Trapezoidal` is evaluated on CasADi ``DM`` values (and, to solve the
collocation equations, on ``SX`` symbols), with no muscle in sight:

- grids: the LGR states sit at the mesh points and the Radau points of each
  interval, its controls at the Radau points only; trapezoidal puts both at
  the mesh points;
- exactness: LGR of degree d differentiates polynomials of degree <= d and
  integrates those of degree <= 2d - 2 exactly (the d-point Radau rule),
  the trapezoidal rule degree <= 2 in its defect and <= 1 in its
  quadrature;
- convergence: as the number of intervals doubles, the errors shrink at the
  order theory predicts, and the observed order must lie in a stated band:

  ======================================  ===========  ======================
  quantity                                trapezoidal  LGR of degree d
  ======================================  ===========  ======================
  defect on the exact x = sin t, per s    2            d
  global error of xdot = -x, mesh points  2            2d - 1 (superconvergent)
  global error of xdot = -x, all states   2            min(d + 1, 2d - 1)
  quadrature of exp(-t)                   2            2d - 1
  ======================================  ===========  ======================

  The defect on the exact trajectory is the local truncation error; it is
  reported per unit time (the trapezoidal defect is in integrated form,
  x_{k+1} - x_k - h/2 (f_k + f_{k+1}), so it is divided by h; the LGR defect
  is already the residual of the differential equation).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from mrsolve.models.exceptions import OptionError
from mrsolve.ocp.transcription import LegendreGaussRadau, Trapezoidal, make

#: Time horizon of the test problems [s] (long enough for exp(-t) and sin t
#: to bend, short enough that the coarsest meshes are already asymptotic).
T0, T1 = 0.0, 2.0

#: Exactness is tested to round-off: the values are O(1) and a few hundred
#: terms are summed, so 1e-12 leaves three orders of magnitude of margin.
EXACT_TOL = 1e-12

#: Half-width of the band around the theoretical order. Observed orders come
#: from the last doubling of the meshes below, where the leading error term
#: dominates; the slowest approach seen is LGR-3 at the interior states
#: (3.94 for an expected 4), the rest are within 0.05 of theory.
ORDER_BAND = 0.2

#: Meshes per transcription: fine enough to be asymptotic, coarse enough that
#: the finest errors (1e-11 for LGR-3 at the mesh points) stay far above
#: round-off.
MESHES = {
    "trapezoidal": (8, 16, 32, 64),
    1: (32, 64, 128, 256),
    2: (8, 16, 32, 64),
    3: (4, 8, 16, 32),
}


def _transcription(kind, intervals: int):
    return make("trapezoidal", intervals) if kind == "trapezoidal" else make("lgr", intervals, kind)


def _step(tr) -> float:
    return (T1 - T0) / tr.intervals


def _defect_residual(tr) -> float:
    """Largest defect per unit time [1/s] on the exact x = sin t, xdot = cos t."""
    ts, tc = tr.state_times(T0, T1), tr.control_times(T0, T1)
    d = np.asarray(tr.defects(ca.DM(np.sin(ts)[None, :]), ca.DM(np.cos(tc)[None, :]), _step(tr)))
    if isinstance(tr, Trapezoidal):
        d = d / _step(tr)  # integrated form -> per unit time
    return float(np.abs(d).max())


def _collocation_solution(tr) -> tuple[np.ndarray, np.ndarray]:
    """The transcription's solution of xdot = -x, x(0) = 1, on its state grid
    (the defects are affine in the free states, so one linear solve), and
    the state times."""
    ts = tr.state_times(T0, T1)
    w = ca.SX.sym("w", ts.size - 1)
    x = ca.horzcat(ca.SX(1.0), w.T)
    g = ca.vec(tr.defects(x, -x[:, tr.control_state_index()], _step(tr)))
    a, b = ca.Function("affine", [w], [ca.jacobian(g, w), g])(np.zeros(ts.size - 1))
    free = np.linalg.solve(np.asarray(a), -np.asarray(b).ravel())
    return np.r_[1.0, free], ts


def _global_error_mesh(tr) -> float:
    x, ts = _collocation_solution(tr)
    mi = tr.mesh_state_index()
    return float(np.abs(x[mi] - np.exp(-ts[mi])).max())


def _global_error_states(tr) -> float:
    x, ts = _collocation_solution(tr)
    return float(np.abs(x - np.exp(-ts)).max())


def _quadrature_error(tr) -> float:
    tc = tr.control_times(T0, T1)
    q = float(tr.quadrature(ca.DM(np.exp(-tc)[None, :]), _step(tr)))
    return abs(q - (np.exp(-T0) - np.exp(-T1)))


def _observed_order(kind, error) -> tuple[float, list[float]]:
    errors = [error(_transcription(kind, n)) for n in MESHES[kind]]
    return float(np.log2(errors[-2] / errors[-1])), errors


def _expected(kind, quantity: str) -> float:
    if kind == "trapezoidal":
        return 2.0
    d = kind
    return {
        "defect": d,
        "mesh": 2 * d - 1,
        "states": min(d + 1, 2 * d - 1),
        "quadrature": 2 * d - 1,
    }[quantity]


KINDS = ("trapezoidal", 1, 2, 3)
QUANTITIES = {
    "defect": _defect_residual,
    "mesh": _global_error_mesh,
    "states": _global_error_states,
    "quadrature": _quadrature_error,
}


# ---- grids ---------------------------------------------------------------------


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_lgr_grids(degree):
    n = 5
    tr = make("lgr", n, degree)
    assert isinstance(tr, LegendreGaussRadau) and tr.name == "lgr"
    ts = tr.state_times(T0, T1)
    assert ts.size == n * degree + 1
    assert np.all(np.diff(ts) > 0)
    np.testing.assert_allclose(ts[tr.mesh_state_index()], np.linspace(T0, T1, n + 1), atol=1e-14)
    # Controls at the Radau points: every state but the initial one, the
    # last Radau point of each interval being the next mesh point.
    tc = tr.control_times(T0, T1)
    np.testing.assert_array_equal(tr.control_state_index(), np.arange(1, n * degree + 1))
    assert tc[0] > T0 and tc[-1] == pytest.approx(T1)
    radau = np.asarray(ca.collocation_points(degree, "radau"))
    np.testing.assert_allclose(tc[:degree], T0 + _step(tr) * radau, atol=1e-14)


def test_trapezoidal_grids():
    n = 7
    tr = make("trapezoidal", n)
    assert isinstance(tr, Trapezoidal) and tr.name == "trapezoidal"
    ts = tr.state_times(T0, T1)
    np.testing.assert_allclose(ts, np.linspace(T0, T1, n + 1))
    np.testing.assert_allclose(tr.control_times(T0, T1), ts)
    np.testing.assert_array_equal(tr.mesh_state_index(), np.arange(n + 1))


def test_make_rejects_bad_arguments():
    with pytest.raises(OptionError, match="transcription"):
        make("euler", 10)
    with pytest.raises(OptionError, match="intervals"):
        make("lgr", 0)
    with pytest.raises(OptionError, match="degree"):
        make("lgr", 10, 0)
    with pytest.raises(OptionError, match="degree"):
        make("lgr", 10, 10)
    assert make("LGR", 3).degree == 3  # case-insensitive, the paper's degree by default


# ---- exactness on polynomials ------------------------------------------------------


def _poly_defects(tr, power: int) -> float:
    ts, tc = tr.state_times(T0, T1), tr.control_times(T0, T1)
    x = ca.DM((ts**power)[None, :])
    xdot = ca.DM((power * tc ** max(power - 1, 0))[None, :])
    return float(np.abs(np.asarray(tr.defects(x, xdot, _step(tr)))).max())


def _poly_quadrature(tr, power: int) -> float:
    tc = tr.control_times(T0, T1)
    q = float(tr.quadrature(ca.DM((tc**power)[None, :]), _step(tr)))
    return abs(q - (T1 ** (power + 1) - T0 ** (power + 1)) / (power + 1))


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_lgr_exact_for_low_degree_polynomials(degree):
    tr = make("lgr", 3, degree)
    for power in range(degree + 1):
        assert _poly_defects(tr, power) < EXACT_TOL, power
    assert _poly_defects(tr, degree + 1) > 1e-6
    # Radau quadrature with d points is exact up to degree 2d - 2 on each interval.
    for power in range(2 * degree - 1):
        assert _poly_quadrature(tr, power) < EXACT_TOL, power
    assert _poly_quadrature(tr, 2 * degree - 1) > 1e-6


def test_trapezoidal_exact_for_low_degree_polynomials():
    tr = make("trapezoidal", 4)
    for power in range(3):
        assert _poly_defects(tr, power) < EXACT_TOL, power
    assert _poly_defects(tr, 3) > 1e-6
    for power in range(2):
        assert _poly_quadrature(tr, power) < EXACT_TOL, power
    assert _poly_quadrature(tr, 2) > 1e-6


def test_defects_vectorised_over_states():
    """Several state rows are handled at once, each as if alone."""
    tr = make("lgr", 4, 3)
    ts, tc = tr.state_times(T0, T1), tr.control_times(T0, T1)
    x = np.vstack([np.sin(ts), np.exp(-ts)])
    xdot = np.vstack([np.cos(tc), -np.exp(-tc)])
    both = np.asarray(tr.defects(ca.DM(x), ca.DM(xdot), _step(tr)))
    for row in range(2):
        one = np.asarray(tr.defects(ca.DM(x[row : row + 1]), ca.DM(xdot[row : row + 1]), _step(tr)))
        np.testing.assert_allclose(both[row::2], one, rtol=0, atol=EXACT_TOL)


# ---- convergence orders -------------------------------------------------------------


@pytest.mark.parametrize("quantity", list(QUANTITIES))
@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k if isinstance(k, str) else f"lgr{k}")
def test_convergence_order(kind, quantity, record_property):
    order, errors = _observed_order(kind, QUANTITIES[quantity])
    expected = _expected(kind, quantity)
    record_property("observed_order", order)
    record_property("errors", errors)
    assert all(np.isfinite(errors)) and errors[-1] < errors[0]
    assert abs(order - expected) < ORDER_BAND, (
        f"{kind} {quantity}: observed order {order:.3f}, expected {expected} "
        f"(errors {', '.join(f'{e:.3g}' for e in errors)})"
    )


def test_lgr3_beats_trapezoidal_at_equal_cost():
    """LGR-3 (3 control points per interval) is far more accurate than
    trapezoidal with 3 times as many intervals (the same number of control
    points): ~2e-8 against ~1e-4 here."""
    lgr = _global_error_mesh(make("lgr", 10, 3))
    trap = _global_error_mesh(make("trapezoidal", 30))
    assert lgr < 1e-3 * trap
