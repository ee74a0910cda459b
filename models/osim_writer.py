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
