"""Bone meshes: read OpenSim's VTK XML PolyData (``.vtp``) files and write them
as binary STL (or Wavefront OBJ) for URDF ``<mesh>`` elements.

Binary STL is the default output because it is the one format that every
consumer in the pipeline reads without extra dependencies or options:
Pinocchio's URDF loader (coal's ``MeshLoader`` through assimp), yourdfpy
(trimesh) and meshcat. It is compact (50 bytes a triangle), has no material
or texture side files, and assimp and trimesh both merge its repeated corner
vertices back into a shared-vertex mesh on load. OBJ is offered too (it keeps
the shared vertices and the file's point normals) but is not the default.

Units: vertices are kept exactly as stored in the ``.vtp`` file, which for
OpenSim geometry is metres in the body's frame. Meshes are normally written
unscaled; the URDF ``<mesh filename=... scale="sx sy sz"/>`` carries the
OpenSim ``scale_factors``.

VTP features handled:

- ``<Points>`` with a 3-component array (any float or int type);
- ``<Polys>`` (``connectivity`` + ``offsets``), polygons with more than three
  corners fan-triangulated (``v0 v1 v2``, ``v0 v2 v3``, ...);
- ``<Strips>`` (triangle strips, decomposed with VTK's alternating winding);
- ``<Verts>`` and ``<Lines>`` are read past and ignored (no surface);
- point normals in ``<PointData>`` (the array named by ``Normals="..."``, or
  an array called ``Normals`` with 3 components);
- several ``<Piece>`` elements (concatenated);
- ``format="ascii"``, ``format="binary"`` (base64, with or without
  ``compressor="vtkZLibDataCompressor"``, ``header_type`` UInt32 or UInt64,
  either byte order) and ``format="appended"`` with ``encoding="raw"`` or
  ``"base64"``. Other compressors (LZ4, LZMA) raise ``ModelFileError``.
"""

from __future__ import annotations

import base64
import os
import re
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .exceptions import ModelFileError
from .files import write_atomic

__all__ = [
    "Mesh",
    "read_vtp",
    "write_stl",
    "write_obj",
    "convert_mesh",
    "stl_bytes",
    "obj_text",
    "MESH_FORMATS",
]

#: Output formats ``convert_mesh`` can write, by file suffix.
MESH_FORMATS = ("stl", "obj")

_VTK_TYPES = {
    "Int8": "i1",
    "UInt8": "u1",
    "Int16": "i2",
    "UInt16": "u2",
    "Int32": "i4",
    "UInt32": "u4",
    "Int64": "i8",
    "UInt64": "u8",
    "Float32": "f4",
    "Float64": "f8",
    # Legacy spellings written by old VTK versions.
    "Char": "i1",
    "UnsignedChar": "u1",
    "Short": "i2",
    "UnsignedShort": "u2",
    "Int": "i4",
    "UnsignedInt": "u4",
    "Long": "i8",
    "UnsignedLong": "u8",
    "Float": "f4",
    "Double": "f8",
    "IdType": "i8",
}


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh.

    Attributes:
        vertices: (n, 3) float64 point coordinates, in the units of the source
            file (metres for OpenSim geometry), in the body frame.
        faces: (k, 3) int64 vertex indices of the triangles, counter-clockwise
            seen from outside as in the source file.
        normals: (n, 3) float64 point normals (unit length as stored) or None
            when the file has none.

    The arrays are made read-only on construction.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        f = np.ascontiguousarray(self.faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"vertices must be (n, 3), got {v.shape}")
        if f.size == 0:
            f = f.reshape(0, 3)
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"faces must be (k, 3), got {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError("face index out of range")
        v.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        if self.normals is not None:
            n = np.ascontiguousarray(self.normals, dtype=np.float64)
            if n.shape != v.shape:
                raise ValueError(f"normals must be {v.shape}, got {n.shape}")
            n.setflags(write=False)
            object.__setattr__(self, "normals", n)

    @property
    def n_vertices(self) -> int:
        """Number of points."""
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        """Number of triangles."""
        return int(self.faces.shape[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min corner, max corner) of the vertices' axis-aligned box, in file
        units (m). Both are zeros for a mesh without vertices."""
        if self.n_vertices == 0:
            return np.zeros(3), np.zeros(3)
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------


class _Bad(Exception):
    """Internal: a problem with the file's content, turned into
    ModelFileError by read_vtp."""


@dataclass
class _Ctx:
    """What decoding a DataArray needs from the file as a whole."""

    byte_order: str  # "<" or ">"
    header: str  # numpy dtype of binary block headers, e.g. "<u4"
    compressed: bool
    appended: bytes | None  # raw appended bytes (after the "_"), or None
    appended_b64: str | None  # base64 appended text (after the "_"), or None
    appended_offsets: list[int]  # all offsets used by DataArrays, sorted


def _b64len(nbytes: int) -> int:
    """Characters base64 takes for ``nbytes`` bytes (with padding)."""
    return -(-nbytes // 3) * 4


def _decode_b64_inline(text: str, dtype: np.dtype, ctx: _Ctx) -> np.ndarray:
    """Decode a base64 DataArray body (inline binary or appended base64)."""
    text = "".join(text.split())
    hdr = np.dtype(ctx.header)
    hb = hdr.itemsize
    try:
        if ctx.compressed:
            nblocks = int(np.frombuffer(base64.b64decode(text[: _b64len(hb)])[:hb], hdr)[0])
            hlen = _b64len(hb * (3 + nblocks))
            header = np.frombuffer(base64.b64decode(text[:hlen])[: hb * (3 + nblocks)], hdr)
            data = base64.b64decode(text[hlen:])
            return _inflate(header, data, dtype)
        raw = base64.b64decode(text)
        nbytes = int(np.frombuffer(raw[:hb], hdr)[0])
        if len(raw) - hb < nbytes:
            # Header and data were base64-encoded separately (the header's
            # padding stopped the decoder): decode the data part on its own.
            raw = base64.b64decode(text[_b64len(hb) :])
        else:
            raw = raw[hb:]
        if len(raw) < nbytes:
            raise _Bad(f"binary array holds {len(raw)} bytes, its header says {nbytes}")
        return np.frombuffer(raw[:nbytes], dtype)
    except (ValueError, IndexError, zlib.error) as e:
        raise _Bad(f"cannot decode binary array: {e}") from None


def _inflate(header: np.ndarray, data: bytes, dtype: np.dtype) -> np.ndarray:
    """Decompress zlib blocks described by a VTK compression header
    ``[nblocks, block_size, last_block_size, csize_0, ...]``."""
    nblocks = int(header[0])
    sizes = header[3 : 3 + nblocks].astype(np.int64)
    if len(sizes) != nblocks:
        raise _Bad("truncated compression header")
    ends = np.cumsum(sizes)
    if nblocks and ends[-1] > len(data):
        raise _Bad("compressed array shorter than its header says")
    starts = ends - sizes
    out = b"".join(zlib.decompress(data[s:e]) for s, e in zip(starts, ends, strict=True))
    return np.frombuffer(out, dtype)


def _decode_raw_appended(offset: int, dtype: np.dtype, ctx: _Ctx) -> np.ndarray:
    """Decode an array stored at ``offset`` in raw appended data."""
    buf = ctx.appended
    assert buf is not None
    hdr = np.dtype(ctx.header)
    hb = hdr.itemsize
    try:
        if ctx.compressed:
            nblocks = int(np.frombuffer(buf[offset : offset + hb], hdr)[0])
            hlen = hb * (3 + nblocks)
            header = np.frombuffer(buf[offset : offset + hlen], hdr)
            return _inflate(header, buf[offset + hlen :], dtype)
        nbytes = int(np.frombuffer(buf[offset : offset + hb], hdr)[0])
        chunk = buf[offset + hb : offset + hb + nbytes]
        if len(chunk) < nbytes:
            raise _Bad("appended data shorter than an array's header says")
        return np.frombuffer(chunk, dtype)
    except (ValueError, IndexError, zlib.error) as e:
        raise _Bad(f"cannot decode appended array at offset {offset}: {e}") from None


def _read_array(el: ET.Element, ctx: _Ctx, what: str) -> np.ndarray:
    """The values of one ``<DataArray>`` as a flat numpy array."""
    vtype = el.get("type", "")
    code = _VTK_TYPES.get(vtype)
    if code is None:
        raise _Bad(f"{what}: unsupported DataArray type {vtype!r}")
    fmt = el.get("format", "ascii").lower()
    if fmt == "ascii":
        text = el.text or ""
        try:
            return np.array(text.split(), dtype=np.float64 if code[0] == "f" else np.int64)
        except ValueError:
            bad = next((t for t in text.split() if not _is_number(t)), "?")
            raise _Bad(f"{what}: not a number in ascii DataArray: {bad[:40]!r}") from None
    dtype = np.dtype(ctx.byte_order + code)
    if fmt == "binary":
        return _decode_b64_inline(el.text or "", dtype, ctx)
    if fmt == "appended":
        try:
            offset = int(el.get("offset", ""))
        except ValueError:
            raise _Bad(f"{what}: appended DataArray without a valid offset") from None
        if ctx.appended is not None:
            return _decode_raw_appended(offset, dtype, ctx)
        if ctx.appended_b64 is not None:
            later = [o for o in ctx.appended_offsets if o > offset]
            end = later[0] if later else len(ctx.appended_b64)
            return _decode_b64_inline(ctx.appended_b64[offset:end], dtype, ctx)
        raise _Bad(f"{what}: format='appended' but the file has no <AppendedData>")
    raise _Bad(f"{what}: unsupported DataArray format {fmt!r}")


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _cells(piece: ET.Element, tag: str, ctx: _Ctx, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(connectivity, offsets) of the ``<Polys>``/``<Strips>`` section; empty
    arrays when absent. Offsets are the end index of each cell."""
    sec = piece.find(tag)
    empty = np.zeros(0, np.int64)
    if sec is None:
        return empty, empty
    arrays = {a.get("Name"): a for a in sec.findall("DataArray")}
    if "connectivity" not in arrays or "offsets" not in arrays:
        if not arrays:
            return empty, empty
        raise _Bad(f"<{tag}> needs DataArrays named 'connectivity' and 'offsets'")
    conn = _read_array(arrays["connectivity"], ctx, f"{tag}/connectivity").astype(np.int64)
    offs = _read_array(arrays["offsets"], ctx, f"{tag}/offsets").astype(np.int64)
    if len(offs) and offs[0] == 0:
        # VTK >= 9 "new style" offsets may carry a leading 0; ours are ends.
        offs = offs[1:]
    if len(offs) == 0:
        if len(conn):
            raise _Bad(f"<{tag}>: connectivity without offsets")
        return empty, empty
    sizes = np.diff(offs, prepend=0)
    if np.any(sizes <= 0) or offs[-1] != len(conn):
        raise _Bad(
            f"<{tag}>: offsets must increase and end at len(connectivity)={len(conn)}, "
            f"last offset is {offs[-1]}"
        )
    if len(conn) and (conn.min() < 0 or conn.max() >= n_points):
        raise _Bad(
            f"<{tag}>: point index {int(conn.max()) if conn.max() >= n_points else int(conn.min())}"
            f" outside 0..{n_points - 1}"
        )
    return conn, offs


def _fan(conn: np.ndarray, offs: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons: (k, 3) int64 triangles."""
    if len(offs) == 0:
        return np.zeros((0, 3), np.int64)
    sizes = np.diff(offs, prepend=0)
    if np.any(sizes < 3):
        i = int(np.argmax(sizes < 3))
        raise _Bad(f"<Polys>: polygon {i} has {int(sizes[i])} points, needs at least 3")
    starts = offs - sizes
    ntri = sizes - 2
    first = np.repeat(starts, ntri)
    # j = 1 .. size-2 within each polygon
    j = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    return np.stack([conn[first], conn[first + j], conn[first + j + 1]], axis=1)


def _strips(conn: np.ndarray, offs: np.ndarray) -> np.ndarray:
    """Decompose triangle strips as VTK does: triangle i of a strip is
    ``(p_i, p_i+1, p_i+2)`` for even i and ``(p_i+1, p_i, p_i+2)`` for odd i."""
    if len(offs) == 0:
        return np.zeros((0, 3), np.int64)
    sizes = np.diff(offs, prepend=0)
    if np.any(sizes < 3):
        i = int(np.argmax(sizes < 3))
        raise _Bad(f"<Strips>: strip {i} has {int(sizes[i])} points, needs at least 3")
    starts = offs - sizes
    ntri = sizes - 2
    i = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    base = np.repeat(starts, ntri) + i
    odd = (i % 2).astype(bool)
    a = np.where(odd, base + 1, base)
    b = np.where(odd, base, base + 1)
    return np.stack([conn[a], conn[b], conn[base + 2]], axis=1)


def _split_appended(raw: bytes) -> tuple[bytes, bytes | None, str | None]:
    """Cut ``<AppendedData>`` out of the file so the rest parses as XML.

    Returns (xml bytes without the appended block, raw appended bytes or
    None, base64 appended text or None)."""
    start = raw.find(b"<AppendedData")
    if start < 0:
        return raw, None, None
    tag_end = raw.find(b">", start)
    end = raw.rfind(b"</AppendedData>")
    if tag_end < 0 or end < tag_end:
        raise _Bad("<AppendedData> is not closed")
    tag = raw[start : tag_end + 1].decode("ascii", "replace")
    m = re.search(r'encoding\s*=\s*"([^"]*)"', tag)
    encoding = m.group(1).lower() if m else "raw"
    under = raw.find(b"_", tag_end, end)
    if under < 0:
        raise _Bad("<AppendedData> lacks the '_' marker before its data")
    body = raw[under + 1 : end]
    xml = raw[:start] + raw[end + len(b"</AppendedData>") :]
    if encoding == "raw":
        return xml, body, None
    if encoding == "base64":
        return xml, None, "".join(body.decode("ascii", "replace").split())
    raise _Bad(f"unsupported <AppendedData> encoding {encoding!r}")


def read_vtp(path: str | os.PathLike[str]) -> Mesh:
    """Read a VTK XML PolyData file into a triangle ``Mesh``.

    Args:
        path: The ``.vtp`` file.

    Returns:
        The mesh, vertices in the file's units (m for OpenSim geometry). Point
        order is the file's, so ``n_vertices`` equals the sum of the pieces'
        ``NumberOfPoints``; polygons come first, fan-triangulated in file
        order, then triangle strips.

    Raises:
        ModelFileError: The file is missing or unreadable, not VTK PolyData, or
            malformed (bad numbers, indices out of range, counts that disagree
            with ``NumberOfPoints``/``NumberOfPolys``, unsupported encoding).
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ModelFileError(str(p), "", "mesh file not found") from None
    except OSError as e:
        raise ModelFileError(str(p), "", f"cannot read mesh file: {e.strerror or e}") from None
    try:
        return _parse(raw)
    except _Bad as e:
        raise ModelFileError(str(p), "", f"malformed VTP: {e}") from None


def _parse(raw: bytes) -> Mesh:
    xml, app_raw, app_b64 = _split_appended(raw)
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as e:
        raise _Bad(f"not well-formed XML ({e})") from None
    if root.tag != "VTKFile" or root.get("type") != "PolyData":
        raise _Bad(
            f'expected <VTKFile type="PolyData">, found <{root.tag}'
            f"{' type=' + repr(root.get('type')) if root.get('type') else ''}>"
        )
    order = "<" if root.get("byte_order", "LittleEndian") == "LittleEndian" else ">"
    htype = _VTK_TYPES.get(root.get("header_type", "UInt32"))
    if htype not in ("u4", "u8"):
        raise _Bad(f"unsupported header_type {root.get('header_type')!r}")
    compressor = root.get("compressor", "")
    uses_binary = any(a.get("format", "ascii").lower() != "ascii" for a in root.iter("DataArray"))
    if uses_binary and compressor and compressor != "vtkZLibDataCompressor":
        raise _Bad(f"unsupported compressor {compressor!r} (only vtkZLibDataCompressor)")
    offsets = sorted(
        {int(a.get("offset")) for a in root.iter("DataArray") if a.get("offset", "").isdigit()}
    )
    ctx = _Ctx(
        byte_order=order,
        header=order + htype,
        compressed=bool(compressor),
        appended=app_raw,
        appended_b64=app_b64,
        appended_offsets=offsets,
    )
    poly = root.find("PolyData")
    if poly is None:
        raise _Bad("no <PolyData> element")
    pieces = poly.findall("Piece")
    if not pieces:
        raise _Bad("no <Piece> element")

    all_v: list[np.ndarray] = []
    all_f: list[np.ndarray] = []
    all_n: list[np.ndarray | None] = []
    base = 0
    for k, piece in enumerate(pieces):
        try:
            n_points = int(piece.get("NumberOfPoints", ""))
            n_polys = int(piece.get("NumberOfPolys", "0"))
            n_strips = int(piece.get("NumberOfStrips", "0"))
        except ValueError:
            raise _Bad(
                f"<Piece> {k}: NumberOfPoints/Polys/Strips missing or not integers"
            ) from None
        pts_el = piece.find("Points/DataArray")
        if pts_el is None:
            if n_points:
                raise _Bad(f"<Piece> {k}: no <Points><DataArray>")
            pts = np.zeros((0, 3))
        else:
            ncomp = int(pts_el.get("NumberOfComponents", "3"))
            if ncomp != 3:
                raise _Bad(f"<Piece> {k}: Points have {ncomp} components, need 3")
            flat = _read_array(pts_el, ctx, "Points").astype(np.float64)
            if flat.size != 3 * n_points:
                raise _Bad(
                    f"<Piece> {k}: NumberOfPoints={n_points} but Points holds "
                    f"{flat.size} values ({flat.size / 3:g} points)"
                )
            pts = flat.reshape(-1, 3)
        if not np.all(np.isfinite(pts)):
            raise _Bad(f"<Piece> {k}: Points contain NaN or infinite values")
        conn, offs = _cells(piece, "Polys", ctx, n_points)
        if len(offs) != n_polys:
            raise _Bad(f"<Piece> {k}: NumberOfPolys={n_polys} but <Polys> has {len(offs)}")
        sconn, soffs = _cells(piece, "Strips", ctx, n_points)
        if len(soffs) != n_strips:
            raise _Bad(f"<Piece> {k}: NumberOfStrips={n_strips} but <Strips> has {len(soffs)}")
        tris = np.concatenate([_fan(conn, offs), _strips(sconn, soffs)])
        all_v.append(pts)
        all_f.append(tris + base)
        all_n.append(_normals(piece, ctx, n_points, k))
        base += n_points

    normals = None
    if all(n is not None for n in all_n):
        normals = np.concatenate(all_n)  # type: ignore[arg-type]
    return Mesh(np.concatenate(all_v), np.concatenate(all_f), normals)


def _normals(piece: ET.Element, ctx: _Ctx, n_points: int, k: int) -> np.ndarray | None:
    """The piece's point normals, (n, 3), or None."""
    pd = piece.find("PointData")
    if pd is None:
        return None
    name = pd.get("Normals")
    el = None
    for a in pd.findall("DataArray"):
        if (name and a.get("Name") == name) or (not name and a.get("Name") == "Normals"):
            el = a
            break
    if el is None or el.get("NumberOfComponents", "1") != "3":
        return None
    flat = _read_array(el, ctx, "PointData/Normals").astype(np.float64)
    if flat.size != 3 * n_points:
        raise _Bad(f"<Piece> {k}: Normals hold {flat.size} values, need {3 * n_points}")
    return flat.reshape(-1, 3)


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------

_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def _scaled(mesh: Mesh, scale: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Vertices multiplied by ``scale`` and faces, reversed in winding when the
    scale mirrors (odd number of negative factors) so normals stay outward."""
    s = np.asarray(scale, dtype=np.float64).reshape(-1)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s == 0):
        raise ValueError(f"scale must be 3 finite non-zero factors, got {scale!r}")
    v = mesh.vertices * s
    f = mesh.faces
    if np.prod(np.sign(s)) < 0:
        f = f[:, ::-1]
    return v, f


def stl_bytes(mesh: Mesh, scale: Sequence[float] = (1.0, 1.0, 1.0)) -> bytes:
    """The binary STL encoding of ``mesh`` (coordinates times ``scale``,
    float32, file units); facet normals are computed from the triangles
    (zero for degenerate ones)."""
    v, f = _scaled(mesh, scale)
    tri = v[f]  # (k, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
    rec = np.zeros(len(f), _STL_RECORD)
    rec["normal"] = n
    rec["v"] = tri
    # The header must not start with "solid": some readers then take the
    # file for ASCII STL.
    header = b"mrsolve binary STL (units as source, m)".ljust(80, b" ")
    return header + np.uint32(len(f)).tobytes() + rec.tobytes()


def write_stl(
    mesh: Mesh,
    path: str | os.PathLike[str],
    scale: Sequence[float] = (1.0, 1.0, 1.0),
) -> Path:
    """Write ``mesh`` as binary STL, atomically.

    Args:
        mesh: The mesh.
        path: Output file (parents are created).
        scale: Factors (sx, sy, sz) applied to the coordinates before writing;
            normally leave at 1 and put the scale in the URDF ``<mesh>``.

    Returns:
        The path written.

    Raises:
        ModelFileError: The file cannot be written.
    """
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(out, stl_bytes(mesh, scale))
    except OSError as e:
        raise ModelFileError(str(out), "", f"cannot write mesh: {e.strerror or e}") from None
    return out


def obj_text(mesh: Mesh, scale: Sequence[float] = (1.0, 1.0, 1.0)) -> str:
    """The Wavefront OBJ text of ``mesh`` (coordinates times ``scale``,
    shared vertices, point normals when the mesh has them, 1-based faces)."""
    v, f = _scaled(mesh, scale)
    lines = ["# mrsolve mesh (units as source, m)"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v.tolist()]
    fi = f + 1
    if mesh.normals is not None:
        s = np.asarray(scale, dtype=np.float64)
        nn = mesh.normals / s  # normals transform with the inverse scale
        ln = np.linalg.norm(nn, axis=1, keepdims=True)
        nn = np.divide(nn, ln, out=np.zeros_like(nn), where=ln > 0)
        lines += [f"vn {x:.6g} {y:.6g} {z:.6g}" for x, y, z in nn.tolist()]
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in fi.tolist()]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in fi.tolist()]
    return "\n".join(lines) + "\n"


def write_obj(
    mesh: Mesh,
    path: str | os.PathLike[str],
    scale: Sequence[float] = (1.0, 1.0, 1.0),
) -> Path:
    """Write ``mesh`` as Wavefront OBJ (no material file), atomically.

    Args:
        mesh: The mesh.
        path: Output file (parents are created).
        scale: Factors (sx, sy, sz) applied to the coordinates before writing.

    Returns:
        The path written.

    Raises:
        ModelFileError: The file cannot be written.
    """
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(out, obj_text(mesh, scale).encode("ascii"))
    except OSError as e:
        raise ModelFileError(str(out), "", f"cannot write mesh: {e.strerror or e}") from None
    return out


def convert_mesh(
    vtp_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    fmt: str = "stl",
) -> Path:
    """Convert one ``.vtp`` file to ``out_dir/<stem>.<fmt>``, unscaled.

    Does nothing (and reads nothing but timestamps) when the output exists
    and is newer than the source. The write is atomic (temporary file and
    ``os.replace``), so concurrent conversions are safe.

    Args:
        vtp_path: The source mesh.
        out_dir: Folder for the output (created if needed).
        fmt: ``"stl"`` (binary, default) or ``"obj"``.

    Returns:
        The output path.

    Raises:
        ModelFileError: The source is missing or malformed, or the output
            cannot be written.
        ValueError: ``fmt`` is not one of ``MESH_FORMATS``.
    """
    if fmt not in MESH_FORMATS:
        raise ValueError(f"fmt must be one of {MESH_FORMATS}, got {fmt!r}")
    src = Path(vtp_path)
    out = Path(out_dir) / f"{src.stem}.{fmt}"
    try:
        src_mtime = src.stat().st_mtime_ns
    except FileNotFoundError:
        raise ModelFileError(str(src), "", "mesh file not found") from None
    except OSError as e:
        raise ModelFileError(str(src), "", f"cannot read mesh file: {e.strerror or e}") from None
    try:
        if out.stat().st_mtime_ns > src_mtime:
            return out
    except OSError:
        pass
    mesh = read_vtp(src)
    return write_stl(mesh, out) if fmt == "stl" else write_obj(mesh, out)
