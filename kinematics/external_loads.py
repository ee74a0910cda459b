"""OpenSim ExternalLoads (``*_grf.xml``): the forces, their data, and their
values at given times.

An ExternalLoads document lists ``ExternalForce`` objects, each naming the
body it acts on, the frames its force and point are expressed in, and three
*identifiers*: column-label prefixes in the ``datafile`` (``ground_force_v``
selects ``ground_force_vx``, ``_vy``, ``_vz``, in file order). The datafile
path is taken relative to the xml's folder (OpenSim first tries the working
directory; the example data rely on the xml's folder); a Windows path is
read as :func:`~mrsolve.models.files.setup_path` says.

How OpenSim 4.6 turns the data into loads (``ExternalForce::
extendConnectToModel``): each of the nine columns becomes its own function of
time: a constant for a one-row file, piecewise linear for two or three rows,
and otherwise ``GCVSpline(3, ...)`` with error variance 0, i.e. the
*interpolating natural cubic spline* (second derivative zero at the end
knots, continued as a straight line outside them). The loads xml's
``external_loads_model_kinematics_file`` and
``lowpass_cutoff_frequency_for_load_kinematics`` are ignored by OpenSim 4
(only a warning for the first): the force data are never filtered. They are
read here for information only.

Both the OpenSim 3 document (``isDisabled``) and the OpenSim 4 one
(``appliesForce``) are read; a disabled force is kept in
:attr:`ExternalLoads.forces` with ``enabled=False`` and left out of
:func:`evaluate_loads`, as OpenSim leaves it out of the dynamics. Documents
older than 2.3.1 (``PrescribedForce`` with function names) are refused.

Whether ``applied_to_body`` and the expressed-in frames exist in a model is
for the caller to check; OpenSim accepts a body name or a path such as
``/bodyset/calcn_r`` (see :attr:`ExternalForce.applied_to_body_name`).
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.files import not_a_file, setup_path

from .filtering import NaturalSpline
from .storage import Table, read_table

__all__ = [
    "ExternalForce",
    "ExternalLoads",
    "read_external_loads",
    "loads_datafile",
    "identifier_columns",
    "evaluate_loads",
    "loads_span",
]

#: GCVSpline degree OpenSim uses for force, point and torque data.
LOAD_SPLINE_DEGREE = 3


@dataclass(frozen=True)
class ExternalForce:
    """One ``ExternalForce`` of an ExternalLoads file.

    Attributes:
        name: The force's name.
        applied_to_body: Body (name or component path) the load acts on.
        force_expressed_in_body: Frame the force and torque columns are
            expressed in (usually ``ground``).
        point_expressed_in_body: Frame the point columns are expressed in.
        force_identifier: Column prefix of the force [N]; "" for none.
        point_identifier: Column prefix of the point of application [m];
            "" means the origin of ``applied_to_body``.
        torque_identifier: Column prefix of the torque [N m]; "" for none.
        data_source_name: As written in the file (usually ``Unassigned``:
            the ExternalLoads ``datafile`` supplies the data).
        enabled: False when the file disables the force.
    """

    name: str
    applied_to_body: str
    force_expressed_in_body: str
    point_expressed_in_body: str
    force_identifier: str
    point_identifier: str
    torque_identifier: str
    data_source_name: str
    enabled: bool = True

    @property
    def applied_to_body_name(self) -> str:
        """``applied_to_body`` without a component path (``/bodyset/calcn_r``
        -> ``calcn_r``)."""
        return self.applied_to_body.rstrip("/").rsplit("/", 1)[-1]

    @property
    def applies_force(self) -> bool:
        return bool(self.force_identifier)

    @property
    def specifies_point(self) -> bool:
        return bool(self.point_identifier)

    @property
    def applies_torque(self) -> bool:
        return bool(self.torque_identifier)


@dataclass(frozen=True, eq=False)
class ExternalLoads:
    """An ExternalLoads document and its data.

    Attributes:
        name: The ExternalLoads object's name.
        forces: Every ExternalForce, in file order (disabled ones included).
        data: The ``datafile`` table (times [s]; forces [N], points [m],
            torques [N m]).
        path: The xml file.
        datafile: The data file, resolved against the xml's folder.
        model_kinematics_file: ``external_loads_model_kinematics_file`` as
            written ("" if absent); ignored by OpenSim 4.
        lowpass_cutoff_for_load_kinematics: That property [Hz] or ``None``;
            ignored by OpenSim 4.
    """

    name: str
    forces: tuple[ExternalForce, ...]
    data: Table
    path: str
    datafile: str
    model_kinematics_file: str = ""
    lowpass_cutoff_for_load_kinematics: float | None = None

    def force(self, name: str) -> ExternalForce:
        """The ExternalForce called ``name``."""
        for f in self.forces:
            if f.name == name:
                return f
        raise DataFileError(
            self.path,
            f"no ExternalForce '{name}'; the forces are: {', '.join(f.name for f in self.forces)}",
        )


def _text(elem: ET.Element, tag: str, default: str = "") -> str:
    child = elem.find(tag)
    if child is None or child.text is None:
        return default
    return child.text.strip()


def _flag(path: Path, elem: ET.Element, tag: str) -> bool | None:
    value = _text(elem, tag)
    if not value:
        return None
    v = value.lower()
    if v in ("true", "1"):
        return True
    if v in ("false", "0"):
        return False
    raise DataFileError(
        str(path),
        f"ExternalForce '{elem.get('name', '')}': <{tag}>{value}</{tag}>; expected true or false",
    )


def identifier_columns(table: Table, identifier: str, datafile: str | None = None) -> list[int]:
    """Indices of the three columns whose labels start with ``identifier``
    (OpenSim's ``Storage::getColumnIndicesForIdentifier``), in file order.

    Raises:
        DataFileError: Not exactly three columns match; names the identifier
            and the file.
    """
    where = datafile or table.source or f"table '{table.name}'"
    found = [i for i, lab in enumerate(table.labels) if lab.startswith(identifier)]
    if len(found) == 3:
        return found
    if not found:
        problem = f"no column starts with the identifier '{identifier}'"
    else:
        problem = (
            f"{len(found)} columns start with the identifier '{identifier}' "
            f"({', '.join(table.labels[i] for i in found)})"
        )
    raise DataFileError(
        where,
        problem + f"; expected exactly 3 (e.g. '{identifier}x', '{identifier}y', "
        f"'{identifier}z'). The columns are: {', '.join(table.labels)}",
    )


def _loads_element(p: Path) -> ET.Element:
    """The ``<ExternalLoads>`` element of the xml `p`."""
    if problem := not_a_file(p, "an OpenSim ExternalLoads .xml"):
        raise DataFileError(str(p), problem)
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        raise DataFileError(str(p), f"not well-formed XML: {exc}") from None
    loads_elem = root if root.tag == "ExternalLoads" else root.find("ExternalLoads")
    if loads_elem is None:
        raise DataFileError(
            str(p),
            f"no <ExternalLoads> element (root is <{root.tag}>); expected an OpenSim "
            "ExternalLoads document",
        )
    return loads_elem


def _datafile(p: Path, loads_elem: ET.Element) -> Path:
    """The ``datafile`` of the ExternalLoads xml `p`, resolved against its folder."""
    datafile = _text(loads_elem, "datafile")
    if not datafile:
        raise DataFileError(str(p), "no <datafile>; it names the .mot holding the load data")
    return setup_path(p, datafile)


def loads_datafile(path: str | os.PathLike[str]) -> Path:
    """The data file an ExternalLoads xml reads its loads from (the xml is
    parsed, the data file not read)."""
    p = Path(path)
    return _datafile(p, _loads_element(p))


def read_external_loads(path: str | os.PathLike[str]) -> ExternalLoads:
    """Read an ExternalLoads ``.xml`` and its ``datafile``.

    Args:
        path: The xml file.

    Returns:
        The :class:`ExternalLoads`.

    Raises:
        DataFileError: The xml is missing or malformed, has no
            ExternalLoads or no datafile, the datafile cannot be read, or an
            identifier of an enabled force does not select exactly three
            columns of it.
    """
    p = Path(path)
    loads_elem = _loads_element(p)
    objects = loads_elem.find("objects")
    force_elems = [] if objects is None else objects.findall("ExternalForce")
    if objects is not None and not force_elems and objects.find("PrescribedForce") is not None:
        raise DataFileError(
            str(p),
            "PrescribedForce loads (OpenSim before 2.3.1) are not supported; open and "
            "re-save the file with OpenSim 3 or 4 to get ExternalForce entries",
        )
    if not force_elems:
        raise DataFileError(str(p), "<ExternalLoads> holds no <ExternalForce>")

    forces = []
    for e in force_elems:
        disabled = _flag(p, e, "isDisabled")
        applies = _flag(p, e, "appliesForce")
        enabled = not (disabled is True or applies is False)
        forces.append(
            ExternalForce(
                name=e.get("name", ""),
                applied_to_body=_text(e, "applied_to_body"),
                force_expressed_in_body=_text(e, "force_expressed_in_body", "ground"),
                point_expressed_in_body=_text(e, "point_expressed_in_body", "ground"),
                force_identifier=_text(e, "force_identifier"),
                point_identifier=_text(e, "point_identifier"),
                torque_identifier=_text(e, "torque_identifier"),
                data_source_name=_text(e, "data_source_name"),
                enabled=enabled,
            )
        )
    for f in forces:
        if not f.applied_to_body:
            raise DataFileError(str(p), f"ExternalForce '{f.name}' has no <applied_to_body>")
        if f.enabled and not (f.applies_force or f.applies_torque):
            raise DataFileError(
                str(p),
                f"ExternalForce '{f.name}' names neither a force_identifier nor a "
                "torque_identifier",
            )
        if f.enabled and f.specifies_point and not f.applies_force:
            raise DataFileError(
                str(p),
                f"ExternalForce '{f.name}' has a point_identifier but no "
                "force_identifier; a point only makes sense with a force",
            )

    data_path = _datafile(p, loads_elem)
    table = read_table(data_path)

    kin_file = _text(loads_elem, "external_loads_model_kinematics_file")
    if kin_file:
        warnings.warn(
            f"{p}: external_loads_model_kinematics_file is ignored, as by OpenSim 4",
            stacklevel=2,
        )
    cutoff_text = _text(loads_elem, "lowpass_cutoff_frequency_for_load_kinematics")
    try:
        cutoff = float(cutoff_text) if cutoff_text else None
    except ValueError:
        raise DataFileError(
            str(p), f"lowpass_cutoff_frequency_for_load_kinematics {cutoff_text!r} is not a number"
        ) from None

    for f in forces:
        if f.enabled:
            for ident in (f.force_identifier, f.point_identifier, f.torque_identifier):
                if ident:
                    identifier_columns(table, ident, str(data_path))

    return ExternalLoads(
        name=loads_elem.get("name", ""),
        forces=tuple(forces),
        data=table,
        path=str(p),
        datafile=str(data_path),
        model_kinematics_file=kin_file,
        lowpass_cutoff_for_load_kinematics=cutoff,
    )


def _sampler(times: np.ndarray, values: np.ndarray):
    """OpenSim's function of time for data columns (see module docstring)."""
    n = times.size
    if n == 1:
        return lambda t: np.broadcast_to(values[0], (t.size,) + values.shape[1:]).copy()
    if n <= 3:
        slopes = np.diff(values, axis=0) / np.diff(times)[:, None]

        def linear(t: np.ndarray) -> np.ndarray:
            k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, n - 2)
            return values[k] + slopes[k] * (t - times[k])[:, None]

        return linear
    return NaturalSpline(times, values, LOAD_SPLINE_DEGREE)


def loads_span(loads: ExternalLoads) -> tuple[float, float]:
    """The times [s] :func:`evaluate_loads` samples the loads at by default:
    those of their data and, beyond either end, half the data's median
    sample interval (enough for OpenSim's resampled ID frames, e.g. -5e-7
    s)."""
    t = loads.data.times
    if t.size < 2:
        return -np.inf, np.inf
    reach = 0.5 * float(np.median(np.diff(t)))
    return float(t[0]) - reach, float(t[-1]) + reach


def evaluate_loads(
    loads: ExternalLoads,
    times: np.ndarray,
    *,
    max_extrapolation: float | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Force, point and torque of every enabled ExternalForce at ``times``.

    Args:
        loads: From :func:`read_external_loads`.
        times: Where to sample, shape ``(k,)`` [s].
        max_extrapolation: How far outside the data's time range sampling is
            allowed [s] (the natural spline continues linearly there, as in
            OpenSim). Default: :func:`loads_span`.

    Returns:
        ``{name: (force (k, 3) [N], point (k, 3) [m], torque (k, 3) [N m])}``.
        Force and torque are expressed in ``force_expressed_in_body``, the
        point in ``point_expressed_in_body``; a missing identifier gives
        zeros (for the point: the origin of ``applied_to_body``).

    Raises:
        DataFileError: A time lies further outside the data than
            ``max_extrapolation``, or an identifier does not select exactly
            three columns.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    table = loads.data
    data_t = table.times
    if max_extrapolation is None:
        start, end = loads_span(loads)
    else:
        start, end = data_t[0] - max_extrapolation, data_t[-1] + max_extrapolation
    if t.size and (t.min() < start or t.max() > end):
        raise DataFileError(
            loads.datafile,
            f"loads are needed from {t.min():.6g} s to {t.max():.6g} s but the data cover "
            f"{data_t[0]:.6g} s to {data_t[-1]:.6g} s; choose a time range inside the load data",
        )
    out: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    cache: dict[str, np.ndarray] = {}
    for f in loads.forces:
        if not f.enabled:
            continue
        parts = []
        for ident in (f.force_identifier, f.point_identifier, f.torque_identifier):
            if not ident:
                parts.append(np.zeros((t.size, 3)))
                continue
            if ident not in cache:
                cols = identifier_columns(table, ident, loads.datafile)
                cache[ident] = np.asarray(_sampler(data_t, table.data[:, cols])(t))
            parts.append(cache[ident].copy())
        out[f.name] = (parts[0], parts[1], parts[2])
    return out
