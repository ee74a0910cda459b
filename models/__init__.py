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

from mrsolve.models.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        ".conversion_reader": ("read_conversion",),
        ".convert": (
            "Conversion",
            "cached_conversion",
            "convert",
        ),
        ".exceptions": (
            "DataFileError",
            "ModelFileError",
            "MrsolveError",
            "UnsupportedElementError",
        ),
        ".model": (
            "Body",
            "Coordinate",
            "CoordinateCoupler",
            "Joint",
            "Marker",
            "Model",
            "Muscle",
            "PathWrap",
            "WrapCylinder",
            "WrapEllipsoid",
            "WrapObject",
            "WrapSphere",
            "WrapTorus",
        ),
        ".osim": (
            "read_osim",
            "read_osim_document",
        ),
        ".osim_writer": ("write_osim",),
        ".scale": ("scale_document",),
        ".urdf_reader": ("read_urdf",),
    },
)
