"""Moment arms and lengthening velocities of muscle paths.

* The analytic moment arms of :func:`path_geometry` (from Pinocchio frame
  Jacobians, coupling derivatives and moving-point derivatives) against
  central differences of l_MT, ``r = -dl_MT/dq``, for every muscle and
  every coordinate of the three shared models at random poses within the
  coordinate ranges.
* v_MT against the time derivative of l_MT along a smooth synthetic
  trajectory.
* Hand-written small models with closed forms (``tests/data``):
  ``pendulum.osim`` (a PinJoint; a fixed path, a MovingPathPoint whose x is a
  LinearFunction of the angle, and a ConditionalPathPoint active on part of
  the range) and ``coupled_joint.osim`` (a two-coordinate CustomJoint whose
  translations are a SimmSpline and a LinearFunction of the flexion angle,
  and a MovingPathPoint with a SimmSpline). Both files load in OpenSim 4.6,
  which the last test checks when the ``opensim`` package is installed (in a
  process of its own, ``tests/opensim_worker.py``).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.muscle_paths import body_kinematics, path_geometry
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.functions import SimmSpline
from mrsolve.models.model import ConditionalPathPoint, Model
from mrsolve.models.osim import read_osim
from mrsolve.models.paths import data_dir

HERE = Path(__file__).parent / "data"
WORKER = Path(__file__).parent / "opensim_worker.py"
SHARED_MODELS = {
    "gait10dof18musc": "gait10dof18musc/subject01.osim",
    "gait2392": "gait2392/subject01_simbody.osim",
    "emg_walking": "emg_walking/ScaledModel.osim",
}

# Central differences of l_MT: step [rad or m] and the allowed difference
# from the analytic moment arm [m]. With l_MT ~ 0.5 m the rounding error of
# (l(q+h) - l(q-h)) / 2h is ~1e-16 * 0.5 / 1e-6 ~ 1e-10 m and the truncation
# error h^2 l''' / 6 is below 1e-11 m; measured: below 1e-9 m.
FD_STEP = 1e-6
FD_TOL = 2e-8
# Random poses per shared model (fixed seed).
N_POSES = 5
SEED = 20240611
# At most this many (muscle, coordinate, pose) triples may be skipped for a
# conditional path point within FD_STEP of its (widened) range bound.
MAX_FD_SKIPPED = 3
# OpenSim's ConditionalPathPoint::isActive: active while
# range[0] - 1e-5 <= q <= range[1] + 1e-5 [rad or m].
CONDITIONAL_TOLERANCE = 1e-5
# v_MT against central differences in time of l_MT [m/s]; step [s]. Rates
# are below 5 rad/s, so the same error estimate as above gives ~1e-9 m/s.
VELOCITY_STEP = 1e-6
VELOCITY_TOL = 1e-7
# Closed forms against the package: both are double-precision evaluations of
# the same geometry, so they agree to rounding [m].
CLOSED_FORM_TOL = 1e-12
# Against OpenSim itself (optional): rounding only [m].
OPENSIM_TOL = 1e-10

# ---- pendulum.osim geometry (see the comment at the top of that file) -----------
JOINT = np.array([0.0, 1.0, 0.0])  # PinJoint centre in ground [m]
A, B, PHI = 0.3, 0.2, 0.5  # origin distance, insertion distance [m], insertion angle [rad]
X0, KX, C = 0.25, -0.05, 0.04  # moving point x = X0 + KX theta, y = C [m]
V = 0.15  # conditional via point at JOINT + (0, V, 0) [m]
COND_RANGE = (-0.5, 2.0)  # [rad], as in the file
THETA_RANGE = (-2.5, 2.5)

# ---- coupled_joint.osim ------------------------------------------------------------
T1 = SimmSpline((-2, -1, -0.5, 0, 0.5, 1, 2), (0, 0.01, 0.012, 0.01, 0.005, -0.002, -0.01))
T2_SLOPE, T2_INTERCEPT = -0.02, -0.4
CROSSING = (np.array([0.05, 1.2, 0.02]), np.array([0.03, -0.1, 0.01]))
MOVING_ORIGIN = np.array([-0.04, 1.15, -0.03])
MOVING_X = SimmSpline((-2, -1, 0, 1, 2), (0.06, 0.045, 0.04, 0.03, 0.035))
MOVING_Y = (0.03, -0.08)  # slope, intercept [m/rad, m]
MOVING_Z = 0.015


@cache
def _shared(name: str) -> tuple[Model, Skeleton]:
    try:
        path = data_dir() / SHARED_MODELS[name]
    except DataFileError as e:  # pragma: no cover - depends on the machine
        pytest.skip(f"shared example data not available: {e}")
    model = read_osim(path)
    return model, Skeleton.from_model(model)


@cache
def _small(name: str) -> tuple[Model, Skeleton]:
    model = read_osim(HERE / name)
    return model, Skeleton.from_model(model)


def _ranges(model: Model) -> np.ndarray:
    return np.array([c.range for c in model.coordinates], dtype=float)


def _conditional(model: Model) -> list[tuple[int, int, float, float]]:
    """(muscle, coordinate, lo, hi) of every conditional path point, with the
    range widened as OpenSim does."""
    coords = model.coordinate_names
    return [
        (
            m,
            coords.index(p.coordinate),
            p.range[0] - CONDITIONAL_TOLERANCE,
            p.range[1] + CONDITIONAL_TOLERANCE,
        )
        for m, muscle in enumerate(model.muscles)
        for p in muscle.path
        if isinstance(p, ConditionalPathPoint)
    ]


def _fd_moment_arms(skel: Skeleton, q: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Analytic moment arms (n, n_muscles, n_coord) at poses q (n, n_coord)
    and central differences -dl/dq of the same shape, in one batch."""
    n, nc = q.shape
    steps = h * np.eye(nc)
    batch = np.concatenate(
        [q, (q[:, None, :] + steps).reshape(-1, nc), (q[:, None, :] - steps).reshape(-1, nc)]
    )
    geo = path_geometry(skel, batch)
    plus = geo.length[n : n + n * nc].reshape(n, nc, -1)
    minus = geo.length[n + n * nc :].reshape(n, nc, -1)
    fd = -(plus - minus) / (2 * h)  # (n, n_coord, n_muscles)
    return geo.moment_arm[:n], fd.transpose(0, 2, 1)


# ---- (a) analytic moment arms against finite differences, shared models ----------
@pytest.mark.parametrize("name", list(SHARED_MODELS))
def test_moment_arms_match_finite_differences(name: str):
    model, skel = _shared(name)
    rng = np.random.default_rng(SEED)
    lo, hi = _ranges(model).T
    q = lo + (hi - lo) * rng.random((N_POSES, lo.size))
    analytic, fd = _fd_moment_arms(skel, q, FD_STEP)
    # Leave out pairs whose difference would straddle a conditional switch.
    keep = np.ones_like(analytic, dtype=bool)
    for m, c, a, b in _conditional(model):
        near = (np.abs(q[:, c] - a) <= FD_STEP) | (np.abs(q[:, c] - b) <= FD_STEP)
        keep[near, m, c] = False
    skipped = int((~keep).sum())
    err = np.where(keep, np.abs(analytic - fd), 0.0)
    k, m, c = np.unravel_index(err.argmax(), err.shape)
    print(
        f"\n{name}: {keep.sum()} moment arms, max |analytic - FD| {err.max():.3g} m "
        f"({model.muscle_names[m]} about {model.coordinate_names[c]}), {skipped} skipped"
    )
    assert skipped <= MAX_FD_SKIPPED
    assert np.abs(analytic).max() > 0.01  # the poses do move the paths
    assert err.max() <= FD_TOL, (
        f"{model.muscle_names[m]} about {model.coordinate_names[c]} at pose {k}: analytic "
        f"{analytic[k, m, c]:.9g}, finite difference {fd[k, m, c]:.9g}"
    )


# ---- (b) v_MT against the time derivative of l_MT ----------------------------------
def _trajectory(model: Model, t: np.ndarray, seed: int):
    """A smooth motion inside the coordinate ranges: q = mid + amp sin(w t + p),
    with its derivative."""
    rng = np.random.default_rng(seed)
    lo, hi = _ranges(model).T
    mid, amp = (lo + hi) / 2, 0.3 * (hi - lo) / 2
    w = rng.uniform(1.0, 5.0, lo.size)  # [rad/s]
    p = rng.uniform(0, 2 * np.pi, lo.size)
    q = mid + amp * np.sin(np.outer(t, w) + p)
    qd = amp * w * np.cos(np.outer(t, w) + p)
    return q, qd


def _active(model: Model, q: np.ndarray) -> np.ndarray:
    """(n, n_conditional) activity of every conditional path point."""
    cond = _conditional(model)
    return np.array([(q[:, c] >= a) & (q[:, c] <= b) for _, c, a, b in cond]).T.reshape(
        q.shape[0], len(cond)
    )


@pytest.mark.parametrize("name", [*SHARED_MODELS, "pendulum", "coupled_joint"])
def test_velocity_is_time_derivative_of_length(name: str):
    model, skel = _small(f"{name}.osim") if name in ("pendulum", "coupled_joint") else _shared(name)
    t = np.linspace(0.0, 2.0, 25)
    h = VELOCITY_STEP
    q, qd = _trajectory(model, t, SEED)
    qp, _ = _trajectory(model, t + h, SEED)
    qm, _ = _trajectory(model, t - h, SEED)
    n = t.size
    geo = path_geometry(skel, np.concatenate([q, qp, qm]), np.concatenate([qd, qd, qd]))
    v = geo.velocity[:n]
    fd = (geo.length[n : 2 * n] - geo.length[2 * n :]) / (2 * h)
    # Samples where a conditional point switches within [t - h, t + h]: the
    # length jumps there, so no derivative.
    mask = np.ones_like(v, dtype=bool)
    switch = (_active(model, qp) != _active(model, qm)).any(axis=1) if _conditional(model) else None
    if switch is not None and switch.any():
        mask[switch] = False
    err = np.where(mask, np.abs(v - fd), 0.0)
    print(f"\n{name}: max |v_MT - dl/dt| {err.max():.3g} m/s, |v_MT| up to {np.abs(v).max():.3g}")
    assert np.abs(v).max() > 0.01
    assert mask.mean() > 0.9
    assert err.max() <= VELOCITY_TOL


# ---- (c) closed forms: pendulum ------------------------------------------------------
def _pendulum(theta: np.ndarray):
    model, skel = _small("pendulum.osim")
    geo = path_geometry(skel, np.asarray(theta, dtype=float)[:, None])
    names = model.muscle_names
    return {m: (geo.length[:, k], geo.moment_arm[:, k, 0]) for k, m in enumerate(names)}


def _two_points(o, p, dp):
    """Length |p - o| and -d/dtheta of it, for p(theta) with derivative dp and o fixed."""
    d = p - o
    length = np.linalg.norm(d, axis=-1)
    return length, -np.einsum("...i,...i->...", d, dp) / length


def test_pendulum_fixed_path_closed_form():
    theta = np.linspace(*THETA_RANGE, 301)
    length, arm = _pendulum(theta)["fixed"]
    expected = np.sqrt(A**2 + B**2 - 2 * A * B * np.cos(theta + PHI))
    np.testing.assert_allclose(length, expected, rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(
        arm, -A * B * np.sin(theta + PHI) / expected, rtol=0, atol=CLOSED_FORM_TOL
    )


def test_pendulum_moving_point_closed_form():
    theta = np.linspace(*THETA_RANGE, 301)
    length, arm = _pendulum(theta)["moving"]
    x, dx = X0 + KX * theta, KX
    cos, sin = np.cos(theta), np.sin(theta)
    # Insertion relative to the joint: R(theta) (x, C), and its derivative.
    p = np.stack([x * cos - C * sin, x * sin + C * cos, 0 * theta], axis=1)
    dp_rigid = np.stack([-x * sin - C * cos, x * cos - C * sin, 0 * theta], axis=1)
    dp_moving = np.stack([dx * cos, dx * sin, 0 * theta], axis=1)
    o = np.array([A, 0.0, 0.0])
    expected_l, expected_r = _two_points(o, p, dp_rigid + dp_moving)
    np.testing.assert_allclose(length, expected_l, rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(arm, expected_r, rtol=0, atol=CLOSED_FORM_TOL)
    # The moving point's own derivative is a visible part of the moment arm.
    _, rigid_only = _two_points(o, p, dp_rigid)
    assert np.abs(rigid_only - arm).max() > 0.01


def _conditional_closed_form(theta: np.ndarray, active: np.ndarray):
    o, v = np.array([A, 0.0, 0.0]), np.array([0.0, V, 0.0])
    p = B * np.stack([np.cos(theta + PHI), np.sin(theta + PHI), 0 * theta], axis=1)
    dp = B * np.stack([-np.sin(theta + PHI), np.cos(theta + PHI), 0 * theta], axis=1)
    direct_l, direct_r = _two_points(o, p, dp)
    via_l, via_r = _two_points(v, p, dp)
    via_l = via_l + np.linalg.norm(v - o)
    return np.where(active, via_l, direct_l), np.where(active, via_r, direct_r)


def test_pendulum_conditional_point_switches_at_range_bounds():
    lo, hi = COND_RANGE
    # OpenSim: active for lo - 1e-5 <= theta <= hi + 1e-5, bounds included.
    a, b = lo - CONDITIONAL_TOLERANCE, hi + CONDITIONAL_TOLERANCE
    edges = np.array(
        [lo, hi, a, b, np.nextafter(a, -np.inf), np.nextafter(b, np.inf), lo - 2e-5, hi + 2e-5]
    )
    expect_active = np.array([True, True, True, True, False, False, False, False])
    theta = np.concatenate([np.linspace(*THETA_RANGE, 301), edges])
    active = np.concatenate([(theta[:301] >= a) & (theta[:301] <= b), expect_active])
    assert 0.3 < active[:301].mean() < 0.7  # active on about half the range
    length, arm = _pendulum(theta)["conditional"]
    expected_l, expected_r = _conditional_closed_form(theta, active)
    np.testing.assert_allclose(length, expected_l, rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(arm, expected_r, rtol=0, atol=CLOSED_FORM_TOL)
    # The two paths really differ at the bounds, so the check above is sharp.
    other_l, _ = _conditional_closed_form(edges, ~expect_active)
    assert np.all(np.abs(other_l - length[301:]) > 1e-3)


def test_pendulum_moment_arms_match_finite_differences():
    _, skel = _small("pendulum.osim")
    theta = np.linspace(THETA_RANGE[0] + 0.01, THETA_RANGE[1] - 0.01, 97)
    lo, hi = COND_RANGE
    theta = theta[(np.abs(theta - lo) > 1e-3) & (np.abs(theta - hi) > 1e-3)]
    analytic, fd = _fd_moment_arms(skel, theta[:, None], FD_STEP)
    np.testing.assert_allclose(analytic, fd, rtol=0, atol=FD_TOL)


# ---- (c) closed forms: CustomJoint with coupled translations -------------------------
def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _drz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])


def _drx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[0.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]])


def _coupled_poses() -> np.ndarray:
    rng = np.random.default_rng(SEED)
    model, _ = _small("coupled_joint.osim")
    lo, hi = _ranges(model).T
    grid = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 13), [lo[1], 0.0, hi[1]]), -1)
    return np.concatenate([grid.reshape(-1, 2), lo + (hi - lo) * rng.random((20, 2))])


def test_coupled_joint_body_pose_closed_form():
    _, skel = _small("coupled_joint.osim")
    q = _coupled_poses()
    fk = body_kinematics(skel, q)
    shank = list(skel.body_frames).index("shank")
    for k, (f, a) in enumerate(q):
        t = np.array([T1.value(f), T2_SLOPE * f + T2_INTERCEPT, 0.0])
        np.testing.assert_allclose(fk.origins[k, shank], JOINT + t, rtol=0, atol=CLOSED_FORM_TOL)
        np.testing.assert_allclose(
            fk.rotations[k, shank], _rz(f) @ _rx(a), rtol=0, atol=CLOSED_FORM_TOL
        )
        # Origin velocity per unit flexion: the translations' derivatives.
        dt = np.array([T1.derivative(f), T2_SLOPE, 0.0])
        np.testing.assert_allclose(fk.jacobians[k, shank, :3, 0], dt, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fk.jacobians[k, shank, :3, 1], 0.0, rtol=0, atol=1e-12)


def test_coupled_joint_moment_arms_closed_form():
    model, skel = _small("coupled_joint.osim")
    q = _coupled_poses()
    geo = path_geometry(skel, q)
    names = model.muscle_names
    for k, (f, a) in enumerate(q):
        rot = _rz(f) @ _rx(a)
        d_rot = (_drz(f) @ _rx(a), _rz(f) @ _drx(a))  # d/dflexion, d/dabduction
        t = JOINT + np.array([T1.value(f), T2_SLOPE * f + T2_INTERCEPT, 0.0])
        dt = np.array([T1.derivative(f), T2_SLOPE, 0.0])
        # crossing: fixed point on the shank.
        o, b = CROSSING
        p = t + rot @ b
        for c, dp in enumerate((dt + d_rot[0] @ b, d_rot[1] @ b)):
            length, arm = _two_points(o, p, dp)
            assert abs(geo.length[k, names.index("crossing")] - length) <= CLOSED_FORM_TOL
            assert abs(geo.moment_arm[k, names.index("crossing"), c] - arm) <= CLOSED_FORM_TOL
        # moving: location (x(f), y(f), z) on the shank.
        loc = np.array([MOVING_X.value(f), MOVING_Y[0] * f + MOVING_Y[1], MOVING_Z])
        dloc = np.array([MOVING_X.derivative(f), MOVING_Y[0], 0.0])
        p = t + rot @ loc
        for c, dp in enumerate((dt + d_rot[0] @ loc + rot @ dloc, d_rot[1] @ loc)):
            length, arm = _two_points(MOVING_ORIGIN, p, dp)
            assert abs(geo.length[k, names.index("moving")] - length) <= CLOSED_FORM_TOL
            assert abs(geo.moment_arm[k, names.index("moving"), c] - arm) <= CLOSED_FORM_TOL


def test_coupled_joint_moment_arms_match_finite_differences():
    _, skel = _small("coupled_joint.osim")
    q = _coupled_poses()
    analytic, fd = _fd_moment_arms(skel, q, FD_STEP)
    assert np.abs(analytic).max() > 0.01
    np.testing.assert_allclose(analytic, fd, rtol=0, atol=FD_TOL)


# ---- the hand-written files are valid OpenSim models with the same values -----------
@pytest.mark.parametrize(
    ("name", "poses"),
    [
        ("pendulum.osim", [[-2.4], [-0.5 - 0.9e-5], [-0.5 - 1.1e-5], [0.3], [2.0 + 0.9e-5]]),
        ("coupled_joint.osim", [[0.3, 0.2], [-1.5, -0.4], [1.7, 0.45], [0.0, 0.0]]),
    ],
)
def test_small_models_match_opensim(tmp_path, name: str, poses: list[list[float]]):
    if importlib.util.find_spec("opensim") is None:
        pytest.skip("the opensim package is not installed (pip install opensim)")
    model, skel = _small(name)
    q = np.array(poses)
    geo = path_geometry(skel, q)
    # OpenSim runs in a process of its own (its wheel and CasADi's clash).
    spec = {"coordinates": list(model.coordinate_names), "poses": poses}
    (tmp_path / "in.json").write_text(json.dumps(spec))
    subprocess.run(
        [
            sys.executable,
            str(WORKER),
            str(HERE / name),
            f"{tmp_path}/in.json",
            f"{tmp_path}/out.json",
        ],
        check=True,
        capture_output=True,
    )
    ref = json.loads((tmp_path / "out.json").read_text())
    cols = [ref["muscles"].index(m) for m in model.muscle_names]
    length = np.array(ref["length"])[:, cols]
    arm = np.array(ref["moment_arm"])[:, cols]
    assert np.abs(length - geo.length).max() <= OPENSIM_TOL
    assert np.abs(arm - geo.moment_arm).max() <= OPENSIM_TOL
