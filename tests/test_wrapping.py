"""Wrap surfaces: the single-segment algorithms and the wrapped paths.

* Single segments (:func:`wrap_cylinder`, :func:`wrap_sphere`): closed forms
  of planar wraps, the statuses (inside, missing, beyond the cylinder's
  ends, forced by a quadrant), and the complex-step gradients
  ``dlength_dp``/``dlength_ds`` against central differences of the segment's
  own length.
* Paths of ``tests/data/wrapping.osim`` (see its header) against OpenSim 4.6
  run in a subprocess (``tests/opensim_worker.py``): l_MT of every muscle
  over cylinders and spheres at 225 poses, OpenSim's quirks included (its
  far-side sphere arcs are negative, its several-wrap paths measure stale
  tangent points), and the moment arms against OpenSim's own -dl/dq.
  Ellipsoid and torus muscles are compared once ``wrap_ellipsoid.py`` /
  ``wrap_torus.py`` exist.
* Analytic moment arms against central differences of mrsolve's own
  lengths, wherever the path is smooth.
* path_points draws the arcs on the surfaces; switches are found where the
  wraps' states change.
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
from mrsolve.kinematics.couplers import dependent_values
from mrsolve.kinematics.muscle_paths import path_geometry, path_points
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.kinematics.wrap_cylinder import cylinder_rows, wrap_cylinder
from mrsolve.kinematics.wrap_segment import SegmentWrap, wrap_segment
from mrsolve.kinematics.wrap_sphere import sphere_rows, wrap_sphere
from mrsolve.models.model import Transform, WrapCylinder, WrapSphere
from mrsolve.models.osim import read_osim

HERE = Path(__file__).parent
MODEL = HERE / "data" / "wrapping.osim"
WORKER = HERE / "opensim_worker.py"

# Closed forms against the algorithms: double-precision evaluations of the
# same geometry [m].
CLOSED_FORM_TOL = 1e-12
# Segment gradients against central differences D(h) of the segment's
# length, at steps h = SEGMENT_FD_STEP / 2^k, k = 0..4 [m]. Where the length
# is smooth, D(h) - D(h/2) shrinks fourfold from one level to the next
# (truncation O(h^2)); a kink or jump within a step breaks that. A segment
# counts as smooth when the differences of the three finest levels shrink at
# least twofold, or lie below ROUNDING_FLOOR [-] (the lengths carry ~1e-15 m
# of rounding, the constructions cancel digits: ~1e-15 / h). The gradient
# is then compared with one Richardson step of the two finest levels,
# (4 D(h/16) - D(h/8)) / 3, whose error is rounding, ~5e-9 [-]. With
# several wraps OpenSim's tangency refinement iterates a whole number of
# times (and where it does not settle in 100 iterations its result varies
# from one segment to the next by up to 1e-4 m): only smooth samples count.
SEGMENT_FD_STEP = 1e-5
SEGMENT_FD_LEVELS = 5
SEGMENT_FD_TOL = 1e-8
ROUNDING_FLOOR = 1e-8
# At least this share of the random wrapped segments must be smooth, so
# that the comparison covers every wrap type and quadrant.
MIN_SMOOTH_FRACTION = 0.5
# mrsolve against OpenSim on wrapping.osim: the same algorithms in double
# precision (measured: below 1e-15 m) [m].
OPENSIM_LENGTH_TOL = 1e-10
# Moment arms against OpenSim's central differences of its own lengths (step
# 1e-6): their truncation and rounding error, ~1e-9 [m].
OPENSIM_FD_TOL = 2e-8
OPENSIM_FD_STEP = 1e-6
# Analytic moment arms against central differences of mrsolve's lengths:
# step [rad] and tolerance [m], as in test_moment_arms.py.
FD_STEP = 1e-6
FD_TOL = 1e-8
ELLIPSOID_LENGTH_TOL = 1e-4  # the iterative ellipsoid, as the brief asks [m]
SEED = 20241105
RADIUS = 0.02  # of the test surfaces [m]
HALF_RADIUS = 0.5 * RADIUS

#: The modules of the iterative wrap types.
ITERATIVE = ("wrap_ellipsoid", "wrap_torus")
# Muscles of wrapping.osim over ellipsoids or tori, and the module they need.
NEEDS = {"over_egg": "wrap_ellipsoid", "through_ring": "wrap_torus"}


def _cylinder(quadrant="all", radius=RADIUS, length=0.1) -> WrapCylinder:
    return WrapCylinder("c", "b", Transform(), quadrant, True, radius, length)


def _sphere(quadrant="all", radius=RADIUS) -> WrapSphere:
    return WrapSphere("s", "b", Transform(), quadrant, True, radius)


def _total(w: SegmentWrap, p, s) -> float:
    """|p - r1| + arc + |r2 - s|, or |p - s| without a wrap [m]."""
    if not w.wraps:
        return float(np.linalg.norm(np.subtract(s, p)))
    return float(np.linalg.norm(p - w.r1) + w.length + np.linalg.norm(w.r2 - s))


# ---- single segments: closed forms and statuses -------------------------------------
def _planar_wrap(d1: float, d2: float, gap: float, radius: float) -> float:
    """Length of the shortest path between two points at distances d1, d2 from
    a circle's centre, `gap` [rad] apart as seen from it, around the circle:
    two tangents and the arc between the tangent points [m]."""
    t1, t2 = np.sqrt(d1**2 - radius**2), np.sqrt(d2**2 - radius**2)
    arc = gap - np.arccos(radius / d1) - np.arccos(radius / d2)
    return t1 + t2 + radius * arc


@pytest.mark.parametrize("z", [0.0, 0.03])
def test_cylinder_planar_closed_form(z: float):
    # Ends in one plane normal to the axis, on either side of it: the helix is
    # a circular arc and the path is the planar shortest path.
    for a1, a2 in [(0.3, 2.9), (-0.5, 2.0), (1.0, 4.0)]:
        p = np.array([0.05 * np.cos(a1), 0.05 * np.sin(a1), z])
        s = np.array([0.035 * np.cos(a2), 0.035 * np.sin(a2), z])
        w = wrap_cylinder(_cylinder(), p, s)
        assert w.status == "mandatory"
        expected = _planar_wrap(0.05, 0.035, a2 - a1, RADIUS)
        assert abs(_total(w, p, s) - expected) <= CLOSED_FORM_TOL
        assert abs(np.hypot(*w.r1[:2]) - RADIUS) <= CLOSED_FORM_TOL
        assert abs(w.r1[2] - z) <= CLOSED_FORM_TOL


def test_sphere_great_circle_closed_form():
    # Ends in a plane through the centre: a great-circle arc.
    rot = Transform.from_xyz((0, 0, 0), (0.4, -0.7, 1.1)).rotation
    for a1, a2 in [(0.2, 3.0), (-0.4, 2.2)]:
        p = rot @ [0.06 * np.cos(a1), 0.06 * np.sin(a1), 0.0]
        s = rot @ [0.03 * np.cos(a2), 0.03 * np.sin(a2), 0.0]
        w = wrap_sphere(_sphere(), p, s)
        assert w.status == "wrapped"
        expected = _planar_wrap(0.06, 0.03, a2 - a1, RADIUS)
        assert abs(_total(w, p, s) - expected) <= CLOSED_FORM_TOL
        assert abs(np.linalg.norm(w.r2) - RADIUS) <= CLOSED_FORM_TOL


def test_statuses():
    cyl, ball = _cylinder(), _sphere()
    inside = np.array([0.01, 0.0, 0.0])
    far = np.array([0.0, 0.06, 0.0])
    assert wrap_cylinder(cyl, inside, far).status == "inside"
    assert wrap_sphere(ball, inside, far).status == "inside"
    # A segment that misses the surface does not wrap.
    miss = (np.array([-0.05, 0.03, 0.0]), np.array([0.05, 0.03, 0.0]))
    assert wrap_cylinder(cyl, *miss).status == "no_wrap"
    assert wrap_sphere(ball, *miss).status == "no_wrap"
    # Crossing the cylinder beyond both ends: no wrap; within them: mandatory.
    across = np.array([-0.05, 0.001, 0.0]), np.array([0.05, -0.001, 0.0])
    assert wrap_cylinder(cyl, *across).status == "mandatory"
    beyond = tuple(v + [0, 0, 0.06] for v in across)
    assert wrap_cylinder(cyl, *beyond).status == "no_wrap"
    # Both ends on the inactive side of a quadrant: forced round the active
    # side although the segment misses the cylinder.
    behind = np.array([-0.05, 0.03, 0.0]), np.array([-0.04, -0.03, 0.0])
    assert wrap_cylinder(cyl, *behind).status == "no_wrap"
    forced = wrap_cylinder(_cylinder((0, 1)), *behind)
    assert forced.status == "wrapped" and forced.r1[0] > 0 and forced.r2[0] > 0
    unwrapped = SegmentWrap.unwrapped("no_wrap")
    assert not unwrapped.wraps and np.isnan(unwrapped.r1).all()


# ---- single segments: gradients --------------------------------------------------------
def _random_segments(obj, rng, n: int, several: bool):
    """n random wrapped segments whose ends lie at least HALF_RADIUS beyond
    the surface (distance to the axis of a cylinder, centre of a sphere)."""
    out = []
    while len(out) < n:
        p, s = rng.uniform(-0.08, 0.08, (2, 3))
        if isinstance(obj, WrapCylinder):
            dist = min(np.hypot(*p[:2]), np.hypot(*s[:2]))
        else:
            dist = min(np.linalg.norm(p), np.linalg.norm(s))
        if dist < RADIUS + HALF_RADIUS:
            continue
        w = wrap_segment(obj, p, s, several_wraps=several)
        if w.wraps:
            out.append((p, s, w))
    return out


def _rows(obj, p, s, several):
    """The batch algorithm behind `obj`'s single-segment function."""
    n = p.shape[0]
    full = {k: np.full(n, v) for k, v in (("axis", obj.wrap_axis), ("sign", obj.wrap_sign))}
    if isinstance(obj, WrapCylinder):
        r, length = np.full(n, obj.radius), np.full(n, obj.length)
        return cylinder_rows(p, s, r, length, full["axis"], full["sign"], several)
    return sphere_rows(p, s, np.full(n, obj.radius), full["axis"], full["sign"])


def _difference_quotients(obj, p, s, h, several):
    """(n, 6) central differences of the segments' lengths along their 6
    coordinates, and (n,) whether their statuses stayed."""
    n = p.shape[0]
    steps = h * np.eye(6)
    ends = np.concatenate(
        [np.repeat(np.c_[p, s], 6, axis=0) + np.tile(sign * steps, (n, 1)) for sign in (1.0, -1.0)]
    )
    out = _rows(obj, ends[:, :3], ends[:, 3:], several)
    wraps = out.status >= 2
    total = np.where(
        wraps,
        np.linalg.norm(ends[:, :3] - out.r1, axis=1)
        + out.length
        + np.linalg.norm(out.r2 - ends[:, 3:], axis=1),
        np.linalg.norm(ends[:, 3:] - ends[:, :3], axis=1),
    )
    plus, minus = total[: 6 * n].reshape(n, 6), total[6 * n :].reshape(n, 6)
    status = out.status.reshape(2, n, 6)
    same = (status == status[:1, :, :1]).all(axis=(0, 2))
    return (plus - minus) / (2 * h), same


@pytest.mark.parametrize(
    "obj",
    [
        _cylinder(),
        _cylinder((0, -1)),
        _cylinder((1, 1)),
        _sphere(),
        _sphere((0, 1)),
        _sphere((2, -1)),
    ],
    ids=["cylinder", "cylinder-x", "cylinder+y", "sphere", "sphere+x", "sphere-z"],
)
@pytest.mark.parametrize("several", [False, True], ids=["one_wrap", "several_wraps"])
def test_segment_gradients_match_finite_differences(obj, several: bool):
    rng = np.random.default_rng(SEED)
    n = 100
    segments = _random_segments(obj, rng, n, several)
    p = np.array([a for a, _, _ in segments])
    s = np.array([b for _, b, _ in segments])
    grad = np.array([np.r_[w.dlength_dp, w.dlength_ds] for _, _, w in segments])
    levels = [
        _difference_quotients(obj, p, s, SEGMENT_FD_STEP / 2**k, several)
        for k in range(SEGMENT_FD_LEVELS)
    ]
    smooth = np.all([same for _, same in levels], axis=0)
    steps = [levels[k][0] - levels[k + 1][0] for k in range(SEGMENT_FD_LEVELS - 1)]
    for finer, coarser in zip(steps[-2:], steps[-3:-1], strict=True):
        smooth &= (np.abs(finer) <= 0.5 * np.abs(coarser) + ROUNDING_FLOOR).all(axis=1)
    richardson = (4.0 * levels[-1][0] - levels[-2][0]) / 3.0
    err = np.abs(richardson - grad).max(axis=1)[smooth]
    print(
        f"\n{type(obj).__name__} {obj.quadrant}: max |gradient - FD| {err.max():.3g} over "
        f"{smooth.sum()} of {n} segments (the others not smooth within the steps)"
    )
    assert smooth.mean() >= MIN_SMOOTH_FRACTION
    assert err.max() <= SEGMENT_FD_TOL


# ---- wrapping.osim against OpenSim -----------------------------------------------------
@cache
def _small():
    model = read_osim(MODEL)
    return model, Skeleton.from_model(model)


def _grid() -> np.ndarray:
    """225 poses: shoulder x elbow over their ranges, the cap coupled."""
    model, _ = _small()
    g = np.meshgrid(np.linspace(-1.5, 1.5, 15), np.linspace(-0.2, 2.4, 15))
    q = np.zeros((g[0].size, len(model.coordinates)))
    q[:, 0], q[:, 1] = g[0].ravel(), g[1].ravel()
    return dependent_values(model, q)


@cache
def _opensim(fd_step: float | None = None) -> dict:
    """OpenSim's values at the grid poses, from a process of its own."""
    if importlib.util.find_spec("opensim") is None:
        pytest.skip("the opensim package is not installed (pip install opensim)")
    import tempfile

    model, _ = _small()
    with tempfile.TemporaryDirectory() as tmp:
        spec = {"coordinates": list(model.coordinate_names), "poses": _grid().tolist()}
        if fd_step:
            spec["fd_step"] = fd_step
        (Path(tmp) / "in.json").write_text(json.dumps(spec))
        subprocess.run(
            [sys.executable, str(WORKER), str(MODEL), f"{tmp}/in.json", f"{tmp}/out.json"],
            check=True,
            capture_output=True,
        )
        return json.loads((Path(tmp) / "out.json").read_text())


def _muscles(*, needing: str | None = None) -> tuple[str, ...]:
    model, _ = _small()
    return tuple(m for m in model.muscle_names if NEEDS.get(m) == needing)


def test_lengths_match_opensim():
    _, skel = _small()
    ref = _opensim()
    names = _muscles()
    geo = path_geometry(skel, _grid(), muscles=names)
    cols = [ref["muscles"].index(m) for m in names]
    err = np.abs(geo.length - np.array(ref["length"])[:, cols])
    worst = names[int(err.max(axis=0).argmax())]
    print(f"\nwrapping.osim l_MT vs OpenSim: max |error| {err.max():.3g} m ({worst})")
    assert err.max() <= OPENSIM_LENGTH_TOL
    # The grid does exercise what it claims: every wrap engages somewhere
    # (both of two_wraps'), and OpenSim's far-side sphere makes behind_ball's
    # length negative at some poses.
    for m, st in geo.wrap_states.items():
        if m != "inactive":
            assert st.wraps.any(axis=0).all(), m
    assert not geo.wrap_states["inactive"].wraps.any()
    assert (geo.length[:, names.index("behind_ball")] < 0).any()


@pytest.mark.parametrize("needing", ITERATIVE)
def test_ellipsoid_and_torus_lengths_match_opensim(needing: str):
    _, skel = _small()
    ref = _opensim()
    names = _muscles(needing=needing)
    geo = path_geometry(skel, _grid(), muscles=names)
    cols = [ref["muscles"].index(m) for m in names]
    err = np.abs(geo.length - np.array(ref["length"])[:, cols])
    print(f"\nwrapping.osim {needing} l_MT vs OpenSim: max |error| {err.max():.3g} m")
    assert err.max() <= ELLIPSOID_LENGTH_TOL


def test_moment_arms_match_opensim_differences():
    model, skel = _small()
    ref = _opensim(OPENSIM_FD_STEP)
    names = _muscles()
    q = _grid()
    geo = path_geometry(skel, q, muscles=names)
    cols = [ref["muscles"].index(m) for m in names]
    theirs = np.array(ref["moment_arm_fd"])[:, cols]
    free = [k for k, c in enumerate(model.coordinate_names) if c != "cap_angle"]
    ours = geo.moment_arm[:, :, free]
    keep = _smooth(skel, q, names, OPENSIM_FD_STEP)[:, :, free]
    err = np.where(keep, np.abs(ours - theirs[:, :, free]), 0.0)
    k, m, c = np.unravel_index(err.argmax(), err.shape)
    print(
        f"\nwrapping.osim moment arms vs OpenSim's -dl/dq: max |error| {err.max():.3g} m "
        f"({names[m]}), {(~keep).sum()} of {keep.size} next to a switch left out"
    )
    assert keep.mean() > 0.9
    assert err.max() <= OPENSIM_FD_TOL, (names[m], q[k], ours[k, m, c], theirs[k, m, free[c]])


def _smooth(skel, q, names, h) -> np.ndarray:
    """(n, n_muscles, n_coord): whether every wrap of the muscle keeps its
    state (wrapped or not, segment, side) over q -+ h along the coordinate
    (the coupled cap moving along), so that a central difference sees a
    smooth length."""
    model = skel.model
    n, nc = q.shape
    out = np.ones((n, len(names), nc), dtype=bool)
    for c in range(nc):
        step = np.zeros(nc)
        step[c] = h
        lo = path_geometry(skel, dependent_values(model, q - step), muscles=names).wrap_states
        hi = path_geometry(skel, dependent_values(model, q + step), muscles=names).wrap_states
        for j, m in enumerate(names):
            if m in lo:
                a, b = lo[m], hi[m]
                same = (a.wraps == b.wraps) & (a.segment == b.segment)
                same &= np.einsum("tki,tki->tk", a.turn, b.turn) >= 0
                out[:, j, c] = same.all(axis=1)
    return out


def test_moment_arms_match_finite_differences_of_own_lengths():
    model, skel = _small()
    names = _muscles()
    q = _grid()
    h = FD_STEP
    geo = path_geometry(skel, q, muscles=names)
    free = [k for k, c in enumerate(model.coordinate_names) if c != "cap_angle"]
    keep = _smooth(skel, q, names, h)
    worst = 0.0
    for c in free:
        step = np.zeros(q.shape[1])
        step[c] = h
        plus = path_geometry(skel, dependent_values(model, q + step), muscles=names).length
        minus = path_geometry(skel, dependent_values(model, q - step), muscles=names).length
        fd = -(plus - minus) / (2 * h)
        err = np.where(keep[:, :, c], np.abs(geo.moment_arm[:, :, c] - fd), 0.0)
        worst = max(worst, err.max())
    print(f"\nwrapping.osim analytic vs FD moment arms: max |error| {worst:.3g} m")
    assert worst <= FD_TOL


# ---- drawing and switches ---------------------------------------------------------------
def test_path_points_draw_the_arcs_on_the_surfaces():
    model, skel = _small()
    q = _grid()
    names = ("over_roll", "over_ball", "two_wraps")
    geo = path_geometry(skel, q, muscles=names)
    paths = path_points(skel, q, muscles=names)
    fk_origin = {}
    drawn = 0
    for t in range(q.shape[0]):
        for j, m in enumerate(names):
            pts = paths[t][j]
            assert pts.ndim == 2 and pts.shape[1] == 3
            if m != "two_wraps":
                # One wrap: the polyline is the measured path. Chords of 2 mm
                # on radii of 25-35 mm fall short of the arcs by less than
                # (2 mm)^2 / (24 R^2) ~ 0.03 %.
                polyline = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
                assert abs(polyline - geo.length[t, j]) <= 3e-4 * geo.length[t, j]
            if geo.wrap_states[m].wraps[t].any():
                assert len(pts) >= len(model.muscle(m).path) + 2
                drawn += 1
        fk_origin[t] = paths[t]
    assert drawn > 50
    # The drawn arcs lie on their surfaces: over_roll's on its cylinder.
    from mrsolve.kinematics.muscle_paths import body_kinematics

    fk = body_kinematics(skel, q, jacobians=False)
    roll = model.wrap_object("elbow_roll")
    b = list(skel.body_frames).index(roll.body)
    for t in np.flatnonzero(geo.wrap_states["over_roll"].wraps[:, 0]):
        rot = fk.rotations[t, b] @ roll.frame.rotation
        org = fk.rotations[t, b] @ roll.frame.translation + fk.origins[t, b]
        local = (paths[t][0][1:-1] - org) @ rot
        np.testing.assert_allclose(np.hypot(local[:, 0], local[:, 1]), roll.radius, atol=1e-12)


def test_switches_are_found_where_wraps_change():
    model, skel = _small()
    q = np.zeros((131, 3))
    q[:, 0] = 0.3
    q[:, 1] = np.linspace(-0.2, 2.4, 131)
    q = dependent_values(model, q)
    names = ("over_ball", "behind_ball", "straight")
    geo = path_geometry(skel, q, muscles=names)
    found = {(s.muscle, s.kind) for s in geo.switches}
    assert ("over_ball", "engage") in found and ("over_ball", "disengage") in found
    assert all(s.muscle != "straight" for s in geo.switches)
    for s in geo.switches:
        st = geo.wrap_states[s.muscle].wraps[:, 0]
        if s.kind in ("engage", "disengage"):
            assert st[s.frame] != st[s.frame - 1]
    # over_ball's sphere engages where its segment grazes the sphere: the
    # length is continuous there, only its slope changes, so what the moment
    # arms do not predict is at most half the change of moment arm times the
    # step; behind_ball's far-side arc (OpenSim's negative length) ends with
    # a jump of about 0.125 m.
    dq = np.abs(np.diff(q, axis=0)).max()
    for s in geo.switches:
        if s.muscle == "over_ball":
            assert abs(s.length_jump) <= 0.5 * np.abs(s.moment_arm_jump).max() * dq
    jumps = [s for s in geo.switches if s.muscle == "behind_ball" and s.kind == "jump"]
    assert jumps and max(abs(s.length_jump) for s in jumps) > 0.1
