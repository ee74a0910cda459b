"""Parity with OpenSim 4.6 on the models with wrap objects and couplers.

``rajagopal2016`` (``subject_scaled_walk.osim`` + ``ik_walk.mot``: 40
WrapCylinder, 46 PathWrap, 2 patella CoordinateCouplerConstraints) and
``arm26`` (``arm26.osim`` + ``arm26_InverseKinematics.mot``: 2 WrapCylinder,
2 WrapEllipsoid), against ``reference_opensim/`` (see the data README), at
every reference frame:

* body origins and rotations (CustomJoint, PinJoint, UniversalJoint...);
* l_MT of every muscle (ellipsoid muscles once ``wrap_ellipsoid.py``
  exists);
* moment arms against ``moment_arm_fd_<coordinate>.sto``, OpenSim's own
  -dl/dq on the constraint manifold, for every coordinate that has one.
  OpenSim's ``computeMomentArm`` (``moment_arm_<coordinate>.sto``) differs
  from it for wrapped muscles (see ``benchmarks/opensim_moment_arms.md``), so
  it is compared only for muscles without wraps, about every coordinate,
  the patella's dependent ``knee_angle_*_beta`` included;
* the motion file's coupled coordinates, which OpenSim writes in radians
  although the header says degrees;
* inverse dynamics with the trial's loads (rajagopal2016), every coordinate
  as OpenSim's InverseDynamicsTool reports it (ignoring the constraints).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.muscle_paths import PathGeometry
from mrsolve.kinematics.pipeline import (
    Motion,
    body_tables,
    geometry_tables,
    inverse_dynamics_table,
    load_motion,
)
from mrsolve.kinematics.storage import Table, read_table
from mrsolve.models.model import WrapEllipsoid
from shared_data import DATA, needs_data

pytestmark = needs_data

# Reference times carry 8 decimals [s].
TIME_MATCH_TOL = 1e-6
# Rigid-body kinematics, references printed with 10 significant digits
# (measured: 9e-9) [m, -].
POSE_TOL = 1e-6
# l_MT of muscles without wraps or over cylinders: the same algorithms,
# references printed with 10 digits (measured: 5e-10 m) [m].
LENGTH_TOL = 1e-6
# Moment arms against OpenSim's -dl/dq: central differences (step 1e-6) of
# its lengths, ~1e-8 m, plus ours (measured: 1.2e-7 m) [m].
MOMENT_ARM_TOL = 1e-5
# The iterative ellipsoid, as the brief asks [m].
ELLIPSOID_LENGTH_TOL = 1e-4
ELLIPSOID_MOMENT_ARM_TOL = 1e-3
# Inverse dynamics per coordinate, EDGE_FRAMES trimmed at each end (where
# the filter's padding and the splines' ends matter most) [N m or N].
ID_RMS_TOL = 0.5
ID_MAX_TOL = 2.0
EDGE_FRAMES = 5
ID_CUTOFF_HZ = 6.0
# Coupled coordinates follow their couplers in the IK file to its 8
# decimals (in radians) [rad].
COUPLED_TOL = 1e-7

CASES = {
    "rajagopal2016": ("subject_scaled_walk.osim", "ik_walk.mot", "grf_walk.xml"),
    "arm26": ("arm26.osim", "arm26_InverseKinematics.mot", None),
}
#: Which cases have what (only those cases run the tests that need it).
WITH_ELLIPSOIDS = ("arm26",)
WITH_COUPLERS = ("rajagopal2016",)
WITH_LOADS = tuple(n for n, (_, _, loads) in CASES.items() if loads)


@dataclass
class Case:
    name: str
    folder: Path
    motion: Motion
    frames: np.ndarray  # geometry rows at the reference rows
    geometry: PathGeometry  # over the reference window, every motion frame
    muscles: tuple[str, ...]  # those the geometry covers
    ellipsoid_muscles: tuple[str, ...]
    ref_lengths: Table


def _ellipsoid_muscles(motion: Motion) -> tuple[str, ...]:
    model = motion.model
    return tuple(
        m.name
        for m in model.muscles
        if any(isinstance(model.wrap_object(w.wrap_object), WrapEllipsoid) for w in m.wraps)
    )


_CASES: dict[str, Case] = {}


def _case(name: str) -> Case:
    if name not in _CASES:
        _CASES[name] = _build(name)
    return _CASES[name]


@pytest.fixture(scope="module", params=list(CASES))
def case(request) -> Case:
    return _case(request.param)


@pytest.fixture(scope="module", params=WITH_ELLIPSOIDS)
def ellipsoid_case(request) -> Case:
    return _case(request.param)


@pytest.fixture(scope="module", params=WITH_COUPLERS)
def coupled_case(request) -> Case:
    return _case(request.param)


@pytest.fixture(scope="module", params=WITH_LOADS)
def loaded_case(request) -> Case:
    return _case(request.param)


def _build(name: str) -> Case:
    folder = DATA / name
    model_file, ik_file, _ = CASES[name]
    motion = load_motion(folder / model_file, folder / ik_file)
    ref = read_table(folder / "reference_opensim" / "muscle_tendon_length.sto")
    ellipsoid = _ellipsoid_muscles(motion)
    muscles = motion.model.muscle_names
    idx = motion.window(ref.times[0], ref.times[-1])
    from mrsolve.kinematics.muscle_paths import path_geometry

    geo = path_geometry(motion.skeleton, motion.q[idx], muscles=muscles)
    times = motion.table.times[idx]
    frames = np.array([int(np.argmin(np.abs(times - t))) for t in ref.times])
    assert np.abs(times[frames] - ref.times).max() <= TIME_MATCH_TOL
    return Case(name, folder, motion, frames, geo, muscles, ellipsoid, ref)


def _ref(case: Case, name: str) -> Table:
    return read_table(case.folder / "reference_opensim" / name)


@pytest.mark.parametrize("which", ["origins", "rotations"])
def test_body_poses(case: Case, which: str):
    ref = _ref(case, f"body_{which}.sto")
    origins, rotations = body_tables(case.motion, ref.times[0], ref.times[-1])
    ours = (origins if which == "origins" else rotations).select(ref.labels)
    rows = [int(np.argmin(np.abs(ours.times - t))) for t in ref.times]
    err = np.abs(ours.data[rows] - ref.data)
    worst = ref.labels[int(err.max(axis=0).argmax())]
    print(f"\n{case.name} body {which}: max |error| {err.max():.3g} ({worst})")
    joint_types = {j.type for j in case.motion.model.joints}
    print(f"{case.name} joint types: {sorted(joint_types)}")
    assert err.max() <= POSE_TOL


def test_muscle_tendon_lengths(case: Case):
    ref = case.ref_lengths
    plain = [m for m in case.muscles if m not in case.ellipsoid_muscles]
    ours = case.geometry.length[case.frames][:, [case.muscles.index(m) for m in plain]]
    err = np.abs(ours - ref.select(tuple(plain)).data)
    worst = plain[int(err.max(axis=0).argmax())]
    wrapped = sum(1 for m in plain if case.motion.model.muscle(m).wraps)
    print(
        f"\n{case.name} l_MT of {len(plain)} muscles ({wrapped} wrapped): max |error| "
        f"{err.max():.3g} m ({worst})"
    )
    assert err.max() <= LENGTH_TOL


def _fd_files(case: Case) -> dict[str, Table]:
    folder = case.folder / "reference_opensim"
    return {
        p.name.removeprefix("moment_arm_fd_").removesuffix(".sto"): read_table(p)
        for p in sorted(folder.glob("moment_arm_fd_*.sto"))
    }


def test_moment_arms_match_opensims_differences(case: Case):
    model = case.motion.model
    files = _fd_files(case)
    assert files
    plain = [m for m in case.muscles if m not in case.ellipsoid_muscles]
    worst = (0.0, "")
    for coord, ref in files.items():
        c = model.coordinate_names.index(coord)
        ours = case.geometry.moment_arm[case.frames][:, [case.muscles.index(m) for m in plain], c]
        err = np.abs(ours - ref.select(tuple(plain)).data)
        if err.max() > worst[0]:
            worst = (float(err.max()), f"{plain[int(err.max(axis=0).argmax())]} about {coord}")
    print(f"\n{case.name} moment arms vs OpenSim's -dl/dq: max |error| {worst[0]:.3g} m {worst[1]}")
    assert worst[0] <= MOMENT_ARM_TOL, worst[1]


def test_compute_moment_arm_of_unwrapped_muscles(case: Case):
    """Without wraps OpenSim's computeMomentArm is -dl/dq on the constraint
    manifold; about a coupler's dependent coordinate it is per unit of that
    coordinate."""
    model = case.motion.model
    unwrapped = [m for m in case.muscles if not model.muscle(m).wraps]
    folder = case.folder / "reference_opensim"
    worst = (0.0, "")
    for path in sorted(folder.glob("moment_arm_*.sto")):
        coord = path.name.removeprefix("moment_arm_").removesuffix(".sto")
        if coord.startswith("fd_"):
            continue
        ref = read_table(path)
        c = model.coordinate_names.index(coord)
        cols = [case.muscles.index(m) for m in unwrapped]
        ours = case.geometry.moment_arm[case.frames][:, cols, c]
        err = np.abs(ours - ref.select(tuple(unwrapped)).data)
        if err.max() > worst[0]:
            worst = (float(err.max()), f"{unwrapped[int(err.max(axis=0).argmax())]} about {coord}")
    print(f"\n{case.name} computeMomentArm, {len(unwrapped)} unwrapped muscles: {worst}")
    assert worst[0] <= MOMENT_ARM_TOL, worst[1]


def test_ellipsoid_muscles(ellipsoid_case: Case):
    case = ellipsoid_case
    assert case.ellipsoid_muscles
    model = case.motion.model
    names = list(case.ellipsoid_muscles)
    cols = [case.muscles.index(m) for m in names]
    geo = case.geometry
    err = np.abs(geo.length[case.frames][:, cols] - case.ref_lengths.select(tuple(names)).data)
    print(f"\n{case.name} ellipsoid muscles l_MT: max |error| {err.max():.3g} m")
    assert err.max() <= ELLIPSOID_LENGTH_TOL
    for coord, ref in _fd_files(case).items():
        c = model.coordinate_names.index(coord)
        arm = np.abs(geo.moment_arm[case.frames][:, cols, c] - ref.select(tuple(names)).data)
        print(f"{case.name} ellipsoid muscles about {coord}: max |error| {arm.max():.3g} m")
        assert arm.max() <= ELLIPSOID_MOMENT_ARM_TOL


def test_coupled_coordinates_are_read_in_radians(coupled_case: Case):
    case = coupled_case
    model = case.motion.model
    assert model.couplers
    names = model.coordinate_names
    for k in model.couplers:
        assert model.coordinate(k.dependent).motion_type == "coupled"
        assert case.motion.table.in_degrees
        indep = case.motion.q[:, names.index(k.independent[0])]
        dep = case.motion.q[:, names.index(k.dependent)]
        err = np.abs(dep - k.scale_factor * k.function.value(indep))
        print(f"\n{k.dependent} against its coupler: max |error| {err.max():.3g} rad")
        assert err.max() <= COUPLED_TOL
        assert np.abs(dep).max() > 1.0  # bent knees: a radian value, not degrees/57


def test_geometry_files_and_switches(case: Case):
    geo, times = geometry_tables(case.motion)
    wrapped = {m.name for m in case.motion.model.muscles if m.wraps}
    assert {s.muscle for s in geo.switches} <= wrapped
    assert all(0 < s.frame < times.size for s in geo.switches)


def test_inverse_dynamics(loaded_case: Case):
    case = loaded_case
    loads = CASES[case.name][2]
    ref = _ref(case, "inverse_dynamics.sto")
    ours = inverse_dynamics_table(
        case.motion, case.folder / loads, ref.times[0], ref.times[-1], cutoff_hz=ID_CUTOFF_HZ
    )
    assert set(ours.labels) == set(ref.labels)  # knee_angle_r_beta_force among them
    inner = slice(EDGE_FRAMES, ref.n_rows - EDGE_FRAMES)
    err = ours.select(ref.labels).data[inner] - ref.data[inner]
    rms = np.sqrt(np.mean(err**2, axis=0))
    peak = np.abs(err).max(axis=0)
    print(
        f"\n{case.name} inverse dynamics: largest RMS {rms.max():.3g} ({ref.labels[rms.argmax()]}),"
        f" largest |error| {peak.max():.3g} ({ref.labels[peak.argmax()]})"
    )
    assert rms.max() <= ID_RMS_TOL
    assert peak.max() <= ID_MAX_TOL


# Analytic moment arms against central differences of mrsolve's own lengths
# at every FD_EVERY-th reference frame [rad, m], as test_moment_arms.py.
FD_STEP = 1e-6
FD_TOL = 1e-8
FD_EVERY = 8


def test_moment_arms_match_finite_differences_of_own_lengths(case: Case):
    from mrsolve.kinematics.couplers import dependent_values
    from mrsolve.kinematics.muscle_paths import path_geometry

    model, skel = case.motion.model, case.motion.skeleton
    idx = case.motion.window(case.ref_lengths.times[0], case.ref_lengths.times[-1])
    q = case.motion.q[idx][case.frames[::FD_EVERY]]
    n, nc = q.shape
    dependent = {k.dependent for k in model.couplers}
    free = [c for c in range(nc) if model.coordinate_names[c] not in dependent]
    steps = FD_STEP * np.eye(nc)[free]
    plus = dependent_values(model, (q[:, None] + steps).reshape(-1, nc))
    minus = dependent_values(model, (q[:, None] - steps).reshape(-1, nc))
    geo = path_geometry(skel, np.concatenate([q, plus, minus]), muscles=case.muscles)
    m = n * len(free)
    lp = geo.length[n : n + m].reshape(n, len(free), -1)
    lm = geo.length[n + m :].reshape(n, len(free), -1)
    fd = -(lp - lm) / (2 * FD_STEP)  # (n, free, muscles)
    analytic = geo.moment_arm[:n][:, :, free].transpose(0, 2, 1)
    # Leave out pairs whose wraps change state between q - h and q + h.
    keep = np.ones_like(fd, dtype=bool)
    for j, name in enumerate(case.muscles):
        st = geo.wrap_states.get(name)
        if st is None:
            continue
        a = st.wraps[n : n + m].reshape(n, len(free), -1)
        b = st.wraps[n + m :].reshape(n, len(free), -1)
        sa = st.segment[n : n + m].reshape(n, len(free), -1)
        sb = st.segment[n + m :].reshape(n, len(free), -1)
        keep[:, :, j] = ((a == b) & (sa == sb)).all(axis=2)
    err = np.where(keep, np.abs(analytic - fd), 0.0)
    k, c, j = np.unravel_index(err.argmax(), err.shape)
    print(
        f"\n{case.name} analytic vs FD of own lengths: max {err.max():.3g} m "
        f"({case.muscles[j]} about {model.coordinate_names[free[c]]}), "
        f"{(~keep).sum()} of {keep.size} next to a switch left out"
    )
    assert keep.mean() > 0.99
    assert err.max() <= FD_TOL


# The velocity terms of inverse dynamics against the Lagrange equations of
# mrsolve's own mass matrix (central differences, step [rad], of M(q)), at
# one pose with only the knee moving [N m]: rounding of M's differences.
LAGRANGE_STEP = 1e-6
LAGRANGE_TOL = 1e-7


def test_knee_velocity_terms_follow_the_mass_matrix(coupled_case: Case):
    """Rajagopal's inverse dynamics differs from OpenSim's by up to 0.4 N RMS
    (test_inverse_dynamics): with only the knee moving, OpenSim's generalized
    forces differ from mrsolve's by 0.39 N at pelvis_tx for 3 rad/s, while
    static poses and pure accelerations agree to 1e-13 (its mass matrix is
    mrsolve's). The velocity terms are fixed by the mass matrix (Christoffel
    symbols, u = qdot); mrsolve's satisfy them, so the difference lies in
    OpenSim's velocity terms for the walker knee (a CustomJoint whose
    rotations are splines of the knee angle)."""
    import pinocchio as pin
    from mrsolve.kinematics.inverse_dynamics import inverse_dynamics

    case = coupled_case
    skel, names = case.motion.skeleton, case.motion.model.coordinate_names
    q0 = case.motion.q[75]
    knee, nc = names.index("knee_angle_r"), len(names)

    def mass(q):
        conf = skel.configuration(q[None])
        m = pin.crba(skel.pin_model, skel.pin_model.createData(), conf.q[0])
        m = np.triu(m) + np.triu(m, 1).T
        return conf.coupling[0].T @ m @ conf.coupling[0]

    h, w = LAGRANGE_STEP, 3.0
    steps = h * np.eye(nc)
    dm_dknee = (mass(q0 + steps[knee]) - mass(q0 - steps[knee])) / (2 * h)
    dmkk = np.array(
        [(mass(q0 + e)[knee, knee] - mass(q0 - e)[knee, knee]) / (2 * h) for e in steps]
    )
    lagrange = (dm_dknee[:, knee] - 0.5 * dmkk) * w * w
    zero = np.zeros((1, nc))
    u = zero.copy()
    u[0, knee] = w
    ours = (
        inverse_dynamics(skel, q0[None], u, zero, ())[0]
        - inverse_dynamics(skel, q0[None], zero, zero, ())[0]
    )
    err = np.abs(ours - lagrange).max()
    print(f"\nknee velocity terms vs Lagrange of the mass matrix: max |error| {err:.3g} N m")
    assert np.abs(lagrange).max() > 1.0  # the terms are there
    assert err <= LAGRANGE_TOL
