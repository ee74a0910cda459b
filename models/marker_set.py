"""Model markers in OpenSim 4 documents: marker set files put on a model,
markers dropped and moved, as OpenSim's ScaleTool does to the document.

- :func:`read_marker_set`: an OpenSim ``<MarkerSet>`` file (OpenSim 3:
  ``<body>``; OpenSim 4: ``<socket_parent_frame>``), each marker as an
  OpenSim 4 ``<Marker>`` element of the model it is put on;
- :func:`update_markers`: ``Model::updateMarkerSet``: a marker of the same
  name is replaced, the others are added after the model's;
- :func:`keep_markers`: ``Model::deleteUnusedMarkers``;
- :func:`move_markers`: set markers' locations from locations in their
  bodies [m], written in the frame each marker is attached to.

Each returns a new document; the one it is given is not modified.
"""

from __future__ import annotations

import copy
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from .exceptions import DataFileError, ModelFileError
from .files import read_xml_part
from .osim import document_frames, resolve_socket

__all__ = ["read_marker_set", "update_markers", "keep_markers", "move_markers", "set_model_name"]


def read_marker_set(
    path: str | os.PathLike[str], root: ET.Element, source: str | Path = ""
) -> tuple[ET.Element, ...]:
    """The markers of a marker set file, as OpenSim 4 ``<Marker>`` elements
    for the model document `root` (from `source`).

    Raises:
        DataFileError: Missing or malformed file, no ``<MarkerSet>``, a marker
            without a name, on a body or frame the model lacks, or whose
            location is not three numbers.
    """
    p = Path(path)
    markers = read_xml_part(p, "MarkerSet", "an OpenSim marker set .xml")
    frames = document_frames(root, source)
    bodies = sorted({b for b, _ in frames.values()})
    out = []
    for mk in markers.findall("objects/Marker"):
        name = mk.get("name", "")
        where = f"<Marker name={name!r}>"
        if not name:
            raise DataFileError(str(p), "a <Marker> has no name")
        socket = _text(mk, "socket_parent_frame")
        if socket:
            if resolve_socket(f"/markerset/{name}", socket) not in frames:
                raise DataFileError(
                    str(p), f"{where}: frame {socket!r} is not in the model {source}"
                )
        else:
            body = _text(mk, "body")
            if body not in bodies:
                raise DataFileError(
                    str(p),
                    f"{where}: body {body!r} is not in the model {source}; its bodies: "
                    f"{', '.join(bodies)}",
                )
            socket = "/ground" if body == "ground" else f"/bodyset/{body}"
        words = _text(mk, "location").split() or ["0", "0", "0"]
        try:
            location = [float(w) for w in words]
        except ValueError:
            location = []
        if len(location) != 3 or not np.all(np.isfinite(location)):
            raise DataFileError(
                str(p), f"{where}: <location> is {' '.join(words)!r}; expected three numbers [m]"
            )
        out.append(_marker(name, socket, np.array(location), _text(mk, "fixed") or "false"))
    return tuple(out)


def update_markers(root: ET.Element, markers: Iterable[ET.Element]) -> ET.Element:
    """OpenSim's ``Model::updateMarkerSet``: a copy of `root` in which each
    of `markers` replaces the model's marker of that name, if any, and is
    appended after the model's markers."""
    out = copy.deepcopy(root)
    holder = _marker_objects(out)
    by_name = {m.get("name"): m for m in _markers(holder)}
    for mk in markers:
        old = by_name.pop(mk.get("name"), None)
        if old is not None:
            holder.remove(old)
        _append(holder, copy.deepcopy(mk))
    return out


def keep_markers(root: ET.Element, names: Iterable[str]) -> ET.Element:
    """OpenSim's ``Model::deleteUnusedMarkers``: a copy of `root` without the
    markers not in `names`."""
    keep = set(names)
    out = copy.deepcopy(root)
    holder = _marker_objects(out)
    for mk in _markers(holder):
        if mk.get("name") not in keep:
            holder.remove(mk)
    return out


def move_markers(
    root: ET.Element, locations: Mapping[str, np.ndarray], source: str | Path = ""
) -> ET.Element:
    """A copy of `root` whose markers named in `locations` (each (3,) [m] in
    the body the marker is fixed in) get those locations, written in the
    frame the marker is attached to (its body or an offset frame)."""
    frames = document_frames(root, source)
    out = copy.deepcopy(root)
    for mk in _markers(_marker_objects(out)):
        name = mk.get("name")
        if name not in locations:
            continue
        path = resolve_socket(f"/markerset/{name}", _text(mk, "socket_parent_frame"))
        if path not in frames:
            raise ModelFileError(str(source), f"<Marker name={name!r}>", f"frame {path} not found")
        x = frames[path][1]
        location = x.rotation.T @ (np.asarray(locations[name], dtype=float) - x.translation)
        elem = mk.find("location")
        if elem is None:
            elem = ET.SubElement(mk, "location")
        elem.text = " ".join(repr(float(v)) for v in location)
    return out


def set_model_name(root: ET.Element, name: str) -> ET.Element:
    """A copy of `root` whose ``<Model>`` is named `name`."""
    out = copy.deepcopy(root)
    out.find("Model").set("name", name)
    return out


def _text(elem: ET.Element, tag: str) -> str:
    child = elem.find(tag)
    return (child.text or "").strip() if child is not None else ""


def _marker(name: str, socket: str, location: np.ndarray, fixed: str) -> ET.Element:
    mk = ET.Element("Marker", {"name": name})
    for tag, text in (
        ("socket_parent_frame", socket),
        ("location", " ".join(repr(float(v)) for v in location)),
        ("fixed", fixed),
    ):
        ET.SubElement(mk, tag).text = text
    return mk


def _marker_objects(root: ET.Element) -> ET.Element:
    model = root.find("Model")
    marker_set = model.find("MarkerSet")
    if marker_set is None:
        marker_set = ET.SubElement(model, "MarkerSet", {"name": "markerset"})
    objects = marker_set.find("objects")
    if objects is None:
        objects = ET.SubElement(marker_set, "objects")
    return objects


def _markers(holder: ET.Element) -> list[ET.Element]:
    return [m for m in holder if m.tag == "Marker"]


def _append(holder: ET.Element, elem: ET.Element) -> None:
    """Append `elem`, indented as the last child is (or one level in)."""
    siblings = [c for c in holder if isinstance(c.tag, str)]
    if siblings:
        last = siblings[-1]
        indent, end = (holder.text or "\n"), last.tail
        last.tail = indent
        elem.tail = end
    else:
        indent = "\n"
        elem.tail = holder.text or "\n"
    inner = indent + "\t"
    elem.text = inner
    for child in elem:
        child.tail = inner
    if len(elem):
        elem[-1].tail = indent
    holder.append(elem)
