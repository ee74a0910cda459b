"""Tests for mrsolve.kinematics.filtering: OpenSim's pad rule, its
Butterworth low-pass, the natural quintic spline, derivatives of analytic
signals, the ID frame times of the reference files, and (with opensim
installed) parity with Storage.pad / lowpassIIR / GCVSplineSet."""

from __future__ import annotations

import os

import numpy as np
import pytest
from mrsolve.kinematics.filtering import (
    DEG_TO_RAD,
    NaturalSpline,
    coordinate_trajectories,
    degrees_to_radians,
    lowpass_iir,
    lowpass_storage,
    pad,
    prepare_coordinates,
    prepare_table,
)
from mrsolve.kinematics.storage import read_table
from mrsolve.models.exceptions import OptionError

# Parity with OpenSim 4.6 on subject01_walk_IK.mot. Both sides compute the
# same operations in double precision; the differences left are round-off
# (measured: q 1e-15 rad, qdot 6e-14 rad/s, qddot 7e-12 rad/s^2). Round-off
# grows by about 1/h = 60 per derivative, hence the growing tolerances; the
# q target is the project's 1e-9 rad. At these levels inverse dynamics
# differ by far less than 1e-6 N m.
Q_TOL = 1e-9  # [rad] or [m]
QD_TOL = 1e-8  # [rad/s] or [m/s]
QDD_TOL = 1e-6  # [rad/s^2] or [m/s^2]
# Padded and filtered samples before the spline: round-off of the filter
# recursion on values up to ~70 deg (measured 2e-13 deg).
SAMPLES_TOL_DEG = 1e-10
# OpenSim's own ID solver fed with these kinematics against the reference
# inverse_dynamics.sto: that file prints 8 decimals (5e-9 N m); measured
# 5e-9 N m.
ID_TOL_NM = 1e-6  # [N m] or [N]
# Reference ID files print time with 8 decimals.
PRINTED_TIME_TOL_S = 5.1e-9
# Analytic test, filtered at 6 Hz: the zero-phase sixth-order response
# attenuates the 1.2 Hz component by 1 - 1/(1 + (1.2/6)^6) ~ 6e-5 of its
# size (more in the derivatives, which weigh it by (2 pi f)^d); measured
# relative errors 1e-5 (q), 3e-5 (qdot), 6e-5 (qddot).
FILTERED_REL_TOL = 2e-4
# Analytic test, unfiltered: interpolation error of a quintic spline with
# h = 1/60 s (measured 4e-16, 4e-10, 2e-7 relative).
UNFILTERED_REL_TOL = 1e-6


from shared_data import DATA, needs_data  # noqa: E402

IK = DATA / "gait10dof18musc" / "subject01_walk_IK.mot"
TRANSLATIONS = {"pelvis_tx", "pelvis_ty", "pelvis_tz"}

# (amplitude, frequency [Hz], phase [rad]) of a smooth "joint angle".
COMPONENTS = [(0.3, 0.4, 0.2), (0.2, 0.8, 1.0), (0.1, 1.2, 2.0)]


def _analytic(t: np.ndarray, d: int) -> np.ndarray:
    """d-th time derivative of the sum of COMPONENTS at t [s]."""
    out = np.zeros_like(t)
    for a, f, ph in COMPONENTS:
        w = 2 * np.pi * f
        out += a * w**d * np.sin(w * t + ph + d * np.pi / 2)
    return out


def test_pad_is_point_reflection_about_the_ends() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    x = np.array([0.0, 1.0, 4.0, 9.0, 16.0])
    tp, xp = pad(t, x, 2)
    np.testing.assert_array_equal(xp, [-4, -1, 0, 1, 4, 9, 16, 23, 28])
    np.testing.assert_allclose(tp, [-0.2, -0.1, 0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6], atol=1e-15)
    two_d = pad(t, np.column_stack([x, -x]), 2)[1]
    np.testing.assert_array_equal(two_d[:, 1], -xp)


def test_pad_longer_than_signal_reflects_repeatedly() -> None:
    x = np.array([1.0, 2.0, 4.0])
    _, xp = pad(np.arange(3.0), x, 5)
    assert xp.size == 13
    np.testing.assert_array_equal(xp[5:8], x)
    # Around each original end the padded signal is point-symmetric.
    for k in (1, 2):
        assert xp[5 - k] + xp[5 + k] == 2 * x[0]
        assert xp[7 - k] + xp[7 + k] == 2 * x[-1]


def test_lowpass_keeps_constants_and_halves_the_cutoff_frequency() -> None:
    np.testing.assert_allclose(lowpass_iir(np.full(100, 3.7), 0.01, 5.0), 3.7, atol=1e-12)
    dt = 1 / 60
    t = np.arange(0, 20, dt)
    y = lowpass_iir(np.sin(2 * np.pi * 6.0 * t), dt, 6.0)
    mid = slice(300, 900)
    basis = np.column_stack([np.sin(2 * np.pi * 6.0 * t[mid]), np.cos(2 * np.pi * 6.0 * t[mid])])
    coef = np.linalg.lstsq(basis, y[mid], rcond=None)[0]
    # Butterworth with pre-warping: -3 dB at the cutoff per pass, two passes
    # -> amplitude 1/2, and zero phase.
    assert np.hypot(*coef) == pytest.approx(0.5, abs=1e-9)
    assert abs(coef[1]) < 1e-9


def test_lowpass_lowers_a_cutoff_above_nyquist() -> None:
    with pytest.warns(UserWarning, match="0.49"):
        lowpass_iir(np.sin(np.arange(50.0)), 0.01, 60.0)
    with pytest.raises(ValueError, match="at least 4"):
        lowpass_iir(np.ones(3), 0.01, 6.0)


def test_natural_quintic_spline() -> None:
    x = np.linspace(0.0, 1.0, 12)
    y = np.column_stack([np.sin(3 * x), x**2])
    s = NaturalSpline(x, y, 5)
    np.testing.assert_allclose(s(x), y, atol=1e-14)  # interpolating
    for end in (x[0], x[-1]):
        np.testing.assert_allclose(s(end, 3), 0.0, atol=1e-9)  # natural: q''' = q'''' = 0
        np.testing.assert_allclose(s(end, 4), 0.0, atol=1e-7)
    # Outside the knots: the quadratic continuation of value, slope, curvature.
    h = 0.01
    expected = s(x[-1]) + s(x[-1], 1) * h + s(x[-1], 2) * h**2 / 2
    np.testing.assert_allclose(s(x[-1] + h), expected, atol=1e-14)
    np.testing.assert_allclose(s(x[0] - h, 2), s(x[0], 2), atol=1e-14)
    np.testing.assert_array_equal(s(np.array([x[0] - h, x[-1] + h]), 3), 0.0)
    assert s(0.5).shape == (2,)
    with pytest.raises(ValueError, match="at least 6"):
        NaturalSpline(x[:5], y[:5], 5)


@pytest.mark.parametrize(
    ("cutoff", "rel_tol"), [(6.0, FILTERED_REL_TOL), (None, UNFILTERED_REL_TOL)]
)
def test_derivatives_of_analytic_signal(cutoff: float | None, rel_tol: float) -> None:
    # 60 Hz, times printed with 8 decimals as in an IK file (so OpenSim's
    # resampling path runs), judged away from the ends.
    t = np.round(np.arange(151) / 60, 8)
    values = np.column_stack([_analytic(t, 0), -2 * _analytic(t, 0)])
    te = np.linspace(0.5, 2.0, 91)
    q, qd, qdd = coordinate_trajectories(t, values, cutoff, te)
    for d, got in enumerate((q, qd, qdd)):
        exact = _analytic(te, d)
        scale = np.abs(exact).max()
        np.testing.assert_allclose(got[:, 0], exact, rtol=0, atol=rel_tol * scale)
        np.testing.assert_allclose(got[:, 1], -2 * exact, rtol=0, atol=2 * rel_tol * scale)


def test_disabled_filter_and_bad_cutoffs() -> None:
    t = np.arange(20) / 60
    y = np.sin(t)[:, None]
    a = prepare_coordinates(t, y, None)
    b = prepare_coordinates(t, y, -1.0)
    assert a.cutoff_hz is None and b.cutoff_hz is None
    np.testing.assert_array_equal(a.times, t)  # no padding, no resampling
    np.testing.assert_array_equal(a.evaluate(t), b.evaluate(t))
    for bad in (0.0, float("nan")):
        with pytest.raises(OptionError, match="cutoff"):
            prepare_coordinates(t, y, bad)


def test_degrees_to_radians_only_rotational_columns() -> None:
    v = np.array([[90.0, 1.5, 180.0]])
    out = degrees_to_radians(v, ["hip", "pelvis_tx", "knee"], {"hip", "knee", "absent"})
    np.testing.assert_array_equal(out, [[90 * DEG_TO_RAD, 1.5, 180 * DEG_TO_RAD]])
    assert DEG_TO_RAD == np.pi / 180


@needs_data
@pytest.mark.parametrize(
    ("ik", "t0", "t1"),
    [
        ("gait10dof18musc/subject01_walk_IK.mot", 0.0, 2.5),
        ("gait2392/subject01_walk1_ik.mot", 0.5, 2.5),
        ("emg_walking/IK_gait.mot", 1.0, 3.2),
    ],
)
def test_frame_times_are_opensims_id_times(ik: str, t0: float, t1: float) -> None:
    # OpenSim resamples the padded 60 Hz data (times printed with 8 decimals
    # are not uniform), so its ID rows sit at -5e-7 s, 0.01666616 s, ...
    table = read_table(DATA / ik)
    rot = set(table.labels) - TRANSLATIONS
    frames = prepare_table(table, 6.0, rot).frame_times(t0, t1)
    ref = read_table(DATA / ik.split("/")[0] / "reference_opensim" / "inverse_dynamics.sto")
    assert frames.size == ref.n_rows
    np.testing.assert_allclose(frames, ref.times, rtol=0, atol=PRINTED_TIME_TOL_S)


def _storage_arrays(s: object) -> tuple[np.ndarray, np.ndarray]:
    import opensim as osim

    n = s.getSize()
    t = osim.ArrayDouble()
    s.getTimeColumn(t)
    cols = []
    for j in range(s.getColumnLabels().getSize() - 1):
        a = osim.ArrayDouble()
        s.getDataColumn(j, a)
        cols.append([a.get(i) for i in range(n)])
    return np.array([t.get(i) for i in range(n)]), np.array(cols).T


@needs_data
@pytest.mark.parametrize("cutoff", [6.0, -1.0])
@pytest.mark.opensim
def test_matches_opensim_id_preparation(cutoff: float) -> None:
    import opensim as osim

    osim.Logger.removeFileSink()  # no opensim.log in the cwd or beside the data
    osim.Logger.setLevelString("error")
    table = read_table(IK)
    model = osim.Model(str(DATA / "gait10dof18musc" / "subject01.osim"))
    model.initSystem()
    cs = model.getCoordinateSet()
    rot = {cs.get(i).getName() for i in range(cs.getSize()) if cs.get(i).getMotionType() == 1}
    assert rot == set(table.labels) - TRANSLATIONS

    s = osim.Storage(str(IK))
    if cutoff >= 0:  # InverseDynamicsTool::run
        s.pad(s.getSize() // 2)
        s.lowpassIIR(cutoff)
        ref_t, ref_y = _storage_arrays(s)
        tp, yp = pad(table.times, table.data, table.n_rows // 2)
        my_t, my_y = lowpass_storage(tp, yp, cutoff)
        np.testing.assert_array_equal(my_t, ref_t)
        np.testing.assert_allclose(my_y, ref_y, rtol=0, atol=SAMPLES_TOL_DEG)
    model.getSimbodyEngine().convertDegreesToRadians(s)
    splines = osim.GCVSplineSet(5, s)

    mine = prepare_table(table, cutoff, rot)
    frames = mine.frame_times(0.0, 2.5)
    labels = [s.getColumnLabels().get(i) for i in range(1, s.getColumnLabels().getSize())]
    assert tuple(labels) == mine.labels
    ref = np.zeros((3, frames.size, len(labels)))
    for j in range(len(labels)):
        f = splines.get(j)
        for k, x in enumerate(frames):
            tx = osim.Vector(1, float(x))
            ref[0, k, j] = f.calcValue(tx)
            ref[1, k, j] = f.calcDerivative(osim.StdVectorInt([0]), tx)
            ref[2, k, j] = f.calcDerivative(osim.StdVectorInt([0, 0]), tx)
    for d, tol in enumerate((Q_TOL, QD_TOL, QDD_TOL)):
        np.testing.assert_allclose(mine.evaluate(frames, d), ref[d], rtol=0, atol=tol)


@needs_data
@pytest.mark.opensim
def test_opensim_inverse_dynamics_with_these_kinematics_matches_reference() -> None:
    """End to end: OpenSim's InverseDynamicsSolver given our q, qdot, qddot
    at our frame times reproduces OpenSim's InverseDynamicsTool output."""
    import opensim as osim

    osim.Logger.removeFileSink()  # no opensim.log in the cwd or beside the data
    osim.Logger.setLevelString("error")
    folder = DATA / "gait10dof18musc"
    model = osim.Model(str(folder / "subject01.osim"))
    cwd = os.getcwd()
    try:
        os.chdir(folder)
        loads = osim.ExternalLoads(str(folder / "subject01_walk_grf.xml"), True)
        source = osim.Storage(loads.getDataFileName())
        names = []
        for i in range(loads.getSize()):
            ef = loads.get(i).clone()
            model.addForce(ef)
            names.append(ef.getName())
    finally:
        os.chdir(cwd)
    for i in range(model.getMuscles().getSize()):
        model.getMuscles().get(i).set_appliesForce(False)
    for name in names:
        osim.ExternalForce.safeDownCast(model.getForceSet().get(name)).setDataSource(source)
    state = model.initSystem()
    cs = model.getCoordinateSet()
    coords = [cs.get(i) for i in range(cs.getSize())]
    rot = {c.getName() for c in coords if c.getMotionType() == 1}

    table = read_table(IK)
    splines = prepare_table(table, 6.0, rot)
    frames = splines.frame_times(0.0, 2.5)
    q, qd, qdd = (splines.evaluate(frames, d) for d in range(3))
    col = [table.labels.index(c.getName()) for c in coords]
    nu = state.getNU()
    u_index = []
    for c in coords:  # where each coordinate's speed sits in the state's u
        state.setU(osim.Vector(nu, 0.0))
        c.setSpeedValue(state, 1.0)
        u_index.append(int(np.argmax([abs(state.getU().get(k)) for k in range(nu)])))
    solver = osim.InverseDynamicsSolver(model)
    tau = np.zeros((frames.size, len(coords)))
    for k, t in enumerate(frames):
        state.setTime(float(t))
        for c, j in zip(coords, col, strict=True):
            c.setValue(state, q[k, j], False)
        for c, j in zip(coords, col, strict=True):
            c.setSpeedValue(state, qd[k, j])
        model.realizeVelocity(state)
        udot = osim.Vector(nu, 0.0)
        for ui, j in zip(u_index, col, strict=True):
            udot.set(ui, qdd[k, j])
        gen = solver.solve(state, udot)
        tau[k] = [gen.get(ui) for ui in u_index]
    ref = read_table(folder / "reference_opensim" / "inverse_dynamics.sto")
    ref_tau = np.column_stack(
        [ref.column(c.getName() + ("_moment" if c.getName() in rot else "_force")) for c in coords]
    )
    np.testing.assert_allclose(tau, ref_tau, rtol=0, atol=ID_TOL_NM)
