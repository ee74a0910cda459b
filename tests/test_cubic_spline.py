"""The not-a-knot cubic spline (:mod:`mrsolve.kinematics.cubic_spline`)
against SciPy's ``CubicSpline`` with its default ends, which it replaces on
the solve path: same values inside and beyond the knots, for 2 to 40
knots, vector and matrix values, uneven spacing."""

from __future__ import annotations

import numpy as np
import pytest
from mrsolve.kinematics.cubic_spline import cubic_spline
from scipy.interpolate import CubicSpline

#: The same interpolant by two algorithms: round-off relative to the
#: largest value (uneven random knots make the slope system less well
#: conditioned than a motion's even frames).
SAME_SPLINE_RTOL = 1e-11


@pytest.mark.parametrize("n", [2, 3, 4, 5, 7, 12, 40])
def test_equals_scipy_not_a_knot(n):
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.uniform(0.05, 1.0, n))
    y = rng.normal(size=(n, 3, 2))
    t = np.linspace(x[0] - 0.3, x[-1] + 0.3, 401)
    ours, scipy = cubic_spline(x, y)(t), CubicSpline(x, y, axis=0)(t)
    assert ours.shape == scipy.shape == (t.size, 3, 2)
    np.testing.assert_allclose(ours, scipy, rtol=0, atol=SAME_SPLINE_RTOL * np.abs(scipy).max())


def test_interpolates_and_reproduces_cubics():
    """Through the knots exactly; a cubic is its own not-a-knot spline."""
    x = np.linspace(0.0, 2.0, 9)
    cubic = 1.0 - 2.0 * x + 0.5 * x**2 + 0.25 * x**3
    s = cubic_spline(x, cubic)
    np.testing.assert_allclose(s(x), cubic, atol=1e-14)
    t = np.linspace(-0.5, 2.5, 50)
    np.testing.assert_allclose(s(t), 1.0 - 2.0 * t + 0.5 * t**2 + 0.25 * t**3, atol=1e-12)


def test_scalar_time_and_bad_knots():
    s = cubic_spline(np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.0, 1.0, 0.0, 1.0]))
    assert np.ndim(s(1.5)) == 0
    with pytest.raises(ValueError, match="strictly increase"):
        cubic_spline(np.array([0.0, 1.0, 1.0]), np.zeros(3))
    with pytest.raises(ValueError, match="at least 2"):
        cubic_spline(np.array([0.0]), np.zeros(1))
