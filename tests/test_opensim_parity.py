"""Parity with OpenSim 4.6 on the three shared models.

For gait10dof18musc, gait2392 and emg_walking the folder
``reference_opensim/`` holds what OpenSim 4.6 computed from the same model
and inverse-kinematics motion (see the data README and
``tools/opensim_reference.py``). These tests run the public pipeline
functions as a user would (:func:`load_motion`, :func:`body_tables`,
:func:`geometry_tables`, :func:`geometry_files`,
:func:`inverse_dynamics_table`) and compare, at every reference frame:

* body origins and rotation matrices in ground;
* muscle-tendon lengths l_MT;
* moment arms, for every ``moment_arm_<coordinate>.sto`` OpenSim wrote, and
  the set of moment-arm files the geometry command writes;
* inverse dynamics with the trial's external loads, coordinates low-passed
  at 6 Hz.

The emg_walking references cover 1.0 to 3.2 s at every second IK frame, so
reference rows are matched to IK frames by nearest time.

Each model is loaded and computed once (module-scoped fixture).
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
    geometry_files,
    geometry_tables,
    inverse_dynamics_table,
    load_motion,
)
from mrsolve.kinematics.storage import Table, read_table
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.model import ConditionalPathPoint
from mrsolve.models.paths import data_dir

# Reference times are printed with 8 decimals; an IK frame matches a
# reference row when their times agree to this [s].
TIME_MATCH_TOL = 1e-6
# Body origins [m] and rotation-matrix entries [-]. Both sides are exact
# rigid-body kinematics; the references are printed with 10 significant
# digits, and emg_walking (an OpenSim 3 file whose offsets OpenSim converts)
# differs by up to ~7e-7 m at the hands.
ORIGIN_TOL = 1e-6
ROTATION_TOL = 1e-6
# Muscle-tendon length [m]: same polyline, same printing (10 digits).
LENGTH_TOL = 1e-6
# Moment arm [m] (or [-] about translations): ours are analytic Jacobians,
# OpenSim's computeMomentArm is its own solver; measured differences are
# below 3e-7 m.
MOMENT_ARM_TOL = 1e-5
# At most this fraction of the (frame, muscle) entries of a model may be
# left out of the moment-arm comparison for a conditional path point that
# switches next to that frame; a larger share would hollow out the test.
MAX_EXCLUDED_FRACTION = 0.03
# OpenSim's ConditionalPathPoint::isActive: active while
# range[0] - 1e-5 <= q <= range[1] + 1e-5 [rad or m].
CONDITIONAL_TOLERANCE = 1e-5
# Inverse dynamics [N m, or N about translations]: per coordinate, the RMS
# and the largest difference, leaving out EDGE_FRAMES frames at each end
# (where the padding of the 6 Hz filter and the splines' end conditions
# matter most). Measured: below 1e-8 (gait10dof18musc, gait2392) and 4e-4
# (emg_walking).
ID_RMS_TOL = 0.5
ID_MAX_TOL = 2.0
EDGE_FRAMES = 5
ID_CUTOFF_HZ = 6.0

CASES = {
    "gait10dof18musc": ("subject01.osim", "subject01_walk_IK.mot", "subject01_walk_grf.xml"),
    "gait2392": ("subject01_simbody.osim", "subject01_walk1_ik.mot", "subject01_walk1_grf.xml"),
    "emg_walking": ("ScaledModel.osim", "IK_gait.mot", "GRF_gait.xml"),
}


def _data() -> Path:
    try:
        return data_dir()
    except DataFileError as e:  # pragma: no cover - depends on the machine
        pytest.skip(f"shared example data not available: {e}")


@dataclass
class Case:
    """One model with its motion, our results and OpenSim's."""

    name: str
    folder: Path
    loads: Path
    motion: Motion
    ref_lengths: Table
    ref_origins: Table
    ref_rotations: Table
    ref_moment_arms: dict[str, Table]  # coordinate -> table
    ref_id: Table
    frames: np.ndarray  # geometry rows matching the reference rows
    geometry: PathGeometry
    geometry_times: np.ndarray
    origins: Table
    rotations: Table


def _nearest(times: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Index of the nearest entry of sorted `times` for each `wanted` time."""
    i = np.clip(np.searchsorted(times, wanted), 1, times.size - 1)
    return np.where(np.abs(times[i - 1] - wanted) <= np.abs(times[i] - wanted), i - 1, i)


@pytest.fixture(scope="module", params=list(CASES))
def case(request) -> Case:
    name = request.param
    folder = _data() / name
    model_file, ik_file, loads_file = CASES[name]
    ref = folder / "reference_opensim"
    motion = load_motion(folder / model_file, folder / ik_file)
    lengths = read_table(ref / "muscle_tendon_length.sto")
    t0, t1 = lengths.times[0], lengths.times[-1]
    geo, times = geometry_tables(motion, t0, t1)
    origins, rotations = body_tables(motion, t0, t1)
    arms = {
        p.name.removeprefix("moment_arm_").removesuffix(".sto"): read_table(p)
        for p in sorted(ref.glob("moment_arm_*.sto"))
    }
    return Case(
        name=name,
        folder=folder,
        loads=folder / loads_file,
        motion=motion,
        ref_lengths=lengths,
        ref_origins=read_table(ref / "body_origins.sto"),
        ref_rotations=read_table(ref / "body_rotations.sto"),
        ref_moment_arms=arms,
        ref_id=read_table(ref / "inverse_dynamics.sto"),
        frames=_nearest(times, lengths.times),
        geometry=geo,
        geometry_times=times,
        origins=origins,
        rotations=rotations,
    )


def _report(case: Case, what: str, err: float, tol: float, where: str = "") -> None:
    print(f"\n{case.name} {what}: max |error| {err:.3g} (tolerance {tol:g}) {where}")


def test_reference_rows_match_ik_frames(case: Case):
    for ref in (
        case.ref_lengths,
        case.ref_origins,
        case.ref_rotations,
        *case.ref_moment_arms.values(),
    ):
        assert ref.n_rows == case.ref_lengths.n_rows
        np.testing.assert_allclose(ref.times, case.ref_lengths.times, rtol=0, atol=TIME_MATCH_TOL)
    dt = np.abs(case.geometry_times[case.frames] - case.ref_lengths.times)
    assert dt.max() <= TIME_MATCH_TOL
    assert np.unique(case.frames).size == case.frames.size
    for ours in (case.origins, case.rotations):
        np.testing.assert_array_equal(ours.times, case.geometry_times)


@pytest.mark.parametrize(("which", "tol"), [("origins", ORIGIN_TOL), ("rotations", ROTATION_TOL)])
def test_body_poses(case: Case, which: str, tol: float):
    ref = case.ref_origins if which == "origins" else case.ref_rotations
    ours = getattr(case, which).select(ref.labels)  # every reference body must be there
    bodies = {lab.rsplit("_", 1)[0] for lab in ours.labels}
    assert bodies == set(case.motion.model.body_names[1:])
    err = np.abs(ours.data[case.frames] - ref.data)
    worst = np.unravel_index(err.argmax(), err.shape)
    _report(case, f"body {which}", err.max(), tol, f"({ref.labels[worst[1]]})")
    assert err.max() <= tol, (
        f"{ref.labels[worst[1]]} at t={ref.times[worst[0]]:.4f} s differs by {err.max():.3g}"
    )


def test_muscle_tendon_lengths(case: Case):
    ref = case.ref_lengths
    assert set(ref.labels) == set(case.motion.model.muscle_names)
    names = case.motion.model.muscle_names
    cols = [names.index(m) for m in ref.labels]
    err = np.abs(case.geometry.length[case.frames][:, cols] - ref.data)
    worst = np.unravel_index(err.argmax(), err.shape)
    _report(case, "l_MT", err.max(), LENGTH_TOL, f"({ref.labels[worst[1]]})")
    assert err.max() <= LENGTH_TOL, (
        f"{ref.labels[worst[1]]} at t={ref.times[worst[0]]:.4f} s differs by {err.max():.3g} m"
    )


def _switching_entries(case: Case) -> np.ndarray:
    """(n_ref_frames, n_muscles) mask, muscles in model order: True where one
    of the muscle's conditional path points is active at that reference frame
    and not at a neighbouring one, or the reverse (OpenSim's rule: active
    within the range widened by CONDITIONAL_TOLERANCE)."""
    model = case.motion.model
    q = case.motion.q[case.motion.window(case.ref_lengths.times[0], case.ref_lengths.times[-1])]
    q = q[case.frames]
    coords = model.coordinate_names
    out = np.zeros((q.shape[0], len(model.muscles)), dtype=bool)
    for m, muscle in enumerate(model.muscles):
        for p in muscle.path:
            if not isinstance(p, ConditionalPathPoint):
                continue
            x = q[:, coords.index(p.coordinate)]
            active = (x >= p.range[0] - CONDITIONAL_TOLERANCE) & (
                x <= p.range[1] + CONDITIONAL_TOLERANCE
            )
            change = active[1:] != active[:-1]
            out[1:, m] |= change
            out[:-1, m] |= change
    return out


def test_moment_arms(case: Case, record_property):
    model = case.motion.model
    names = model.muscle_names
    excluded = _switching_entries(case)
    times = case.ref_lengths.times
    n_excluded = int(excluded.sum())
    fraction = n_excluded / excluded.size
    # Entries left out, named; and those of them that would also fail.
    names_excluded = [
        f"{names[m]}@{times[k]:.4f}s" for k, m in zip(*np.nonzero(excluded), strict=True)
    ]
    exceeding: list[str] = []
    failures: list[str] = []
    worst = (0.0, "")
    for coord, ref in case.ref_moment_arms.items():
        assert coord in model.coordinate_names
        assert set(ref.labels) == set(names)
        c = model.coordinate_names.index(coord)
        cols = [names.index(m) for m in ref.labels]
        err = np.abs(case.geometry.moment_arm[case.frames][:, cols, c] - ref.data)
        skip = excluded[:, cols]
        for k, j in zip(*np.nonzero(err > MOMENT_ARM_TOL), strict=True):
            where = f"{ref.labels[j]} about {coord} at t={times[k]:.4f} s: {err[k, j]:.3g}"
            (exceeding if skip[k, j] else failures).append(where)
        kept = np.where(skip, 0.0, err)
        if kept.max() > worst[0]:
            j = np.unravel_index(kept.argmax(), kept.shape)[1]
            worst = (float(kept.max()), f"({ref.labels[j]} about {coord})")
    record_property("excluded_entries", n_excluded)
    record_property("excluded_exceeding", exceeding)
    _report(case, "moment arms", worst[0], MOMENT_ARM_TOL, worst[1])
    print(
        f"{case.name}: {n_excluded} of {excluded.size} (frame, muscle) entries next to a "
        f"conditional path point switch left out ({fraction:.2%}); of those, "
        f"{len(exceeding)} exceed the tolerance: {exceeding or 'none'}"
    )
    if names_excluded:
        print(f"{case.name}: excluded entries: {', '.join(names_excluded)}")
    assert fraction <= MAX_EXCLUDED_FRACTION, f"{n_excluded} entries excluded ({fraction:.2%})"
    assert not failures, f"{len(failures)} moment arms differ: " + "; ".join(failures[:10])


def test_moment_arm_files_are_opensims(case: Case):
    files = geometry_files(case.motion, case.geometry, case.geometry_times)
    ours = {f for f in files if f.startswith("moment_arm_")}
    theirs = {f"moment_arm_{c}.sto" for c in case.ref_moment_arms}
    assert ours == theirs, (
        f"only ours: {sorted(ours - theirs)}; only OpenSim's: {sorted(theirs - ours)}"
    )
    assert {"muscle_tendon_length.sto", "muscle_tendon_velocity.sto"} <= set(files)


def test_inverse_dynamics(case: Case):
    ref = case.ref_id
    ours = inverse_dynamics_table(
        case.motion, case.loads, ref.times[0], ref.times[-1], cutoff_hz=ID_CUTOFF_HZ
    )
    assert ours.n_rows == ref.n_rows
    np.testing.assert_allclose(ours.times, ref.times, rtol=0, atol=TIME_MATCH_TOL)
    assert set(ours.labels) == set(ref.labels)
    inner = slice(EDGE_FRAMES, ref.n_rows - EDGE_FRAMES)
    err = ours.select(ref.labels).data[inner] - ref.data[inner]
    rms = np.sqrt(np.mean(err**2, axis=0))
    peak = np.abs(err).max(axis=0)
    _report(
        case,
        "inverse dynamics",
        peak.max(),
        ID_MAX_TOL,
        f"({ref.labels[peak.argmax()]}; largest RMS {rms.max():.3g} "
        f"for {ref.labels[rms.argmax()]}, tolerance {ID_RMS_TOL:g})",
    )
    bad = [
        f"{lab}: RMS {r:.3g}, max {p:.3g}"
        for lab, r, p in zip(ref.labels, rms, peak, strict=True)
        if r > ID_RMS_TOL or p > ID_MAX_TOL
    ]
    assert not bad, "; ".join(bad)
