"""Writing OpenSim model documents (an ``<OpenSimDocument>`` element tree,
as :func:`~mrsolve.models.osim.parse_xml` reads it and
:mod:`~mrsolve.models.scale` and :mod:`~mrsolve.models.marker_set` edit it)
back to `.osim` files, atomically (:func:`~mrsolve.models.files.write_atomic`)."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from .files import write_atomic

__all__ = ["document_text", "write_osim"]

_DECLARATION = '<?xml version="1.0" encoding="UTF-8" ?>\n'


def document_text(root: ET.Element) -> str:
    """The document as `.osim` text: the XML declaration OpenSim writes,
    then the tree as it is (comments and layout kept)."""
    return _DECLARATION + ET.tostring(root, encoding="unicode") + "\n"


def write_osim(root: ET.Element, path: str | os.PathLike[str]) -> Path:
    """Write the document to `path` (whose folder must exist), atomically:
    a reader finds the old file or the whole new one."""
    return write_atomic(path, document_text(root))


#: Where each muscle type keeps its tendon strain at one normalized force
#: (a path of tags below the muscle's element).
TENDON_STRAIN = {
    "Thelen2003Muscle": ("FmaxTendonStrain",),
    "DeGrooteFregly2016Muscle": ("tendon_strain_at_one_norm_force",),
    "Millard2012EquilibriumMuscle": ("TendonForceLengthCurve", "strain_at_one_norm_force"),
    "Millard2012AccelerationMuscle": ("TendonForceLengthCurve", "strain_at_one_norm_force"),
}


def set_muscle_properties(
    root: ET.Element, values: dict[str, dict[str, float]], source: str = ""
) -> ET.Element:
    """A copy of the document `root` with muscle properties replaced:
    ``{muscle: {property: value}}``, property ``optimal_fiber_length`` [m],
    ``tendon_slack_length`` [m] or ``tendon_strain`` [-] (the muscle type's
    own property for it, :data:`TENDON_STRAIN`). The property element is
    created where the file leaves it at its default. Muscles not in the
    document raise ModelFileError."""
    import copy

    from .exceptions import ModelFileError

    out = copy.deepcopy(root)
    found = {}
    model = out.find("Model")
    for force_set in model.iter("ForceSet") if model is not None else ():
        for elem in force_set.iter():
            if elem.get("name") in values and elem.find("max_isometric_force") is not None:
                found[elem.get("name")] = elem
    for name, props in values.items():
        if name not in found:
            raise ModelFileError(source, name, "no such muscle in the model")
        elem = found[name]
        for prop, value in props.items():
            if prop == "tendon_strain":
                if elem.tag not in TENDON_STRAIN:
                    raise ModelFileError(
                        source, name, f"a {elem.tag} has no tendon strain mrsolve can write"
                    )
                path = TENDON_STRAIN[elem.tag]
            else:
                path = (prop,)
            target = elem
            for tag in path:
                child = target.find(tag)
                if child is None:
                    child = ET.SubElement(target, tag)
                target = child
            target.text = f"{float(value):.17g}"
    return out
