"""OpenSim 4.6's ScaleTool without OpenSim: a generic model and a static
trial in, a subject's model document out.

Written from a reading of opensim-core (``ScaleTool::run``,
``GenericModelMaker``, ``ModelScaler::processModel`` and
``computeMeasurementScaleFactor``, ``Measurement::applyScaleFactor``,
``MarkerPlacer::processModel`` and ``moveModelMarkersToPose``,
``MarkerData::findFrameRange`` and ``averageFrames``,
``TimeSeriesTable::averageRow``). The steps, in OpenSim's order:

1. **Generic model**: the ``model_file`` document; the
   ``marker_set_file`` markers replace the model's of the same name and
   are added after the others; the model takes the tool's name.
2. **Scale factors** (``ModelScaler``): every body starts at (1, 1, 1); the
   ``scaling_order`` steps then set them in turn. ``manualScale`` copies
   each applied ``Scale``'s three factors onto its body. ``measurements``:
   per marker pair, the experimental distance (the mean over the static
   trial's frames from the last at or before the start of ``time_range`` to
   the first at or after its end, of each frame's distance) over the model
   distance (the two model markers at the default pose: default coordinate
   values, couplers' dependents from their independents); the measurement's
   factor is the mean over its pairs, set on the axes its BodyScales name.
3. **Scaling** (:func:`~mrsolve.models.scale.scale_document`, with the
   subject's mass and ``preserve_mass_distribution``), then each muscle's
   optimal fiber and tendon slack lengths times its path length at the
   default pose after over before (mrsolve's
   :func:`~mrsolve.kinematics.muscle_paths.path_geometry`, wrapping
   included; only the types of
   :data:`~mrsolve.models.scale.PATH_SCALED_MUSCLES`).
4. **Marker placement** (``MarkerPlacer``): the static trial's rows within
   ``time_range`` (clipped to the trial) are averaged; the model keeps only
   the markers the trial has; one frame of marker inverse kinematics
   (:func:`~mrsolve.kinematics.inverse_kinematics.inverse_kinematics`, the
   tool's IKTaskSet, from the default pose) gives the static pose; every
   non-fixed model marker moves to the trial's average position (frames as
   in step 2, missing values skipped), in its body. ``max_marker_movement``
   only warns, as in OpenSim.

Where OpenSim differs on purpose: it solves the static pose only to its
assembler's default accuracy (1e-4), which on the Rajagopal static trial
leaves the objective 17 % above its minimum and the arms' coordinates
tenths of a radian from it; mrsolve solves it to the optimum (see
:mod:`~mrsolve.kinematics.inverse_kinematics`), so the markers it moves sit
where that optimum puts them. ``static_pose`` takes a pose instead (e.g.
OpenSim's ``output_motion_file``) to reproduce OpenSim's markers. And what
OpenSim only warns about or ignores is refused here, with one line naming
the setup and what is wrong: a body or marker the model or the trial lacks,
a measurement without marker pairs or whose markers are missing in the
frames it averages, a time range outside the trial, measurements without a
marker file.
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.marker_set import (
    keep_markers,
    move_markers,
    read_marker_set,
    set_model_name,
    update_markers,
)
from mrsolve.models.model import Model
from mrsolve.models.osim import parse_xml, read_osim_document
from mrsolve.models.scale import PATH_SCALED_MUSCLES, scale_document, scale_muscle_lengths

from .couplers import dependent_values
from .ik_setup import IKSetup
from .inverse_kinematics import IKResult, inverse_kinematics
from .motion import coordinate_values
from .muscle_paths import body_kinematics, path_geometry
from .scale_setup import MarkerPlacerSetup, ModelScalerSetup, ScaleSetup, read_scale_setup
from .skeleton import Skeleton
from .storage import read_table
from .trc import MarkerTrajectories, read_trc

__all__ = [
    "MarkerPlacement",
    "MeasuredScale",
    "PairMeasure",
    "ScaleResult",
    "TIME_TOLERANCE",
    "default_pose",
    "marker_positions",
    "measure",
    "place_markers",
    "scale_factors",
    "scale_model",
    "path_length_ratios",
    "static_pose_from_file",
]

#: A time range may end before the trial starts, or start after it ends, by
#: this much [s] and still take its first (last) frame: times are printed
#: with few decimals.
TIME_TOLERANCE = 1e-6

Progress = Callable[[str], None]


@dataclass(frozen=True)
class PairMeasure:
    """One marker pair of a measurement.

    Attributes:
        markers: The two marker names.
        model: Their distance on the model at the default pose [m].
        experimental: Their mean distance in the static trial [m].
    """

    markers: tuple[str, str]
    model: float
    experimental: float


@dataclass(frozen=True)
class MeasuredScale:
    """A measurement's scale factor: the mean of experimental / model over
    its pairs [-]."""

    name: str
    pairs: tuple[PairMeasure, ...]
    factor: float


@dataclass(frozen=True, eq=False)
class MarkerPlacement:
    """What marker placement did.

    Attributes:
        pose: The static pose's inverse kinematics (one frame), or None
            when the pose was given.
        q: The static pose, every model coordinate [rad or m].
        time: The time OpenSim gives the pose: the clipped range's start [s].
        moved: The non-fixed markers moved, with their new locations in
            their bodies [m].
        removed: Model markers dropped because the static trial lacks them.
    """

    pose: IKResult | None
    q: np.ndarray
    time: float
    moved: dict[str, np.ndarray]
    removed: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class ScaleResult:
    """The ScaleTool's result.

    Attributes:
        document: The subject's model document (write it with
            :func:`~mrsolve.models.osim_writer.write_osim`).
        model: That model (its ``source`` is the generic model's file).
        factors: (3,) scale factors by body (ground included), or None
            when the model was not scaled.
        measurements: The measurements used, in setup order.
        length_ratios: Per muscle, path length at the default pose scaled /
            generic (those whose lengths were scaled).
        placement: Marker placement, or None when markers were not placed.
    """

    document: ET.Element
    model: Model
    factors: dict[str, np.ndarray] | None = None
    measurements: tuple[MeasuredScale, ...] = ()
    length_ratios: dict[str, float] = field(default_factory=dict)
    placement: MarkerPlacement | None = None


def default_pose(model: Model) -> np.ndarray:
    """The pose OpenSim assembles from the coordinates' default values:
    those values, each coupler's dependent set from its independent one
    (n_coord,) [rad or m]."""
    q = np.array([[c.default_value for c in model.coordinates]])
    return dependent_values(model, q)[0]


def marker_positions(model: Model, q: np.ndarray, names=None) -> dict[str, np.ndarray]:
    """The model's markers (or those named) in ground at pose `q` (n_coord,) [m]."""
    skel = Skeleton.from_model(model)
    fk = body_kinematics(skel, np.atleast_2d(q), jacobians=False)
    index = {b: k for k, b in enumerate(model.body_names)}
    out = {}
    for m in model.markers:
        if names is None or m.name in names:
            k = index[m.body]
            out[m.name] = fk.rotations[0, k] @ m.location + fk.origins[0, k]
    return out


def _frame_range(markers: MarkerTrajectories, t0: float, t1: float) -> np.ndarray:
    """OpenSim's ``MarkerData::findFrameRange``: from the last frame at or
    before `t0` (the first when none is) to the first frame from there at or
    after `t1` (the last when none is); indices."""
    times = markers.times
    before = np.flatnonzero(times <= t0)
    start = int(before[-1]) if before.size else 0
    after = np.flatnonzero(times[start:] >= t1)
    end = start + int(after[0]) if after.size else times.size - 1
    return np.arange(start, end + 1)


def _check_range(where: str, markers: MarkerTrajectories, t0: float, t1: float) -> None:
    first, last = markers.times[0], markers.times[-1]
    if t0 > last + TIME_TOLERANCE or t1 < first - TIME_TOLERANCE:
        raise DataFileError(
            where,
            f"time_range {t0:g} to {t1:g} s lies outside the static trial {markers.source}, "
            f"which covers {first:g} to {last:g} s",
        )


def measure(
    model: Model, scaler: ModelScalerSetup, markers: MarkerTrajectories, source: str = ""
) -> tuple[MeasuredScale, ...]:
    """The applied measurements' scale factors (step 2 of the module
    docstring).

    Raises:
        DataFileError: A measurement without marker pairs, a marker the model
            or the trial lacks, a marker missing (NaN) in the frames averaged,
            a model distance of zero, a time range outside the trial.
    """
    where = source or "scale setup"
    t0, t1 = scaler.time_range
    _check_range(where, markers, t0, t1)
    frames = _frame_range(markers, t0, t1)
    model_names = {m.name for m in model.markers}
    applied = [m for m in scaler.measurements if m.apply]
    for m in applied:
        what = f"<Measurement name={m.name!r}>"
        if not m.pairs:
            raise DataFileError(where, f"{what} has no marker pairs; give at least one")
        for n in sorted({n for pair in m.pairs for n in pair}):
            if n not in model_names:
                raise DataFileError(
                    where, f"{what}: marker {n!r} is not on the model {model.source}"
                )
            if n not in markers.names:
                raise DataFileError(
                    where, f"{what}: marker {n!r} is not in the static trial {markers.source}"
                )
    wanted = {n for m in applied for pair in m.pairs for n in pair}
    positions = marker_positions(model, default_pose(model), wanted)
    out = []
    for m in applied:
        what = f"<Measurement name={m.name!r}>"
        pairs = []
        for a, b in m.pairs:
            pa, pb = markers.marker(a)[frames], markers.marker(b)[frames]
            missing = np.flatnonzero(np.isnan(pa).any(axis=1) | np.isnan(pb).any(axis=1))
            if missing.size:
                raise DataFileError(
                    markers.source,
                    f"{what} of {where}: marker {a!r} or {b!r} is missing at "
                    f"t = {markers.times[frames[missing[0]]]:g} s (and {missing.size - 1} more "
                    "frame(s)) of the time range it averages; fill the gap or change time_range",
                )
            on_model = float(np.linalg.norm(positions[a] - positions[b]))
            if not on_model > 0:
                raise DataFileError(where, f"{what}: markers {a!r} and {b!r} coincide on the model")
            # Summed in frame order, as OpenSim does.
            measured = sum(np.linalg.norm(pb - pa, axis=1).tolist()) / len(frames)
            pairs.append(PairMeasure((a, b), on_model, measured))
        factor = sum(p.experimental / p.model for p in pairs) / len(pairs)
        out.append(MeasuredScale(m.name, tuple(pairs), factor))
    return tuple(out)


def scale_factors(
    model: Model,
    scaler: ModelScalerSetup,
    markers: MarkerTrajectories | None,
    source: str = "",
) -> tuple[dict[str, np.ndarray], tuple[MeasuredScale, ...]]:
    """Every body's (3,) scale factors [-] (ground included) after the
    ``scaling_order`` steps, and the measurements taken.

    Raises:
        DataFileError: A Scale or BodyScale naming a body the model lacks;
            measurements without a marker file; what :func:`measure` refuses.
    """
    where = source or "scale setup"
    bodies = model.body_names
    factors = {b: np.ones(3) for b in bodies}

    def body(name: str, what: str) -> str:
        if name not in factors:
            raise DataFileError(
                where,
                f"{what} names body {name!r}, which the model {model.source} lacks; its bodies: "
                f"{', '.join(bodies)}",
            )
        return name

    measured: tuple[MeasuredScale, ...] = ()
    for step in scaler.scaling_order:
        if step == "manualScale":
            for s in scaler.manual_scales:
                if s.apply:
                    factors[body(s.segment, "<Scale>")] = np.array(s.factors, dtype=float)
            continue
        if not any(m.apply for m in scaler.measurements):
            continue
        if markers is None:
            raise DataFileError(
                where, "measurements are used but <ModelScaler> names no marker_file"
            )
        by_name = {m.name: m for m in scaler.measurements}
        measured = measure(model, scaler, markers, source)
        for result in measured:
            for bs in by_name[result.name].bodies:
                f = factors[body(bs.body, f"<Measurement name={result.name!r}> <BodyScale>")]
                f[list(bs.axes)] = result.factor
    return factors, measured


def path_length_ratios(before: Model, after: Model) -> dict[str, float]:
    """Per muscle: its path length at the default pose in `after` over that
    in `before` (the same model, scaled) [-]; muscles whose generic length
    is not positive are left out, as OpenSim leaves them unscaled."""
    lengths = []
    for model in (before, after):
        q = default_pose(model)[None]
        lengths.append(path_geometry(Skeleton.from_model(model), q).length[0])
    return {
        m.name: float(b / a)
        for m, a, b in zip(before.muscles, lengths[0], lengths[1], strict=True)
        if a > 0
    }


def _average_rows(markers: MarkerTrajectories, t0: float, t1: float) -> np.ndarray:
    """OpenSim's ``TimeSeriesTable::averageRow``: the mean of the rows with
    t0 <= time <= t1 (a marker missing in one of them is missing), (k, 3) [m]."""
    rows = (markers.times >= t0) & (markers.times <= t1)
    return markers.positions[rows].mean(axis=0)


def _average_frames(
    markers: MarkerTrajectories, t0: float, t1: float, threshold: float
) -> np.ndarray:
    """OpenSim's ``MarkerData::averageFrames``: per marker, the mean over the
    frames of :func:`_frame_range` where it is present (NaN when it never
    is), (k, 3) [m]; warns about markers that move more than `threshold`
    [the file's units] along an axis (none when <= 0)."""
    p = markers.positions[_frame_range(markers, t0, t1)]
    present = ~np.isnan(p).any(axis=2)
    count = present.sum(axis=0)
    total = np.where(present[..., None], p, 0.0).sum(axis=0)
    mean = np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], np.nan)
    if threshold > 0:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN markers
            span = (np.nanmax(p, axis=0) - np.nanmin(p, axis=0)).max(axis=1) / markers.unit
        for k in np.flatnonzero(span > threshold):
            warnings.warn(
                f"{markers.source}: marker {markers.names[k]} moves {span[k]:.6g} {markers.units} "
                f"between {t0:g} and {t1:g} s (max_marker_movement {threshold:g})",
                stacklevel=3,
            )
    return mean


def place_markers(
    root: ET.Element,
    placer: MarkerPlacerSetup,
    markers: MarkerTrajectories,
    source: str = "",
    *,
    static_pose: np.ndarray | str | os.PathLike[str] | None = None,
    model_source: str = "",
) -> tuple[ET.Element, MarkerPlacement]:
    """Marker placement (step 4 of the module docstring) on the model
    document `root`: the document with the markers dropped and moved, and
    what was done.

    Args:
        root: The model document (not modified).
        placer: The MarkerPlacer setup (its marker_file is not read:
            `markers` is).
        markers: The static trial.
        source: The setup file, for messages.
        static_pose: The static pose to place the markers at, instead of
            solving it: (n_coord,) [rad or m], or a motion file
            (:func:`static_pose_from_file`).
        model_source: The model's file, for messages.

    Raises:
        DataFileError: A time range outside the trial; a static pose of the
            wrong size; what inverse kinematics refuses.
    """
    where = source or "scale setup"
    first, last = float(markers.times[0]), float(markers.times[-1])
    t0, t1 = max(placer.time_range[0], first), min(placer.time_range[1], last)
    if t1 < t0:
        raise DataFileError(
            where,
            f"<MarkerPlacer> time_range {placer.time_range[0]:g} to {placer.time_range[1]:g} s "
            f"lies outside the static trial {markers.source}, which covers {first:g} to "
            f"{last:g} s",
        )
    averaged = _average_rows(markers, t0, t1)
    moved_to = _average_frames(markers, t0, t1, placer.max_marker_movement)
    before = read_osim_document(root, model_source)
    kept = keep_markers(root, markers.names)
    model = read_osim_document(kept, model_source)
    removed = tuple(m.name for m in before.markers if m.name not in markers.names)
    pose = None
    if static_pose is None:
        static = MarkerTrajectories(
            times=np.array([t0]),
            names=markers.names,
            positions=averaged[None],
            data_rate=markers.data_rate,
            units=markers.units,
            frames=np.array([1.0]),
            metadata=markers.metadata,
            source=markers.source,
        )
        setup = IKSetup(
            source=where,
            coordinate_file=placer.coordinate_file,
            marker_tasks=placer.marker_tasks,
            coordinate_tasks=placer.coordinate_tasks,
        )
        pose = inverse_kinematics(model, static, setup)
        q = pose.q[0]
    elif isinstance(static_pose, (str, os.PathLike)):
        q = static_pose_from_file(model, static_pose)
    else:
        q = np.asarray(static_pose, dtype=float)
        if q.shape != (len(model.coordinates),):
            raise DataFileError(
                where,
                f"static pose has {q.size} values; the model has {len(model.coordinates)} "
                "coordinates",
            )
    skel = Skeleton.from_model(model)
    fk = body_kinematics(skel, q[None], jacobians=False)
    index = {b: k for k, b in enumerate(model.body_names)}
    fixed = _fixed_markers(kept)
    moved = {}
    for m in model.markers:
        k = markers.names.index(m.name)
        if fixed.get(m.name, False):
            continue
        if np.isnan(moved_to[k]).any():
            warnings.warn(
                f"{markers.source}: marker {m.name} has no valid position between {t0:g} and "
                f"{t1:g} s; it is not moved",
                stacklevel=2,
            )
            continue
        b = index[m.body]
        moved[m.name] = fk.rotations[0, b].T @ (moved_to[k] - fk.origins[0, b])
    document = move_markers(kept, moved, model_source)
    return document, MarkerPlacement(pose, q, t0, moved, removed)


def static_pose_from_file(model: Model, path: str | os.PathLike[str]) -> np.ndarray:
    """The first row of a motion file as a pose of `model` (n_coord,) [rad
    or m]: an IK motion (columns named by coordinate) or OpenSim's static
    pose states (``output_motion_file``: ``/jointset/<joint>/<coordinate>/value``
    columns; speeds ignored), as :func:`~mrsolve.kinematics.motion.coordinate_values`
    reads it (the file's ``inDegrees``; missing coordinates at their defaults)."""
    table = read_table(path)
    labels = list(table.labels)
    keep = list(range(len(labels)))
    if any(lab.startswith("/") for lab in labels):
        keep = [k for k, lab in enumerate(labels) if lab.endswith("/value")]
        labels = [labels[k].rsplit("/", 2)[-2] for k in keep]
    table = replace(table, labels=tuple(labels), data=table.data[:, keep])
    return coordinate_values(model, table)[0]


def _fixed_markers(root: ET.Element) -> dict[str, bool]:
    out = {}
    for mk in root.findall("Model/MarkerSet/objects/Marker"):
        text = (mk.findtext("fixed") or "false").strip().lower()
        out[mk.get("name", "")] = text == "true"
    return out


def scale_model(
    setup: ScaleSetup | str | os.PathLike[str],
    model: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    *,
    static_pose: np.ndarray | str | os.PathLike[str] | None = None,
) -> ScaleResult:
    """Run a ScaleTool setup (see the module docstring).

    Args:
        setup: The setup (object or file).
        model: The generic model file, instead of the setup's ``model_file``.
        progress: Called with one line of text per step.
        static_pose: For marker placement: the static pose instead of
            solving it, (n_coord,) [rad or m] or a motion file
            (:func:`static_pose_from_file`).

    Returns:
        The :class:`ScaleResult`; nothing is written.

    Raises:
        DataFileError: A bad setup, marker set or static trial.
        ModelFileError: A bad model, or an OpenSim 3 document (scaling edits
            OpenSim 4 documents).
    """
    setup = setup if isinstance(setup, ScaleSetup) else read_scale_setup(setup)
    where = setup.source or "scale setup"
    say = progress or (lambda _line: None)
    path = Path(model) if model is not None else setup.model_file
    if path is None:
        raise DataFileError(where, "<GenericModelMaker> names no model_file; give the model")
    root = parse_xml(path, comments=True)
    generic = read_osim_document(root, path)
    say(f"generic model {path}: {len(generic.bodies) - 1} bodies, {len(generic.markers)} markers")
    if setup.marker_set_file is not None:
        added = read_marker_set(setup.marker_set_file, root, path)
        root = update_markers(root, added)
        say(f"marker set {setup.marker_set_file}: {len(added)} markers")
    if setup.name:
        root = set_model_name(root, setup.name)
    current = read_osim_document(root, path)
    result = ScaleResult(root, current)
    scaler = setup.scaler
    if scaler is not None and scaler.apply:
        result = _scale(root, current, scaler, setup, path, say)
    else:
        say("no scaling (no ModelScaler, or apply is false)")
    placer = setup.placer
    if placer is not None and placer.apply:
        if placer.marker_file is None:
            raise DataFileError(where, "<MarkerPlacer> names no marker_file (the static trial)")
        trial = read_trc(placer.marker_file)
        document, placement = place_markers(
            result.document,
            placer,
            trial,
            setup.source,
            static_pose=static_pose,
            model_source=str(path),
        )
        if placement.pose is not None:
            ik = placement.pose
            worst = ik.worst_marker[0]
            say(
                f"static pose: marker RMS error {1e3 * ik.rms_error[0]:.2f} mm, largest "
                f"{1e3 * ik.max_error[0]:.2f} mm ({worst})"
            )
        say(
            f"markers: {len(placement.moved)} moved, {len(placement.removed)} dropped (not in "
            f"{trial.source})"
        )
        result = ScaleResult(
            document,
            read_osim_document(document, path),
            result.factors,
            result.measurements,
            result.length_ratios,
            placement,
        )
    else:
        say("no marker placement (no MarkerPlacer, or apply is false)")
    return result


def _scale(
    root: ET.Element, model: Model, scaler: ModelScalerSetup, setup: ScaleSetup, path: Path, say
) -> ScaleResult:
    trial = None
    if "measurements" in scaler.scaling_order and any(m.apply for m in scaler.measurements):
        if scaler.marker_file is None:
            raise DataFileError(
                setup.source or "scale setup",
                "measurements are used but <ModelScaler> names no marker_file",
            )
        trial = read_trc(scaler.marker_file)
    factors, measured = scale_factors(model, scaler, trial, setup.source)
    for m in measured:
        say(f"measurement {m.name}: scale factor {m.factor:.6f} ({len(m.pairs)} marker pairs)")
    mass = setup.mass if setup.mass > 0 else None
    scaled = scale_document(
        root,
        factors,
        preserve_mass_distribution=scaler.preserve_mass_distribution,
        subject_mass=mass,
        source=path,
    )
    scaled_model = read_osim_document(scaled, path)
    ratios = {
        m: r
        for m, r in path_length_ratios(model, scaled_model).items()
        if model.muscle(m).type in PATH_SCALED_MUSCLES
    }
    document = scale_muscle_lengths(scaled, scaled_model, ratios)
    total = sum(b.mass for b in scaled_model.bodies)
    changed = sum(1 for f in factors.values() if not np.all(f == 1.0))
    say(f"scaled {changed} bodies; total mass {total:.4f} kg; {len(ratios)} muscle path ratios")
    return ScaleResult(document, read_osim_document(document, path), factors, measured, ratios)
