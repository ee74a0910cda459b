"""OpenSim scale setup files (``<ScaleTool>``), as OpenSim 4.6 reads them.

A ScaleTool has three parts, each run when present (and applied):

- ``GenericModelMaker``: ``model_file`` (the generic model) and
  ``marker_set_file`` (markers that replace the model's of the same name and
  add the others);
- ``ModelScaler`` (``apply``, default true): ``scaling_order`` (the words
  ``measurements`` and ``manualScale``, in the order they are applied),
  the ``MeasurementSet`` (each ``Measurement``: ``apply``, the marker pairs
  whose distances it averages, the bodies and axes it scales), the manual
  ``ScaleSet`` (``Scale``: ``segment``, ``scales`` x y z, ``apply``),
  ``marker_file`` and ``time_range`` (the static trial the measurements
  average), ``preserve_mass_distribution`` (default false);
- ``MarkerPlacer`` (``apply``, default true): an ``IKTaskSet`` as the IK
  tool's (:mod:`~mrsolve.kinematics.ik_setup`), ``marker_file``,
  ``coordinate_file`` and ``time_range`` of the static trial,
  ``max_marker_movement`` (the marker file's units; negative: no check).

``mass`` [kg] is the subject's: when positive, the scaled model's body
masses are scaled to sum to it. Paths are relative to the setup file's
folder (OpenSim prefixes them with it), also in a part read from another
file; empty or ``Unassigned`` means none. Any of the parts and sets above
(``ModelScaler``, ``MeasurementSet``, a Measurement's ``MarkerPairSet`` ...)
may be read from a file named by its ``file`` attribute
(``<MeasurementSet file="measurements.xml"/>``), as in the IK tool's setup
(:mod:`~mrsolve.kinematics.ik_setup`), as may Windows paths.
Output file names are kept as written (``output_model_file`` ...): mrsolve
writes where its command line says.

Bad setups raise :class:`~mrsolve.models.exceptions.DataFileError` naming
the file and element: an unknown ``scaling_order`` word or axis name, a
marker pair that is not two names, ``scales`` that are not three positive
numbers, a ``time_range`` that is not two ordered numbers. What needs the
model or the static trial (bodies and markers that exist, times within the
trial) is checked by :mod:`~mrsolve.kinematics.scaling`.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from mrsolve.models.files import read_xml_part

from .ik_setup import IKCoordinateTask, IKMarkerTask, SetupReader

__all__ = [
    "BodyScale",
    "ManualScale",
    "MarkerPlacerSetup",
    "Measurement",
    "ModelScalerSetup",
    "ScaleSetup",
    "SCALING_STEPS",
    "read_scale_setup",
]

#: The words of ``scaling_order``, as OpenSim spells them.
SCALING_STEPS = ("measurements", "manualScale")
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class BodyScale:
    """A body a measurement scales, along some of its axes.

    Attributes:
        body: Body name.
        axes: Axis indices (0, 1, 2 for X, Y, Z), as listed.
    """

    body: str
    axes: tuple[int, ...]


@dataclass(frozen=True)
class Measurement:
    """A scale factor from marker distances: the mean over its marker pairs
    of (experimental distance / model distance).

    Attributes:
        name: Measurement name.
        apply: Whether it is used.
        pairs: The marker pairs (two names each).
        bodies: What it scales.
    """

    name: str
    apply: bool
    pairs: tuple[tuple[str, str], ...]
    bodies: tuple[BodyScale, ...]


@dataclass(frozen=True)
class ManualScale:
    """Scale factors given by hand for one segment.

    Attributes:
        segment: Body (OpenSim: physical frame) name.
        factors: (x, y, z) [-].
        apply: Whether it is used.
    """

    segment: str
    factors: tuple[float, float, float]
    apply: bool = True


@dataclass(frozen=True)
class ModelScalerSetup:
    """The ScaleTool's ``ModelScaler``.

    Attributes:
        apply: Whether the model is scaled.
        scaling_order: :data:`SCALING_STEPS` words, in the order applied.
        measurements: The MeasurementSet, in file order.
        manual_scales: The ScaleSet, in file order.
        marker_file: The static trial (.trc) of the measurements, or None.
        time_range: (start, end) [s] over which marker distances are averaged.
        preserve_mass_distribution: Keep the body masses' ratios (masses are
            then only scaled to the subject's total mass).
        output_model_file, output_scale_file: As written in the file ("" for none).
    """

    apply: bool = True
    scaling_order: tuple[str, ...] = ()
    measurements: tuple[Measurement, ...] = ()
    manual_scales: tuple[ManualScale, ...] = ()
    marker_file: Path | None = None
    time_range: tuple[float, float] = (-1.0, -1.0)
    preserve_mass_distribution: bool = False
    output_model_file: str = ""
    output_scale_file: str = ""


@dataclass(frozen=True)
class MarkerPlacerSetup:
    """The ScaleTool's ``MarkerPlacer``.

    Attributes:
        apply: Whether markers are placed.
        marker_tasks, coordinate_tasks: The IKTaskSet, in file order.
        marker_file: The static trial (.trc), or None.
        coordinate_file: Targets of ``from_file`` coordinate tasks, or None.
        time_range: (start, end) [s] over which the static trial is averaged.
        max_marker_movement: Movement of a marker over the time range above
            which a warning names it [the marker file's units]; < 0: none.
        output_motion_file, output_model_file, output_marker_file: As written
            in the file ("" for none).
    """

    apply: bool = True
    marker_tasks: tuple[IKMarkerTask, ...] = ()
    coordinate_tasks: tuple[IKCoordinateTask, ...] = ()
    marker_file: Path | None = None
    coordinate_file: Path | None = None
    time_range: tuple[float, float] = (-1.0, -1.0)
    max_marker_movement: float = -1.0
    output_motion_file: str = ""
    output_model_file: str = ""
    output_marker_file: str = ""


@dataclass(frozen=True)
class ScaleSetup:
    """A ScaleTool setup, paths resolved.

    Attributes:
        source: The setup file ("" when built in memory).
        name: The tool's name (OpenSim names the scaled model after it).
        mass: The subject's mass [kg]; <= 0: body masses are not normalised.
        model_file: The generic model, or None.
        marker_set_file: Markers to put on the generic model first, or None.
        scaler: The ModelScaler, or None when the file has none.
        placer: The MarkerPlacer, or None when the file has none.
    """

    source: str = ""
    name: str = ""
    mass: float = -1.0
    model_file: Path | None = None
    marker_set_file: Path | None = None
    scaler: ModelScalerSetup | None = None
    placer: MarkerPlacerSetup | None = None


class _ScaleReader(SetupReader):
    def names(self, elem: ET.Element, tag: str) -> list[str]:
        return (self.text(elem, tag) or "").split()

    def output(self, elem: ET.Element, tag: str) -> str:
        text = self.text(elem, tag) or ""
        return "" if text == "Unassigned" else text

    def range(self, elem: ET.Element) -> tuple[float, float]:
        text = self.text(elem, "time_range")
        if not text:
            return (-1.0, -1.0)
        try:
            values = [float(v) for v in text.split()]
        except ValueError:
            values = []
        if len(values) != 2 or not all(math.isfinite(v) for v in values):
            raise self.fail(
                elem, f"<time_range> is {text!r}; expected two numbers, start and end [s]"
            )
        if values[1] < values[0]:
            raise self.fail(
                elem, f"<time_range> ends ({values[1]} s) before it starts ({values[0]} s)"
            )
        return (values[0], values[1])

    def objects(self, elem: ET.Element | None, path: str, tag: str) -> list[ET.Element]:
        """The ``tag`` members of `elem`'s set ``path``; other object types
        there are an error."""
        out = self.members(self.part(elem, path))
        for child in out:
            if child.tag != tag:
                raise self.fail(child, f"unexpected in <{path}>; expected <{tag}>")
        return out

    def measurement(self, m: ET.Element) -> Measurement:
        pairs = []
        for p in self.objects(m, "MarkerPairSet", "MarkerPair"):
            names = self.names(p, "markers")
            if len(names) != 2:
                raise self.fail(
                    m, f"a <MarkerPair> names {len(names)} marker(s) {names}; expected two"
                )
            pairs.append((names[0], names[1]))
        bodies = []
        for b in self.objects(m, "BodyScaleSet", "BodyScale"):
            axes = []
            for word in self.names(b, "axes"):
                if word.lower() not in _AXES:
                    raise self.fail(b, f"<axes> names {word!r}; expected X, Y and/or Z")
                axes.append(_AXES[word.lower()])
            bodies.append(BodyScale(b.get("name", ""), tuple(axes)))
        return Measurement(
            m.get("name", ""), self.flag(m, "apply", True), tuple(pairs), tuple(bodies)
        )

    def manual(self, s: ET.Element) -> ManualScale:
        text = self.text(s, "scales") or "1 1 1"
        try:
            factors = tuple(float(v) for v in text.split())
        except ValueError:
            factors = ()
        if len(factors) != 3 or not all(math.isfinite(f) and f > 0 for f in factors):
            raise self.fail(s, f"<scales> is {text!r}; expected three positive numbers x y z")
        segment = self.text(s, "segment") or ""
        if not segment:
            raise self.fail(s, "<segment> is empty; expected the name of the body it scales")
        return ManualScale(segment, factors, self.flag(s, "apply", True))

    def scaler(self, e: ET.Element) -> ModelScalerSetup:
        order = tuple(self.names(e, "scaling_order"))
        unknown = [w for w in order if w not in SCALING_STEPS]
        if unknown:
            raise self.fail(
                e,
                f"<scaling_order> names {unknown[0]!r}; expected 'measurements' and/or "
                "'manualScale'",
            )
        return ModelScalerSetup(
            apply=self.flag(e, "apply", True),
            scaling_order=order,
            measurements=tuple(
                self.measurement(m) for m in self.objects(e, "MeasurementSet", "Measurement")
            ),
            manual_scales=tuple(self.manual(s) for s in self.objects(e, "ScaleSet", "Scale")),
            marker_file=self.file(e, "marker_file"),
            time_range=self.range(e),
            preserve_mass_distribution=self.flag(e, "preserve_mass_distribution", False),
            output_model_file=self.output(e, "output_model_file"),
            output_scale_file=self.output(e, "output_scale_file"),
        )

    def placer(self, e: ET.Element) -> MarkerPlacerSetup:
        markers, coordinates = self.tasks(e)
        movement = self.number(e, "max_marker_movement", -1.0)
        if math.isnan(movement):
            raise self.fail(e, "<max_marker_movement> is NaN; expected a number")
        return MarkerPlacerSetup(
            apply=self.flag(e, "apply", True),
            marker_tasks=markers,
            coordinate_tasks=coordinates,
            marker_file=self.file(e, "marker_file"),
            coordinate_file=self.file(e, "coordinate_file"),
            time_range=self.range(e),
            max_marker_movement=movement,
            output_motion_file=self.output(e, "output_motion_file"),
            output_model_file=self.output(e, "output_model_file"),
            output_marker_file=self.output(e, "output_marker_file"),
        )

    def read_tool(self, tool: ET.Element) -> ScaleSetup:
        maker = self.part(tool, "GenericModelMaker")
        scaler = self.part(tool, "ModelScaler")
        placer = self.part(tool, "MarkerPlacer")
        mass = self.number(tool, "mass", -1.0)
        if not math.isfinite(mass):
            raise self.fail(tool, f"<mass> is {mass}; expected a number [kg]")
        return ScaleSetup(
            source=str(self.path),
            name=tool.get("name", ""),
            mass=mass,
            model_file=self.file(maker, "model_file") if maker is not None else None,
            marker_set_file=self.file(maker, "marker_set_file") if maker is not None else None,
            scaler=self.scaler(scaler) if scaler is not None else None,
            placer=self.placer(placer) if placer is not None else None,
        )


def read_scale_setup(path: str | os.PathLike[str]) -> ScaleSetup:
    """Read an OpenSim scale setup file.

    Args:
        path: The XML file (``<OpenSimDocument><ScaleTool>`` or a bare
            ``<ScaleTool>``).

    Returns:
        The :class:`ScaleSetup`, paths resolved against the file's folder.

    Raises:
        DataFileError: Missing or malformed file (the setup or one it
            includes), no ScaleTool, or a value OpenSim would not take (see
            the module docstring).
    """
    p = Path(path)
    tool = read_xml_part(p, "ScaleTool", "an OpenSim scale setup .xml")
    return _ScaleReader(p).read_tool(tool)
