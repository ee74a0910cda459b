"""WrapTorus single-segment wrapping (kinematics/wrap_torus.py).

* Against OpenSim 4.6 (in a process of its own): the muscles of
  tests/data/wrap_torus.osim (quadrant all and -x, one or two PathWraps)
  over an elbow sweep
  through forced wraps, a path through the hole that touches nothing, and
  no-wrap (quadrant) poses, their lengths and -dl/dq; and free random
  segments for every quadrant.
* The complex-step gradients against central differences of the function's
  own length.
* Statuses (OpenSim's "wrapped" without tangent points), and the batch
  form against single calls.
"""

from __future__ import annotations

import numpy as np
import pytest
from mrsolve.kinematics.wrap_segment import SegmentWrap
from mrsolve.kinematics.wrap_torus import torus_rows, wrap_torus
from mrsolve.models.model import Transform, WrapTorus
from wrap_cases import (
    SEGMENT_WORKER,
    differences,
    elbow_segments,
    needs_opensim,
    opensim_elbow_lengths,
    path_length,
    quadrant_name,
    random_segments,
    run_opensim,
)

MODEL = "wrap_torus.osim"
# ring_two's second PathWrap never wraps: its length is the torus wrap with
# OpenSim's several-wraps refinement.
MUSCLES = ["ring", "ring_side", "ring_two"]
QUADRANTS = ["all", (0, 1), (1, -1), (2, 1)]
INNER, OUTER = 0.012, 0.04  # random-segment torus [m]

# Path length against OpenSim [m]: the tolerance. OpenSim finds the
# point nearest the centre circle with lmdif to a relative 1e-4 (here the
# root itself); measured: below 3e-6 m.
LENGTH_TOL = 1e-4
# Moment arm against OpenSim's -dl/dq from central differences of its own
# lengths [m] (the tolerance), step MA_STEP [rad].
MOMENT_ARM_TOL = 1e-3
MA_STEP = 1e-4
# Complex-step gradients against central differences of the same function
# [-], Richardson-extrapolated from steps FD_STEP and FD_STEP / 4 (their
# h^2 errors cancel): lengths ~0.3 m, so rounding ~2e-16 * 0.3 / 1e-7 =
# 6e-10. Where the two quotients differ by more than ROUGH_TOL (far beyond an
# h^2 error), the several-wraps refinement changed its number of slides
# within the step: a kink, skipped (an h^2 error here is below 1e-6).
FD_STEP = 4e-7
FD_TOL = 1e-8
ROUGH_TOL = 1e-5
# The same geometry in real and in complex (complex-step) arithmetic [m].
GEOMETRY_TOL = 1e-12


def torus(quadrant="all") -> WrapTorus:
    return WrapTorus(
        "ring", "ground", Transform(), quadrant=quadrant, inner_radius=INNER, outer_radius=OUTER
    )


def tangent_points(w) -> bool:
    return w.status == "wrapped" and not np.isnan(w.r1).any()


# ---- against OpenSim -------------------------------------------------------------


@needs_opensim
def test_elbow_lengths_and_moment_arms_match_opensim(tmp_path):
    sweep = np.linspace(-2.5, 2.5, 101)
    theta = np.r_[sweep, sweep - MA_STEP, sweep + MA_STEP]
    ref = opensim_elbow_lengths(MODEL, theta, tmp_path)
    n = sweep.size
    kinds = set()
    for name in MUSCLES:
        seg = elbow_segments(MODEL, name, theta)
        wraps = [
            wrap_torus(seg.obj, p, s, several_wraps=seg.several_wraps)
            for p, s in zip(seg.p, seg.s, strict=True)
        ]
        mine = np.array([path_length(p, s, w) for p, s, w in zip(seg.p, seg.s, wraps, strict=True)])
        assert np.abs(mine - ref[name]).max() < LENGTH_TOL, name
        kinds |= {"touches" if tangent_points(w) else w.status for w in wraps[:n]}
        straight = seg.s[:n] - seg.p[:n]
        unit = straight / np.linalg.norm(straight, axis=1, keepdims=True)
        grad = np.array(
            [w.dlength_ds if tangent_points(w) else u for w, u in zip(wraps[:n], unit, strict=True)]
        )
        dl = np.einsum("ni,ni->n", grad, seg.ds_dtheta[:n])
        fd = (ref[name][2 * n :] - ref[name][n : 2 * n]) / (2.0 * MA_STEP)
        # Away from where the path starts or stops touching the tube (kinks).
        same = np.array(
            [
                tangent_points(wraps[k])
                == tangent_points(wraps[n + k])
                == tangent_points(wraps[2 * n + k])
                for k in range(n)
            ]
        )
        assert same.sum() > 0.9 * n
        assert np.abs(dl - fd)[same].max() < MOMENT_ARM_TOL, name
    # Forced wraps, OpenSim's "wrapped" without tangent points, no wrap.
    assert kinds == {"touches", "wrapped", "no_wrap"}


@needs_opensim
def test_random_segments_match_opensim(tmp_path):
    rng = np.random.default_rng(2)
    # Mostly along the torus axis, through and around the hole.
    d = rng.normal(size=(80, 3)) * [0.5, 0.5, 1.0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    off = rng.normal(size=(80, 3)) * [0.03, 0.03, 0.01]
    p = off + rng.uniform(0.05, 0.15, (80, 1)) * d
    s = off - rng.uniform(0.05, 0.15, (80, 1)) * d
    jobs = [
        {
            "object": {"type": "torus", "inner_radius": INNER, "outer_radius": OUTER},
            "quadrant": quadrant_name(q),
            "p": p.tolist(),
            "s": s.tolist(),
        }
        for q in QUADRANTS
    ]
    answers = run_opensim(SEGMENT_WORKER, [], jobs, tmp_path, "torus")
    touching = 0
    for q, ref in zip(QUADRANTS, answers, strict=True):
        wraps = [wrap_torus(torus(q), a, b) for a, b in zip(p, s, strict=True)]
        mine = np.array([path_length(a, b, w) for a, b, w in zip(p, s, wraps, strict=True)])
        theirs = np.array([r["length"] for r in ref])
        assert np.abs(mine - theirs).max() < LENGTH_TOL, q
        np.testing.assert_array_equal(
            [len(r["points"]) > 2 for r in ref], [tangent_points(w) for w in wraps]
        )
        for w, r in zip(wraps, ref, strict=True):
            if tangent_points(w):
                assert np.abs(w.r1 - r["points"][1]).max() < LENGTH_TOL
                assert np.abs(w.r2 - r["points"][2]).max() < LENGTH_TOL
                touching += 1
    assert touching > 100


# ---- derivatives, statuses, geometry -----------------------------------------------


@pytest.mark.parametrize("several_wraps", [False, True])
@pytest.mark.parametrize("quadrant", QUADRANTS, ids=quadrant_name)
def test_gradients_match_central_differences(quadrant, several_wraps):
    obj = torus(quadrant)
    p, s = random_segments(np.random.default_rng(4), 30, 0.02, (0.05, 0.15))
    wraps = [wrap_torus(obj, a, b, several_wraps=several_wraps) for a, b in zip(p, s, strict=True)]
    keep = np.array([tangent_points(w) for w in wraps])

    def wrap_many(a, b):
        n = a.shape[0]
        rows = torus_rows(
            a,
            b,
            np.full(n, INNER),
            np.full(n, OUTER),
            np.full(n, obj.wrap_axis),
            np.full(n, obj.wrap_sign),
            several_wraps,
        )
        return [_segment(rows, i) for i in range(n)]

    fd = differences(wrap_many, p[keep], s[keep], FD_STEP)
    analytic = np.array(
        [np.r_[w.dlength_dp, w.dlength_ds] for w, k in zip(wraps, keep, strict=True) if k]
    )
    rough = fd.rough(ROUGH_TOL)
    assert (~rough).sum() >= 8
    assert rough.sum() == 0 or several_wraps
    assert np.abs(analytic - fd.extrapolated)[~rough].max() < FD_TOL


def _segment(rows, i: int) -> SegmentWrap:
    """Row i of torus_rows as a SegmentWrap (no gradients)."""
    if rows.status[i] < 2 or np.isnan(rows.r1[i]).any():
        return SegmentWrap.unwrapped("wrapped" if rows.status[i] == 2 else "no_wrap")
    nan = np.full(3, np.nan)
    return SegmentWrap(
        "wrapped", rows.r1[i], rows.r2[i], float(rows.length[i]), np.zeros((0, 3)), nan, nan
    )


def test_statuses():
    obj = torus()
    # Straight through the middle of the hole, along the axis: the local
    # cylinder (quadrant +x, on the hole's side) does not wrap, yet
    # OpenSim's torus answers "wrapped", without tangent points.
    through = wrap_torus(obj, np.array([0.001, 0.002, 0.1]), np.array([-0.002, 0.0, -0.1]))
    assert through.status == "wrapped" and np.isnan(through.r1).all() and through.length == 0.0
    # Outside the ring: forced round the inside of the tube.
    outside = wrap_torus(obj, np.array([0.07, 0.0, 0.1]), np.array([0.07, 0.01, -0.1]))
    assert tangent_points(outside) and outside.length > 0
    # A quadrant with no line point near the circle on its side: no wrap.
    p, s = np.array([0.07, 0.0, 0.1]), np.array([0.07, 0.01, -0.1])
    assert wrap_torus(torus((0, -1)), p, s).status == "no_wrap"
    assert tangent_points(wrap_torus(torus((0, 1)), p, s))


def test_batch_rows_equal_single_calls():
    obj = torus((1, -1))
    p, s = random_segments(np.random.default_rng(3), 25, 0.02, (0.05, 0.15))
    n = p.shape[0]
    rows = torus_rows(
        p, s, np.full(n, INNER), np.full(n, OUTER), np.full(n, 1), np.full(n, -1), False
    )
    for i, (a, b) in enumerate(zip(p, s, strict=True)):
        w = wrap_torus(obj, a, b)
        if tangent_points(w):
            np.testing.assert_allclose(rows.r1[i], w.r1, rtol=0, atol=GEOMETRY_TOL)
            assert rows.length[i] == pytest.approx(w.length, abs=GEOMETRY_TOL)
            # The drawn path runs from r1 to r2, a polyline no longer than the helix.
            pts = rows.surface_points(i)
            np.testing.assert_allclose(pts[[0, -1]], [w.r1, w.r2], rtol=0, atol=GEOMETRY_TOL)
            drawn = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
            assert drawn <= w.length + GEOMETRY_TOL
        else:
            assert np.isnan(rows.r1[i]).all()
