"""mrsolve.models: OpenSim models read without OpenSim, and their conversion.

- :mod:`~mrsolve.models.osim`: `.osim` (OpenSim 3 and 4) -> :class:`Model`;
- :mod:`~mrsolve.models.scale`: an OpenSim 4 document scaled as OpenSim's
  ``Model::scale`` does; :mod:`~mrsolve.models.marker_set`: its markers
  (marker set files, dropped and moved); :mod:`~mrsolve.models.osim_writer`:
  the document written back;
- :mod:`~mrsolve.models.urdf_reader`: a URDF robot -> :class:`Model`;
- :mod:`~mrsolve.models.model`: the immutable model description;
- :mod:`~mrsolve.models.functions`: OpenSim's Function types;
- :mod:`~mrsolve.models.function_xml`: reading them from `.osim` elements;
- :mod:`~mrsolve.models.chain`, :mod:`~mrsolve.models.urdf`: joints as URDF;
- :mod:`~mrsolve.models.convert`: URDF + muscle JSON + STL meshes;
- :mod:`~mrsolve.models.conversion_reader`: a conversion read back -> :class:`Model`;
- :mod:`~mrsolve.models.meshes`: VTP meshes;
- :mod:`~mrsolve.models.exceptions`: the errors, one root class.
"""

from .conversion_reader import read_conversion
from .convert import Conversion, cached_conversion, convert
from .exceptions import DataFileError, ModelFileError, MrsolveError, UnsupportedElementError
from .model import (
    Body,
    Coordinate,
    CoordinateCoupler,
    Joint,
    Marker,
    Model,
    Muscle,
    PathWrap,
    WrapCylinder,
    WrapEllipsoid,
    WrapObject,
    WrapSphere,
    WrapTorus,
)
from .osim import read_osim, read_osim_document
from .osim_writer import write_osim
from .scale import scale_document
from .urdf_reader import read_urdf

__all__ = [
    "Body",
    "Conversion",
    "Coordinate",
    "CoordinateCoupler",
    "DataFileError",
    "Joint",
    "Marker",
    "Model",
    "ModelFileError",
    "MrsolveError",
    "Muscle",
    "PathWrap",
    "UnsupportedElementError",
    "WrapCylinder",
    "WrapEllipsoid",
    "WrapObject",
    "WrapSphere",
    "WrapTorus",
    "cached_conversion",
    "convert",
    "read_conversion",
    "read_osim",
    "read_osim_document",
    "scale_document",
    "write_osim",
    "read_urdf",
]
