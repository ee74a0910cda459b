"""OpenSim inverse kinematics setup files (``<InverseKinematicsTool>``).

What is read, with OpenSim 4.6's defaults where the file leaves it out:

- ``IKTaskSet``: ``IKMarkerTask`` (``apply`` true, ``weight`` 0) and
  ``IKCoordinateTask`` (``apply`` true, ``weight`` 0, ``value_type``
  ``default_value`` | ``manual_value`` | ``from_file``, ``value`` 0). A manual
  value is in the coordinate's internal unit ([rad] or [m]), as OpenSim
  uses it.
- ``model_file``, ``marker_file``, ``coordinate_file``,
  ``results_directory``, ``output_motion_file``: paths, relative to the
  setup file's folder (OpenSim changes into that folder before it reads or
  writes them); empty or ``Unassigned`` means none. A Windows path
  (backslashes) not found as written is read with the backslashes as
  separators, with a warning (:func:`~mrsolve.models.files.setup_path`).
- ``time_range`` (default -Inf to Inf: the whole trial), ``accuracy``
  (1e-5), ``constraint_weight`` (Inf), ``report_errors`` (true),
  ``report_marker_locations`` (false).

An object element with a ``file`` attribute (``<IKTaskSet file="tasks.xml"/>``)
is read from that file, as OpenSim's ``Object::readObjectFromXMLNodeOrFile``
does: the path is relative to the top-level setup's folder (OpenSim's
working directory while it reads the setup, also for a file named inside an
included one), and the file's root is the object's element, bare or as the
first element of an ``<OpenSimDocument>``; the elements inline are then
not read. OpenSim does this for objects held by a property (a tool's
IKTaskSet, a ScaleTool's parts, their sets); the members of a set it reads
as written, so a ``file`` attribute on one is refused here rather than
silently ignored.

The tool's ``name`` attribute is kept: OpenSim names its error file
``<name>_ik_marker_errors.sto``.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from mrsolve.models.exceptions import DataFileError
from mrsolve.models.files import read_xml_part, setup_path

__all__ = ["IKMarkerTask", "IKCoordinateTask", "IKSetup", "read_ik_setup", "VALUE_TYPES"]

#: IKCoordinateTask value types, as OpenSim spells them.
VALUE_TYPES = ("default_value", "manual_value", "from_file")
ValueType = Literal["default_value", "manual_value", "from_file"]


@dataclass(frozen=True)
class IKMarkerTask:
    """Track a marker: its squared distance to the measured one, weighted.

    Attributes:
        name: Marker name (in the model and the .trc).
        apply: Whether the task is used.
        weight: [-], >= 0.
    """

    name: str
    apply: bool = True
    weight: float = 0.0


@dataclass(frozen=True)
class IKCoordinateTask:
    """Track a coordinate value: weight * (q - value)^2.

    Attributes:
        name: Coordinate name.
        apply: Whether the task is used.
        weight: [1/rad^2 or 1/m^2 relative to the marker term], >= 0.
        value_type: Where the target comes from (:data:`VALUE_TYPES`).
        value: The target for ``manual_value`` [rad or m].
    """

    name: str
    apply: bool = True
    weight: float = 0.0
    value_type: ValueType = "default_value"
    value: float = 0.0


@dataclass(frozen=True, eq=False)
class IKSetup:
    """An inverse kinematics setup, paths resolved.

    Attributes:
        source: The setup file ("" when built in memory).
        name: The tool's name (may be "").
        model_file: The model, or None.
        marker_file: The marker trajectories (.trc), or None.
        coordinate_file: Coordinate targets for ``from_file`` tasks, or None.
        results_directory: Where OpenSim writes the error file.
        output_motion_file: The motion to write, or None.
        time_range: (start, end) [s]; infinite ends mean the trial's.
        accuracy: OpenSim's convergence tolerance (mrsolve solves tighter).
        constraint_weight: Inf: constraints are enforced.
        report_errors: Write the marker errors file.
        report_marker_locations: Write the model markers' locations.
        marker_tasks: In file order.
        coordinate_tasks: In file order.
    """

    source: str = ""
    name: str = ""
    model_file: Path | None = None
    marker_file: Path | None = None
    coordinate_file: Path | None = None
    results_directory: Path = Path(".")
    output_motion_file: Path | None = None
    time_range: tuple[float, float] = (-math.inf, math.inf)
    accuracy: float = 1e-5
    constraint_weight: float = math.inf
    report_errors: bool = True
    report_marker_locations: bool = False
    marker_tasks: tuple[IKMarkerTask, ...] = ()
    coordinate_tasks: tuple[IKCoordinateTask, ...] = ()


class SetupReader:
    """One pass over one OpenSim tool setup document; names the file in every
    error (the ScaleTool's reader, :mod:`~mrsolve.kinematics.scale_setup`,
    builds on it)."""

    def __init__(self, path: Path):
        self.path = path
        self.folder = path.parent
        # The file of each element read through a file attribute (errors
        # name it); the others are the setup's.
        self.origin: dict[ET.Element, Path] = {}
        # Each path as written -> as resolved, so a fallback warns once.
        self.paths: dict[str, Path] = {}

    def fail(self, elem: ET.Element | None, problem: str) -> DataFileError:
        where = ""
        if elem is not None:
            name = elem.get("name")
            where = f"<{elem.tag} name={name!r}>: " if name else f"<{elem.tag}>: "
        origin = self.origin.get(elem) if elem is not None else None
        if origin is not None:
            return DataFileError(str(origin), f"{where}{problem} (included by {self.path})")
        return DataFileError(str(self.path), where + problem)

    def resolve(self, written: str) -> Path:
        """A path as written in the setup (or a file it includes), resolved
        against the setup's folder."""
        if written not in self.paths:
            self.paths[written] = setup_path(self.path, written)
        return self.paths[written]

    def part(self, owner: ET.Element | None, tag: str) -> ET.Element | None:
        """`owner`'s ``tag`` element (None if it has none), read from the file
        its ``file`` attribute names when it has one (see the module
        docstring)."""
        elem = owner.find(tag) if owner is not None else None
        written = elem.get("file", "") if elem is not None else ""
        if not written:
            return elem
        path = self.resolve(written)
        try:
            found = read_xml_part(path, tag, f"an OpenSim <{tag}> .xml")
        except DataFileError as e:
            raise self.fail(elem, f'file="{written}": {e}') from None
        for e in found.iter():
            self.origin[e] = path
        return found

    def members(self, holder: ET.Element | None) -> list[ET.Element]:
        """The objects of the set `holder` (none if None), comments left out."""
        objects = holder.find("objects") if holder is not None else None
        out = [c for c in objects if c.tag is not ET.Comment] if objects is not None else []
        for c in out:
            if c.get("file"):
                raise self.fail(
                    c,
                    f'file="{c.get("file")}" on a member of <{holder.tag}>: OpenSim ignores '
                    f"it and reads the element as written; inline the {c.tag} or give the "
                    f"whole <{holder.tag}> a file attribute",
                )
        return out

    def text(self, elem: ET.Element, tag: str) -> str | None:
        child = elem.find(tag)
        if child is None:
            return None
        return (child.text or "").strip()

    def number(self, elem: ET.Element, tag: str, default: float) -> float:
        text = self.text(elem, tag)
        if not text:
            return default
        try:
            return float(text)
        except ValueError:
            raise self.fail(elem, f"<{tag}> is {text!r}; expected a number") from None

    def flag(self, elem: ET.Element, tag: str, default: bool) -> bool:
        text = self.text(elem, tag)
        if not text:
            return default
        if text.lower() in ("true", "1"):
            return True
        if text.lower() in ("false", "0"):
            return False
        raise self.fail(elem, f"<{tag}> is {text!r}; expected true or false")

    def file(self, elem: ET.Element, tag: str) -> Path | None:
        text = self.text(elem, tag)
        if not text or text == "Unassigned":
            return None
        return self.resolve(text)

    def weight(self, task: ET.Element) -> float:
        w = self.number(task, "weight", 0.0)
        if not (w >= 0 and math.isfinite(w)):
            raise self.fail(task, f"<weight> is {w}; expected a finite number >= 0")
        return w

    def marker_task(self, t: ET.Element) -> IKMarkerTask:
        return IKMarkerTask(t.get("name", ""), self.flag(t, "apply", True), self.weight(t))

    def coordinate_task(self, t: ET.Element) -> IKCoordinateTask:
        kind = (self.text(t, "value_type") or "default_value").lower()
        if kind not in VALUE_TYPES:
            raise self.fail(
                t, f"<value_type> is {kind!r}; expected one of {', '.join(VALUE_TYPES)}"
            )
        value = self.number(t, "value", 0.0)
        if not math.isfinite(value):
            raise self.fail(t, f"<value> is {value}; expected a finite number")
        return IKCoordinateTask(
            t.get("name", ""), self.flag(t, "apply", True), self.weight(t), kind, value
        )

    def tasks(
        self, owner: ET.Element
    ) -> tuple[tuple[IKMarkerTask, ...], tuple[IKCoordinateTask, ...]]:
        """The marker and coordinate tasks of `owner`'s ``IKTaskSet``."""
        markers, coordinates = [], []
        holder = self.part(owner, "IKTaskSet")
        for t in self.members(holder):
            if t.tag == "IKMarkerTask":
                markers.append(self.marker_task(t))
            elif t.tag == "IKCoordinateTask":
                coordinates.append(self.coordinate_task(t))
            else:
                raise self.fail(t, "unknown task type; expected IKMarkerTask or IKCoordinateTask")
        for tasks in (markers, coordinates):
            names = [t.name for t in tasks]
            twice = sorted({n for n in names if names.count(n) > 1})
            if twice or "" in names:
                what = (
                    f"tasks named {', '.join(twice)} appear twice" if twice else "a nameless task"
                )
                raise self.fail(holder, f"{what}; each task names one marker or coordinate")
        return tuple(markers), tuple(coordinates)

    def read(self, tool: ET.Element) -> IKSetup:
        markers, coordinates = self.tasks(tool)
        return IKSetup(
            source=str(self.path),
            name=tool.get("name", ""),
            model_file=self.file(tool, "model_file"),
            marker_file=self.file(tool, "marker_file"),
            coordinate_file=self.file(tool, "coordinate_file"),
            results_directory=self.file(tool, "results_directory") or self.folder,
            output_motion_file=self.file(tool, "output_motion_file"),
            time_range=self.time_range(tool),
            accuracy=self.accuracy(tool),
            constraint_weight=self.number(tool, "constraint_weight", math.inf),
            report_errors=self.flag(tool, "report_errors", True),
            report_marker_locations=self.flag(tool, "report_marker_locations", False),
            marker_tasks=markers,
            coordinate_tasks=coordinates,
        )

    def time_range(self, tool: ET.Element) -> tuple[float, float]:
        text = self.text(tool, "time_range")
        if not text:
            return (-math.inf, math.inf)
        try:
            values = [float(v) for v in text.split()]
        except ValueError:
            values = []
        if len(values) != 2 or math.isnan(values[0]) or math.isnan(values[1]):
            raise self.fail(
                tool, f"<time_range> is {text!r}; expected two numbers, start and end [s]"
            )
        if values[1] < values[0]:
            raise self.fail(
                tool, f"<time_range> ends ({values[1]} s) before it starts ({values[0]} s)"
            )
        return (values[0], values[1])

    def accuracy(self, tool: ET.Element) -> float:
        a = self.number(tool, "accuracy", 1e-5)
        if not (a > 0 and math.isfinite(a)):
            raise self.fail(tool, f"<accuracy> is {a}; expected a finite number > 0")
        return a


def read_ik_setup(path: str | os.PathLike[str]) -> IKSetup:
    """Read an OpenSim inverse kinematics setup file.

    Args:
        path: The XML file (``<OpenSimDocument><InverseKinematicsTool>``, or
            a bare ``<InverseKinematicsTool>``).

    Returns:
        The :class:`IKSetup`, paths resolved against the file's folder.

    Raises:
        DataFileError: Missing or malformed file (the setup or a file its
            ``file`` attribute names), no InverseKinematicsTool,
            a value that is not what OpenSim accepts (weight < 0, unknown
            value_type, time_range not two numbers), a task named twice.
    """
    p = Path(path)
    tool = read_xml_part(p, "InverseKinematicsTool", "an OpenSim IK setup .xml")
    return SetupReader(p).read(tool)
