"""What a scene shows, recomputed from a solve's result: the model and
motion named by its summary, the poses the solve used (the motion's
coordinates through :func:`mrsolve.kinematics.pipeline.coordinate_splines`,
low-passed at the problem's cutoff, at the solve's times or resampled), the
muscle paths, the activations and forces of its tables, and the ground
reaction forces."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mrsolve.kinematics.external_loads import read_external_loads
from mrsolve.kinematics.inverse_dynamics import AppliedLoad, applied_loads
from mrsolve.kinematics.muscle_paths import body_kinematics, path_points
from mrsolve.kinematics.pipeline import Motion, coordinate_splines, load_motion
from mrsolve.models.convert import cached_conversion
from mrsolve.models.exceptions import DataFileError

__all__ = ["SceneInputs", "scene_inputs"]


@dataclass(frozen=True, eq=False)
class SceneInputs:
    """Everything the scene shows, at the frame times.

    Attributes:
        result: The solve's output (:class:`mrsolve.ocp.output.Result`).
        motion: Model and motion.
        mesh_dir: Folder of the converted STL meshes.
        times: (n,) frame times [s].
        q: (n, n_coord) coordinates [rad or m].
        rotations, origins: Body poses in ground, (n, B, 3, 3) and (n, B, 3).
        points: Per frame, per model muscle, its (P_i, 3) path points [m].
        activation: (n, M_model) activations, NaN for muscles not solved.
        normalized_force: (n, M_model) F_T / F_M0, NaN where unknown.
        loads: Ground reaction forces at the frame times.
        seconds: Time spent per step [s].
    """

    result: object
    motion: Motion
    mesh_dir: Path
    times: np.ndarray
    q: np.ndarray
    rotations: np.ndarray
    origins: np.ndarray
    points: list[list[np.ndarray]]
    activation: np.ndarray
    normalized_force: np.ndarray
    loads: tuple[AppliedLoad, ...]
    seconds: dict[str, float] = field(default_factory=dict)


def _resample(table, times: np.ndarray) -> np.ndarray:
    if table.times.size == times.size and np.allclose(table.times, times, atol=1e-9):
        return table.data
    return np.column_stack([np.interp(times, table.times, c) for c in table.data.T])


def scene_inputs(result, frames: int | None = None) -> SceneInputs:
    """Load the model and motion of `result` and compute the poses, muscle
    paths and loads at its times (or at `frames` evenly spaced times over
    them)."""
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    spec = result.spec()
    for key in ("model", "motion"):
        if not Path(getattr(spec, key)).is_file():
            raise DataFileError(
                getattr(spec, key),
                f"not found (the {key} named by {result.folder / 'summary.json'})",
            )
    motion = load_motion(spec.model, spec.motion, ignore_unsupported=spec.ignore_unsupported)
    conv = cached_conversion(spec.model)
    seconds["load"] = time.perf_counter() - started
    t = time.perf_counter()
    times = result.times
    if frames is not None:
        if frames < 2:
            raise DataFileError(str(result.folder), f"frames must be at least 2, not {frames}")
        times = np.linspace(times[0], times[-1], frames)
    motion.window(float(times[0]), float(times[-1]))
    _, evaluate = coordinate_splines(motion, spec.cutoff_hz)
    q = evaluate(times, 0)
    skel = motion.skeleton
    fk = body_kinematics(skel, q, jacobians=False)
    points = path_points(skel, q, kinematics=fk)
    seconds["kinematics"] = time.perf_counter() - t
    model = motion.model
    names = model.muscle_names
    n = times.size
    activation = np.full((n, len(names)), np.nan)
    force = np.full((n, len(names)), np.nan)
    act = result.table("activations")
    cols = [names.index(m) for m in act.labels if m in names]
    labels = [m for m in act.labels if m in names]
    if labels:
        activation[:, cols] = _resample(act.select(labels), times)
    ntf, tf = result.table("normalized_tendon_forces"), result.table("tendon_forces")
    if ntf is not None:
        keep = [m for m in ntf.labels if m in names]
        if keep:
            force[:, [names.index(m) for m in keep]] = _resample(ntf.select(keep), times)
    elif tf is not None:
        keep = [m for m in tf.labels if m in names]
        if keep:
            f0 = np.array([model.muscle(m).max_isometric_force for m in keep])
            force[:, [names.index(m) for m in keep]] = _resample(tf.select(keep), times) / f0
    loads: tuple[AppliedLoad, ...] = ()
    if spec.loads:
        t = time.perf_counter()
        loads = applied_loads(skel, read_external_loads(spec.loads), times, q)
        seconds["loads"] = time.perf_counter() - t
    return SceneInputs(
        result,
        motion,
        conv.urdf.parent / "meshes",
        times,
        q,
        fk.rotations,
        fk.origins,
        points,
        activation,
        force,
        loads,
        seconds,
    )
