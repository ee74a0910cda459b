"""Coordinate couplers through the kinematics (``tests/data/wrapping.osim``:
``cap_angle = 0.8 * s(elbow_angle)``, s a SimmSpline; the cap is a patella
that muscle ``on_cap`` inserts on, over a wrap cylinder).

* The coupler Jacobian dq/dq_independent against central differences of the
  coupled coordinates.
* Moment arms on the constraint manifold (what OpenSim's computeMomentArm
  reports): about the independent coordinate, -(dl/dq_i + dl/dq_d s f'),
  against central differences of l along the manifold; about the dependent
  one, per unit of it; the partial ones (each coordinate alone) against
  central differences with only that coordinate moved; and both related by
  the Jacobian.
* Reading a motion: a coupled coordinate the file lacks is set by its
  coupler; one it holds is taken as written (in radians: OpenSim converts
  only rotational columns).
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
from mrsolve.kinematics.couplers import (
    coupler_jacobian,
    dependent_values,
    independent_coordinates,
    manifold_moment_arms,
)
from mrsolve.kinematics.motion import coordinate_values
from mrsolve.kinematics.muscle_paths import path_geometry
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.kinematics.storage import Table
from mrsolve.models.osim import read_osim

MODEL = Path(__file__).parent / "data" / "wrapping.osim"
# Central differences: step [rad], and their error for the spline coupler
# (truncation h^2 s'''/6 ~ 1e-12, rounding ~1e-10) [-].
FD_STEP = 1e-6
JACOBIAN_TOL = 1e-8
# Moment arms [m]: as test_moment_arms.py.
FD_TOL = 1e-8
# Closed relations between arrays computed from the same numbers [m].
ROUNDING_TOL = 1e-14


@cache
def _model():
    model = read_osim(MODEL)
    return model, Skeleton.from_model(model)


def _poses() -> np.ndarray:
    model, _ = _model()
    q = np.zeros((40, len(model.coordinates)))
    q[:, 0] = np.linspace(-1.2, 1.2, 40)
    q[:, 1] = np.linspace(-0.15, 2.35, 40)
    return dependent_values(model, q)


def test_independent_coordinates():
    model, _ = _model()
    assert independent_coordinates(model) == ("shoulder_angle", "elbow_angle")


def test_coupler_jacobian_matches_finite_differences():
    model, _ = _model()
    q = _poses()
    jac = coupler_jacobian(model, q)
    assert jac.shape == (q.shape[0], 3, 2)
    for col, c in enumerate((0, 1)):
        step = np.zeros(3)
        step[c] = FD_STEP
        fd = (dependent_values(model, q + step) - dependent_values(model, q - step)) / (2 * FD_STEP)
        np.testing.assert_allclose(jac[:, :, col], fd, rtol=0, atol=JACOBIAN_TOL)
    assert np.abs(jac[:, 2, 1]).max() > 0.1  # the cap does follow the elbow


def _length(q: np.ndarray) -> np.ndarray:
    _, skel = _model()
    return path_geometry(skel, q, muscles=("on_cap", "straight")).length


def test_manifold_and_partial_moment_arms():
    model, skel = _model()
    q = _poses()
    geo = path_geometry(skel, q, muscles=("on_cap", "straight"))
    h = FD_STEP
    elbow, cap = 1, 2
    step = np.zeros(3)
    step[elbow] = h
    along = -(
        _length(dependent_values(model, q + step)) - _length(dependent_values(model, q - step))
    ) / (2 * h)
    alone = np.zeros(3)
    alone[cap] = h
    cap_alone = -(_length(q + alone) - _length(q - alone)) / (2 * h)
    on_cap = geo.wrap_states["on_cap"].wraps[:, 0]
    assert 0 < on_cap.mean() < 1  # wrapped at some poses, straight at others
    # Away from the cylinder's engagement the length is smooth.
    smooth = on_cap == np.r_[on_cap[1:], on_cap[-1]]
    err = np.abs(geo.moment_arm[:, :, elbow] - along)[smooth]
    print(f"\nmanifold moment arm about the elbow vs FD along the coupler: {err.max():.3g} m")
    assert err.max() <= FD_TOL
    assert np.abs(geo.partial_moment_arm[:, :, cap] - cap_alone)[smooth].max() <= FD_TOL
    # The cap moves on_cap's insertion: its partial moment arm is not zero,
    # and straight's is.
    assert np.abs(geo.partial_moment_arm[:, 0, cap]).max() > 1e-3
    assert np.abs(geo.partial_moment_arm[:, 1, cap]).max() == 0.0
    # Manifold = partial times the coupler Jacobian; about the dependent
    # coordinate, per unit of it.
    jac = coupler_jacobian(model, q)
    via = np.einsum("nmc,nci->nmi", geo.partial_moment_arm, jac)
    np.testing.assert_allclose(geo.moment_arm[:, :, :2], via, rtol=0, atol=ROUNDING_TOL)
    slope = jac[:, cap, elbow]
    per_cap = geo.moment_arm[:, :, elbow] / slope[:, None]
    np.testing.assert_allclose(geo.moment_arm[:, :, cap], per_cap, rtol=1e-12, atol=0)
    again = manifold_moment_arms(model, q, geo.partial_moment_arm)
    np.testing.assert_array_equal(again, geo.moment_arm)


def test_velocity_uses_every_coordinates_rate():
    model, skel = _model()
    q = _poses()
    qd = np.einsum("nci,ni->nc", coupler_jacobian(model, q), np.full((q.shape[0], 2), 0.7))
    geo = path_geometry(skel, q, qd, muscles=("on_cap",))
    expected = -np.einsum("nmc,nc->nm", geo.partial_moment_arm, qd)
    np.testing.assert_allclose(geo.velocity, expected, rtol=0, atol=ROUNDING_TOL)


def test_motion_sets_missing_coupled_coordinates():
    model, _ = _model()
    times = np.linspace(0, 1, 5)
    elbow_deg = np.linspace(10, 90, 5)
    without = Table(times, ("shoulder_angle", "elbow_angle"), np.c_[0 * times, elbow_deg], True)
    q = coordinate_values(model, without)
    np.testing.assert_allclose(q[:, 1], np.radians(elbow_deg), rtol=0, atol=ROUNDING_TOL)
    expected = 0.8 * model.couplers[0].function.value(np.radians(elbow_deg))
    np.testing.assert_allclose(q[:, 2], expected, rtol=0, atol=ROUNDING_TOL)
    # A coupled column is taken as written: OpenSim converts only rotational
    # columns, so it is in radians whatever the header says.
    written = np.full(5, 0.3)
    labels = ("shoulder_angle", "elbow_angle", "cap_angle")
    held = Table(times, labels, np.c_[0 * times, elbow_deg, written], True)
    np.testing.assert_array_equal(coordinate_values(model, held)[:, 2], written)
