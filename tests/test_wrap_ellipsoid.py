"""WrapEllipsoid single-segment wrapping (kinematics/wrap_ellipsoid.py).

* Against OpenSim 4.6 (in a process of its own): the muscles of
  tests/data/wrap_ellipsoid.osim (three methods, quadrant all and +x) over
  an elbow sweep through no-wrap, wrap and mirrored (quadrant) poses, their
  lengths and -dl/dq; and free random segments for every method and
  quadrant.
* arm26's BIClong (its one PathWrap over the ellipsoid BIClonghh, quadrant
  -y) against OpenSim's muscle_tendon_length.sto, without OpenSim.
* The analytic dlength_dp/ds against central differences of the function's
  own length, where that length is smooth.
* Properties: tangent points on the surface and tangent to the lines from p
  and s, everything in one plane, the arc the length of its polyline, and
  the polyline's 1 mm segment count (where the length jumps a little).
"""

from __future__ import annotations

import numpy as np
import pytest
from mrsolve.kinematics.muscle_paths import body_kinematics
from mrsolve.kinematics.pipeline import load_motion
from mrsolve.kinematics.storage import read_table
from mrsolve.kinematics.wrap_ellipsoid import (
    ELLIPSOID_METHODS,
    wrap_ellipsoid,
    wrap_ellipsoid_batch,
)
from mrsolve.models.model import Transform, WrapEllipsoid
from shared_data import DATA, needs_data
from wrap_cases import (
    SEGMENT_WORKER,
    differences,
    elbow_segments,
    fixed_points,
    needs_opensim,
    opensim_elbow_lengths,
    path_length,
    quadrant_name,
    random_segments,
    run_opensim,
)

MODEL = "wrap_ellipsoid.osim"
MUSCLES = [f"{w}_{m}" for w in ("egg", "egg_side") for m in ELLIPSOID_METHODS]
QUADRANTS = ["all", (0, 1), (1, -1), (2, 1)]
RADII = np.array([0.04, 0.025, 0.03])  # random-segment ellipsoid [m]
# A long thin one too, where OpenSim's tangent-point iteration from c1 often
# ends at the farther of the two tangent points (wrapping.osim's egg) [m].
LONG_RADII = np.array([0.02, 0.05, 0.025])

# Path length against OpenSim [m]: the tolerance. OpenSim stops its
# tangent-point iteration at a sum of squared (scaled) residuals of 1e-8,
# here solved exactly; measured: below 4e-6 m on random segments, 2e-9 m on
# arm26.
LENGTH_TOL = 1e-4
# Moment arm against OpenSim's -dl/dq from central differences of its own
# lengths [m]: the tolerance. OpenSim's polyline changes its segment
# count (and its length by ~1e-7 m) as the tangent points move, which a
# step of MA_STEP turns into ~1e-4 m of noise in the difference quotient.
MOMENT_ARM_TOL = 1e-3
MA_STEP = 1e-3  # [rad]
# Analytic derivatives against central differences of the same function [-],
# Richardson-extrapolated from steps FD_STEP and FD_STEP / 4 (their h^2
# errors cancel): lengths ~0.2 m, so rounding ~2e-16 * 0.2 / 1e-7 = 4e-10.
# Measured: below 4e-9.
FD_STEP = 4e-7
FD_TOL = 1e-8
# Skipped: where a polyline segment count changes within the step (a jump
# of ~5e-8 m, see POLYLINE_JUMP_TOL), and where the two difference quotients
# disagree by more than ROUGH_TOL, far beyond an h^2 error (~1e-6 at these
# curvatures): a jump or kink of the length within the step. The hybrid
# method's fan samples 298 chord points' closest surface points; one that
# passes near a principal plane inside the ellipsoid (where its closest
# point flips side) bends the length within micrometres. At most MAX_ROUGH
# of the random hybrid segments may be that rough (measured: 0 of 124 here,
# 2 of 114 on another draw),
# none for the other methods.
ROUGH_TOL = 1e-5
MAX_ROUGH = 0.05
# Geometric properties (scaled or SI values computed in double precision).
GEOMETRY_TOL = 1e-9
# Where the polyline gains a segment the length jumps by its discretization
# error's change: for 1 mm steps on radii of ~2 cm, below ~1e-6 m.
POLYLINE_JUMP_TOL = 1e-6


def ellipsoid(quadrant="all", radii=RADII) -> WrapEllipsoid:
    return WrapEllipsoid("egg", "ground", Transform(), quadrant=quadrant, dimensions=radii)


# ---- against OpenSim -------------------------------------------------------------


@pytest.fixture(scope="module")
def sweep():
    """Elbow angles through the whole range, densest where the path wraps."""
    return np.unique(np.r_[np.linspace(-2.5, 2.5, 26), np.linspace(0.0, 1.4, 71)])


@needs_opensim
def test_elbow_lengths_and_moment_arms_match_opensim(sweep, tmp_path):
    theta = np.r_[sweep, sweep - MA_STEP, sweep + MA_STEP]
    ref = opensim_elbow_lengths(MODEL, theta, tmp_path)
    n = sweep.size
    seen = set()
    for name in MUSCLES:
        seg = elbow_segments(MODEL, name, theta)
        wraps = wrap_ellipsoid_batch(seg.obj, seg.p, seg.s, seg.method)
        mine = np.array([path_length(p, s, w) for p, s, w in zip(seg.p, seg.s, wraps, strict=True)])
        assert np.abs(mine - ref[name]).max() < LENGTH_TOL, name
        seen |= {w.status for w in wraps[:n]}
        # The shape of l(q): central differences of both lengths.
        fd = (ref[name][2 * n :] - ref[name][n : 2 * n]) / (2.0 * MA_STEP)
        fd_mine = (mine[2 * n :] - mine[n : 2 * n]) / (2.0 * MA_STEP)
        assert np.abs(fd_mine - fd).max() < MOMENT_ARM_TOL, name
        # The analytic dl/dq = dlength_ds . ds/dq (p is on ground; without a
        # wrap, the straight segment's), where l is smooth over the step
        # (not at the wrap's onset, a kink, nor near its mirroring or a
        # switch of c1's side, jumps).
        straight = seg.s[:n] - seg.p[:n]
        unit = straight / np.linalg.norm(straight, axis=1, keepdims=True)
        grad = np.array(
            [
                w.dlength_ds if w.status == "mandatory" else u
                for w, u in zip(wraps[:n], unit, strict=True)
            ]
        )
        dl = np.einsum("ni,ni->n", grad, seg.ds_dtheta[:n])
        smooth = np.abs(dl - fd_mine) < 0.1 * MOMENT_ARM_TOL
        assert smooth.sum() > 0.9 * n
        assert np.abs(dl - fd)[smooth].max() < MOMENT_ARM_TOL, name
    assert seen == {"no_wrap", "mandatory"}


def _opensim_random_jobs(p, s):
    jobs, keys = [], []
    for radii in (RADII, LONG_RADII):
        for method in ELLIPSOID_METHODS:
            for q in QUADRANTS:
                jobs.append(
                    {
                        "object": {"type": "ellipsoid", "dimensions": radii.tolist()},
                        "quadrant": quadrant_name(q),
                        "method": method,
                        "p": p.tolist(),
                        "s": s.tolist(),
                    }
                )
                keys.append((radii, method, q))
    return jobs, keys


@needs_opensim
def test_random_segments_match_opensim(tmp_path):
    p, s = random_segments(np.random.default_rng(7), 80, 0.02, (0.05, 0.12))
    jobs, keys = _opensim_random_jobs(p, s)
    answers = run_opensim(SEGMENT_WORKER, [], jobs, tmp_path, "ellipsoid")
    mirrored = 0
    for (radii, method, q), ref in zip(keys, answers, strict=True):
        obj = ellipsoid(q, radii)
        wraps = wrap_ellipsoid_batch(obj, p, s, method)
        mine = np.array([path_length(a, b, w) for a, b, w in zip(p, s, wraps, strict=True)])
        theirs = np.array([r["length"] for r in ref])
        # OpenSim's polyline turns NaN where the wrapping plane meets the
        # axis it draws from outside the ellipsoid; so does this one.
        np.testing.assert_array_equal(np.isnan(mine), np.isnan(theirs))
        ok = ~np.isnan(theirs)
        assert np.abs(mine - theirs)[ok].max() < LENGTH_TOL, (radii, method, q)
        wrapped = np.array([len(r["points"]) > 2 for r in ref])
        np.testing.assert_array_equal(wrapped, [w.status == "mandatory" for w in wraps])
        for w, r in zip(wraps, ref, strict=True):
            if w.status == "mandatory" and np.isfinite(w.length):
                assert np.abs(w.r1 - r["points"][1]).max() < LENGTH_TOL
                assert np.abs(w.r2 - r["points"][2]).max() < LENGTH_TOL
        if q != "all":
            free = wrap_ellipsoid_batch(ellipsoid("all", radii), p, s, method)
            mirrored += sum(
                abs(a.length - b.length) > LENGTH_TOL
                for a, b in zip(wraps, free, strict=True)
                if a.status == "mandatory"
            )
    assert mirrored > 20  # the quadrants did change paths


@needs_data
def test_arm26_biclong_matches_opensim_reference():
    base = DATA / "arm26"
    motion = load_motion(base / "arm26.osim", base / "arm26_InverseKinematics.mot")
    ref = read_table(base / "reference_opensim" / "muscle_tendon_length.sto")
    model, skel, q = motion.model, motion.skeleton, motion.q
    muscle = model.muscle("BIClong")
    (wrap,) = muscle.wraps
    obj = next(o for o in model.wrap_objects if o.name == wrap.wrap_object)
    assert isinstance(obj, WrapEllipsoid) and obj.quadrant == (1, -1)
    fk = body_kinematics(skel, q, jacobians=False)
    x = fixed_points(skel, q, "BIClong", fk)
    b = list(skel.body_frames).index(obj.body)
    rot = fk.rotations[:, b] @ obj.frame.rotation
    origin = fk.rotations[:, b] @ obj.frame.translation + fk.origins[:, b]
    i, j = wrap.range[0] - 1, wrap.range[1] - 1  # the one segment in range
    assert j == i + 1
    p = np.einsum("nji,nj->ni", rot, x[:, i] - origin)
    s = np.einsum("nji,nj->ni", rot, x[:, j] - origin)
    wraps = wrap_ellipsoid_batch(obj, p, s, wrap.method)
    pieces = np.linalg.norm(np.diff(x, axis=1), axis=-1)
    wrapped = np.array([path_length(a, c, w) for a, c, w in zip(p, s, wraps, strict=True)])
    length = pieces.sum(axis=1) - pieces[:, i] + wrapped
    expected = ref.data[:, ref.index("BIClong")]
    assert all(w.status == "mandatory" for w in wraps)
    assert np.abs(length - expected).max() < LENGTH_TOL
    # The wrap matters: the straight path is millimetres off.
    assert np.abs(pieces.sum(axis=1) - expected).max() > 10 * LENGTH_TOL


# ---- derivatives -------------------------------------------------------------------


@pytest.mark.parametrize("method", ELLIPSOID_METHODS)
@pytest.mark.parametrize("quadrant", QUADRANTS, ids=quadrant_name)
def test_gradients_match_central_differences(method, quadrant):
    obj = ellipsoid(quadrant)
    p, s = random_segments(np.random.default_rng(11), 40, 0.02, (0.05, 0.12))
    wraps = wrap_ellipsoid_batch(obj, p, s, method)
    keep = np.array([w.status == "mandatory" and np.isfinite(w.length) for w in wraps])
    # The point's own polyline count must also match its perturbations'.
    own = np.array([len(w.surface_points) for w, k in zip(wraps, keep, strict=True) if k])
    fd = differences(
        lambda a, b: wrap_ellipsoid_batch(obj, a, b, method), p[keep], s[keep], FD_STEP
    )
    analytic = np.array(
        [np.r_[w.dlength_dp, w.dlength_ds] for w, k in zip(wraps, keep, strict=True) if k]
    )
    counts_ok = fd.same_counts(own)
    rough = fd.rough(ROUGH_TOL) & counts_ok
    check = counts_ok & ~rough
    assert check.sum() >= 15
    assert rough.sum() <= (MAX_ROUGH * counts_ok.sum() if method == "hybrid" else 0)
    assert np.abs(analytic - fd.extrapolated)[check].max() < FD_TOL


def test_unwrapped_segments():
    obj = ellipsoid()
    outside = np.array([0.1, 0.0, 0.0])
    # An end inside: no wrap, "inside".
    assert wrap_ellipsoid(obj, np.array([0.01, 0.0, 0.0]), outside, "hybrid").status == "inside"
    # A segment that misses, and one whose ends lie in the same direction.
    assert wrap_ellipsoid(obj, outside, np.array([0.1, 0.1, 0.0]), "hybrid").status == "no_wrap"
    same_ray = wrap_ellipsoid(obj, outside, 2 * outside, "midpoint")
    assert same_ray.status == "no_wrap"
    assert np.isnan(same_ray.r1).all() and same_ray.length == 0.0
    assert same_ray.surface_points.shape == (0, 3)
    # Crossing but stopping inside: no wrap.
    assert wrap_ellipsoid(obj, outside, np.array([0.0, 0.0, 0.0]), "axial").status == "inside"
    with pytest.raises(ValueError, match="method"):
        wrap_ellipsoid(obj, outside, -outside, "geodesic")


def test_end_on_the_surface_is_its_own_tangent_point():
    obj = ellipsoid()
    p = np.array([RADII[0], 0.0, 0.0])  # on the surface
    s = np.array([-0.1, 0.01, 0.005])
    w = wrap_ellipsoid(obj, p * 1.00001, s, "hybrid")  # within OpenSim's 1e-4 of it
    assert w.status == "mandatory"
    np.testing.assert_array_equal(w.r1, p * 1.00001)


@pytest.mark.parametrize("method", ELLIPSOID_METHODS)
def test_tangent_points_plane_and_polyline(method):
    obj = ellipsoid((2, 1))
    p, s = random_segments(np.random.default_rng(5), 30, 0.02, (0.05, 0.12))
    for a, b, w in zip(p, s, wrap_ellipsoid_batch(obj, p, s, method), strict=True):
        if w.status != "mandatory" or not np.isfinite(w.length):
            continue
        for r, x in ((w.r1, a), (w.r2, b)):
            # On the surface, and the line from the end point touches it
            # there: (x - r) is normal to the surface normal r / radii^2.
            assert abs(np.sum((r / RADII) ** 2) - 1.0) < GEOMETRY_TOL * 1e3
            normal = r / RADII**2
            assert abs(normal @ (x - r)) < GEOMETRY_TOL * np.linalg.norm(normal)
        pts = w.surface_points
        normal = np.cross(a - b, a - w.r1)
        normal /= np.linalg.norm(normal)
        assert np.abs((pts - a) @ normal).max() < GEOMETRY_TOL
        assert np.abs(np.sum((pts / RADII) ** 2, axis=1) - 1.0).max() < 1e-3
        np.testing.assert_allclose(pts[[0, -1]], [w.r1, w.r2])
        arc = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
        assert abs(arc - w.length) < GEOMETRY_TOL
        chord = np.linalg.norm(w.r1 - w.r2)
        expected = 1 if chord < 1e-3 else min(int(chord / 1e-3), 499)
        assert len(pts) == expected + 1


def test_polyline_count_jump_is_small():
    """Sliding s along a line, the polyline gains segments one by one as
    |r1 - r2| passes whole millimetres: there the length jumps by the
    change of the polyline's error, at most POLYLINE_JUMP_TOL."""
    obj = ellipsoid()
    p = np.array([0.09, 0.03, 0.004])
    s0, ds = np.array([-0.09, 0.02, -0.003]), np.array([0.0, -1.0, 0.2])
    steps = np.linspace(0.0, 0.03, 3001)  # 10 um apart
    s = s0 + steps[:, None] * ds
    wraps = wrap_ellipsoid_batch(obj, np.tile(p, (steps.size, 1)), s, "midpoint")
    assert all(w.status == "mandatory" for w in wraps)
    lengths = np.array([path_length(p, b, w) for b, w in zip(s, wraps, strict=True)])
    counts = np.array([len(w.surface_points) for w in wraps])
    jumps = np.flatnonzero(np.diff(counts) != 0)
    assert 5 <= jumps.size
    # Each increment against the mean of its neighbours: the jump, less the trend.
    d = np.diff(lengths)
    excess = np.abs(d[1:-1] - 0.5 * (d[:-2] + d[2:]))
    k = np.arange(1, d.size - 1)
    at_jump = np.isin(k, jumps)
    near_jump = np.isin(k, np.r_[jumps - 1, jumps, jumps + 1])
    assert excess[at_jump].max() < POLYLINE_JUMP_TOL
    assert excess[~near_jump].max() < 0.01 * excess[at_jump].min()  # smooth in between


def test_batch_equals_single_calls():
    obj = ellipsoid((0, -1))
    p, s = random_segments(np.random.default_rng(3), 70, 0.02, (0.05, 0.12))  # > one chunk
    batch = wrap_ellipsoid_batch(obj, p, s, "hybrid")
    for a, b, w in zip(p, s, batch, strict=True):
        one = wrap_ellipsoid(obj, a, b, "hybrid")
        assert one.status == w.status
        np.testing.assert_allclose(one.r1, w.r1, rtol=0, atol=1e-15)
        np.testing.assert_allclose(one.dlength_dp, w.dlength_dp, rtol=0, atol=1e-12)
