"""What the ellipsoid and torus wrapping tests share: the hand-written elbow
models (tests/data/wrap_ellipsoid.osim, wrap_torus.osim), random segments,
OpenSim 4.6 run in processes of their own, and the central differences of a
wrapped segment's length."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.muscle_paths import body_kinematics
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.models.model import ConditionalPathPoint, Model, MovingPathPoint
from mrsolve.models.osim import read_osim

HERE = Path(__file__).parent
DATA = HERE / "data"
MODEL_WORKER = HERE / "opensim_worker.py"
SEGMENT_WORKER = HERE / "opensim_segment_worker.py"

needs_opensim = pytest.mark.skipif(
    importlib.util.find_spec("opensim") is None,
    reason="the opensim package (4.6) is not installed: no OpenSim to compare with",
)

# The elbow models turn about ground z through the origin (see their headers).
JOINT_AXIS = np.array([0.0, 0.0, 1.0])


@cache
def elbow(name: str) -> tuple[Model, Skeleton]:
    model = read_osim(DATA / name)
    return model, Skeleton.from_model(model)


@dataclass(frozen=True)
class ElbowSegments:
    """A two-point muscle of an elbow model at angles `theta` (n,) [rad], in
    its (first) wrap object's frame: ends p, s (n, 3) [m] and ds/dtheta
    (n, 3) [m/rad] (the origin is on ground: dp/dtheta = 0); whether the
    path has several PathWraps."""

    theta: np.ndarray
    p: np.ndarray
    s: np.ndarray
    ds_dtheta: np.ndarray
    obj: object
    method: str
    several_wraps: bool


def fixed_points(skel: Skeleton, q: np.ndarray, muscle: str, kinematics=None) -> np.ndarray:
    """(n, P, 3) a muscle's path points in ground at poses q, before any
    wrapping (the models here have fixed PathPoints only) [m]."""
    fk = kinematics if kinematics is not None else body_kinematics(skel, q, jacobians=False)
    bodies = list(skel.body_frames)
    out = []
    for point in skel.model.muscle(muscle).path:
        assert not isinstance(point, ConditionalPathPoint | MovingPathPoint), point
        b = bodies.index(point.body)
        out.append(fk.rotations[:, b] @ np.asarray(point.location) + fk.origins[:, b])
    return np.stack(out, axis=1)


def elbow_segments(model_name: str, muscle: str, theta: np.ndarray) -> ElbowSegments:
    model, skel = elbow(model_name)
    q = np.asarray(theta, dtype=float).reshape(-1, 1)
    m = model.muscle(muscle)
    wrap = m.wraps[0]
    obj = next(o for o in model.wrap_objects if o.name == wrap.wrap_object)
    assert obj.body == "ground", "the elbow models' wrap objects are on ground"
    x = fixed_points(skel, q, muscle)  # (n, 2, 3) in ground
    rot, origin = obj.frame.rotation, obj.frame.translation
    to_frame = lambda v: (v - origin) @ rot  # noqa: E731  (R^T (v - o), row-wise)
    ds = np.cross(JOINT_AXIS, x[:, 1]) @ rot
    return ElbowSegments(
        q[:, 0], to_frame(x[:, 0]), to_frame(x[:, 1]), ds, obj, wrap.method, len(m.wraps) > 1
    )


def random_segments(rng, n: int, near: float, far: tuple[float, float]):
    """n segments through a region of size `near` about the origin, ends at
    distances `far` (min, max) from it in opposite directions [m]."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    off = rng.normal(size=(n, 3)) * near
    p = off + rng.uniform(*far, size=(n, 1)) * d
    s = off - rng.uniform(*far, size=(n, 1)) * d
    return p, s


def path_length(p, s, w) -> float:
    """The wrapped segment's length |p - r1| + arc + |r2 - s|, or |p - s|
    without tangent points [m]."""
    if w.status in ("wrapped", "mandatory") and not np.isnan(w.r1).any():
        return float(np.linalg.norm(p - w.r1) + w.length + np.linalg.norm(w.r2 - s))
    return float(np.linalg.norm(p - s))


@dataclass(frozen=True)
class Differences:
    """Central differences of wrapped segments' lengths |p - r1| + arc +
    |r2 - s| w.r.t. p then s, with steps h and h / 4.

    Attributes:
        coarse, fine: (n, 6) the two difference quotients [-].
        counts: (n, 12) surface point counts at the perturbations with step
            h (the ellipsoid's polyline gains or loses a segment within the
            step where they differ).
    """

    coarse: np.ndarray
    fine: np.ndarray
    counts: np.ndarray

    def same_counts(self, own: np.ndarray) -> np.ndarray:
        """(n,) whether every perturbation has the segment's own count."""
        return np.all(self.counts == np.asarray(own)[:, None], axis=1)

    @property
    def extrapolated(self) -> np.ndarray:
        """Richardson's combination: the h^2 errors cancel."""
        return self.fine + (self.fine - self.coarse) / 15.0

    def rough(self, tol: float) -> np.ndarray:
        """(n,) where the two quotients disagree by more than `tol`: a jump or
        kink of the length within the step."""
        return np.abs(self.coarse - self.fine).max(axis=1) > tol


def differences(wrap_many, p: np.ndarray, s: np.ndarray, step: float) -> Differences:
    """:class:`Differences` of segments p, s (n, 3) [m], all perturbations
    wrapped in one call of ``wrap_many(P, S) -> [SegmentWrap]``."""
    n = p.shape[0]
    delta = np.zeros((2, 6, 2, 6))  # step size, direction, sign, (dp, ds)
    for i, h in enumerate((step, step / 4.0)):
        for k in range(6):
            delta[i, k, 0, k], delta[i, k, 1, k] = h, -h
    moved_p = p[:, None, None, None, :] + delta[None, ..., :3]
    moved_s = s[:, None, None, None, :] + delta[None, ..., 3:]
    flat_p, flat_s = moved_p.reshape(-1, 3), moved_s.reshape(-1, 3)
    wraps = wrap_many(flat_p, flat_s)
    lengths = np.array(
        [path_length(a, b, w) for a, b, w in zip(flat_p, flat_s, wraps, strict=True)]
    ).reshape(n, 2, 6, 2)
    counts = np.array([len(w.surface_points) for w in wraps]).reshape(n, 2, 12)[:, 0]
    quotients = (lengths[..., 0] - lengths[..., 1]) / (2.0 * np.array([step, step / 4.0]))[:, None]
    return Differences(quotients[:, 0], quotients[:, 1], counts)


def run_opensim(script: Path, args: list, payload, tmp_path: Path, tag: str):
    """Run an OpenSim worker script on `payload` (JSON) in a fresh process;
    its JSON answer."""
    src, dst = tmp_path / f"{tag}_in.json", tmp_path / f"{tag}_out.json"
    src.write_text(json.dumps(payload))
    done = subprocess.run(
        [sys.executable, str(script), *map(str, args), str(src), str(dst)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"{script.name} failed:\n{done.stderr[-3000:]}"
    return json.loads(dst.read_text())


def opensim_elbow_lengths(model_name: str, theta: np.ndarray, tmp_path: Path) -> dict:
    """OpenSim's muscle lengths of an elbow model at angles `theta`: muscle
    name -> (n,) [m]."""
    poses = {"coordinates": ["elbow_angle"], "poses": [[float(t)] for t in theta]}
    out = run_opensim(MODEL_WORKER, [DATA / model_name], poses, tmp_path, model_name)
    lengths = np.array(out["length"])
    return {m: lengths[:, i] for i, m in enumerate(out["muscles"])}


def quadrant_name(quadrant) -> str:
    """OpenSim's spelling of a quadrant ("all", (0, 1) -> "+x", ...)."""
    if quadrant == "all":
        return "all"
    axis, sign = quadrant
    return ("+" if sign > 0 else "-") + "xyz"[axis]
