"""Tests for mrsolve.models.meshes: VTP reading, STL/OBJ writing, and that the
converted bone meshes load in Pinocchio (coal/assimp) and yourdfpy (trimesh).

The shared ``.vtp`` files are read in place from ``data_dir()/geometry``;
every output goes to pytest's ``tmp_path``.
"""

from __future__ import annotations

import base64
import dataclasses
import os
import re
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from mrsolve.models import meshes
from mrsolve.models.exceptions import ModelFileError
from mrsolve.models.meshes import Mesh, convert_mesh, read_vtp, write_obj, write_stl
from mrsolve.models.paths import data_dir


def _geometry_dir() -> Path:
    try:
        d = data_dir() / "geometry"
    except Exception:  # noqa: BLE001 - no shared data on this machine
        d = Path("/nonexistent")
    return d


GEOMETRY = _geometry_dir()
VTP_FILES = sorted(GEOMETRY.glob("*.vtp")) if GEOMETRY.is_dir() else []
needs_data = pytest.mark.skipif(not VTP_FILES, reason="shared geometry data not found")

# Not a bone: the treadmill box is 1.75 m long.
NOT_BONES = {"treadmill"}


def _independent_counts(path: Path) -> tuple[int, int, int]:
    """(NumberOfPoints, NumberOfPolys, expected triangles) read with regular
    expressions, independently of the module under test."""
    text = path.read_text()
    n_points = int(re.search(r'NumberOfPoints="(\d+)"', text).group(1))
    n_polys = int(re.search(r'NumberOfPolys="(\d+)"', text).group(1))
    polys = re.search(r"<Polys>(.*?)</Polys>", text, re.S).group(1)
    offs = re.search(r'Name="offsets"[^>]*>(.*?)</DataArray>', polys, re.S).group(1)
    ends = np.array(offs.split(), dtype=np.int64)
    sizes = np.diff(ends, prepend=0)
    return n_points, n_polys, int((sizes - 2).sum()) if len(ends) == n_polys else -1


def _fan_triangles_repeating_a_point(path: Path) -> int:
    """How many triangles of the polygons' fan triangulation repeat a point
    index (degenerate polygons in the file itself), read independently."""
    polys = re.search(r"<Polys>(.*?)</Polys>", path.read_text(), re.S).group(1)
    conn = re.search(r'Name="connectivity"[^>]*>(.*?)</DataArray>', polys, re.S).group(1)
    offs = re.search(r'Name="offsets"[^>]*>(.*?)</DataArray>', polys, re.S).group(1)
    idx = np.array(conn.split(), dtype=np.int64)
    ends = np.array(offs.split(), dtype=np.int64)
    count = 0
    for start, end in zip(np.r_[0, ends[:-1]], ends, strict=True):
        p = idx[start:end]
        for k in range(1, p.size - 1):
            count += len({p[0], p[k], p[k + 1]}) < 3
    return count


def _read_binary_stl(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(normals (k,3), triangles (k,3,3)) of a binary STL file."""
    raw = path.read_bytes()
    assert not raw[:5].lower().startswith(b"solid"), "binary STL header must not say 'solid'"
    (n,) = np.frombuffer(raw[80:84], "<u4")
    assert len(raw) == 84 + 50 * int(n)
    rec = np.frombuffer(
        raw[84:], np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    )
    return rec["n"].astype(float), rec["v"].astype(float)


# --------------------------------------------------------------------------
# The shared bone meshes
# --------------------------------------------------------------------------


def test_shared_geometry_is_present() -> None:
    if not VTP_FILES:
        pytest.skip("shared geometry data not found")
    # The bones of the gait models, among others (the folder grows with the
    # shared models).
    names = {v.stem for v in VTP_FILES}
    assert {"femur_r", "tibia_r", "pelvis", "foot", "talus"} <= names


@needs_data
@pytest.mark.parametrize("vtp", VTP_FILES, ids=lambda p: p.stem)
def test_read_shared_vtp(vtp: Path) -> None:
    mesh = read_vtp(vtp)
    n_points, n_polys, n_tris = _independent_counts(vtp)
    assert mesh.n_vertices == n_points
    assert mesh.n_faces == n_tris
    assert mesh.n_faces >= n_polys > 0
    assert mesh.vertices.dtype == np.float64 and mesh.faces.dtype == np.int64
    assert mesh.faces.min() >= 0 and mesh.faces.max() < n_points
    # A triangle repeats a point only where the file's polygon does.
    f = mesh.faces
    repeats = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    assert repeats.sum() == _fan_triangles_repeating_a_point(vtp)
    lo, hi = mesh.bounds()
    size = hi - lo
    assert np.all(np.isfinite(size))
    assert size.max() > 0.01  # metres, not kilometres: at least 1 cm
    if vtp.stem in NOT_BONES:
        assert size.max() < 2.5
    else:
        assert size.max() < 1.0, f"{vtp.name} is {size.max():.3f} m long: not metres?"
        assert np.abs(np.concatenate([lo, hi])).max() < 1.0


@needs_data
def test_convert_all_shared_meshes(tmp_path: Path) -> None:
    outs = [convert_mesh(v, tmp_path) for v in VTP_FILES]
    assert [o.name for o in outs] == [v.stem + ".stl" for v in VTP_FILES]
    for vtp, out in zip(VTP_FILES, outs, strict=True):
        mesh = read_vtp(vtp)
        normals, tris = _read_binary_stl(out)
        assert len(tris) == mesh.n_faces
        np.testing.assert_allclose(tris, mesh.vertices[mesh.faces], atol=1e-6)
        # Facet normals are unit and agree with the right-hand winding.
        cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        good = np.linalg.norm(cross, axis=1) > 1e-12
        np.testing.assert_allclose(np.linalg.norm(normals[good], axis=1), 1.0, atol=1e-5)
        assert np.all(np.einsum("ij,ij->i", normals[good], cross[good]) > 0)
    # No temporary files left behind.
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(o.name for o in outs)


@needs_data
def test_convert_mesh_skips_up_to_date_output(tmp_path: Path) -> None:
    src_dir = tmp_path / "src"
    src_dir.mkdir()
    src = src_dir / "femur_r.vtp"
    # A symlink keeps the shared data in place while letting the test move
    # the "source" timestamp (os.utime with follow_symlinks=False).
    src.symlink_to(GEOMETRY / "femur_r.vtp")
    out_dir = tmp_path / "out" / "meshes"  # created on demand
    out = convert_mesh(src, out_dir)
    assert out == out_dir / "femur_r.stl" and out.is_file()
    first = out.stat().st_mtime_ns

    # Make the output clearly newer than the source: nothing is rewritten.
    src_mtime = (GEOMETRY / "femur_r.vtp").stat().st_mtime_ns
    os.utime(out, ns=(src_mtime + 10**9, src_mtime + 10**9))
    stamped = out.stat().st_mtime_ns
    assert convert_mesh(src, out_dir) == out
    assert out.stat().st_mtime_ns == stamped

    # An output older than its source is redone.
    os.utime(out, ns=(src_mtime - 10**9, src_mtime - 10**9))
    convert_mesh(src, out_dir)
    assert out.stat().st_mtime_ns > src_mtime
    assert first > 0
    _, tris = _read_binary_stl(out)
    assert len(tris) == 908


@needs_data
def test_convert_mesh_obj(tmp_path: Path) -> None:
    out = convert_mesh(GEOMETRY / "pelvis.vtp", tmp_path, fmt="obj")
    assert out.suffix == ".obj"
    lines = out.read_text().splitlines()
    assert sum(ln.startswith("v ") for ln in lines) == 125
    assert sum(ln.startswith("f ") for ln in lines) == 242
    with pytest.raises(ValueError, match="fmt"):
        convert_mesh(GEOMETRY / "pelvis.vtp", tmp_path, fmt="dae")


# --------------------------------------------------------------------------
# Loading in Pinocchio and yourdfpy
# --------------------------------------------------------------------------

LOAD_MESHES = ("femur_r", "hat_spine", "pelvis", "l_foot")
SCALE = (1.05, 0.95, 1.1)


def _urdf(mesh_files: list[str], scale: tuple[float, float, float]) -> str:
    """A chain of revolute joints, one link per mesh."""
    s = " ".join(repr(x) for x in scale)
    links, joints = [], []
    for i, fn in enumerate(mesh_files):
        links.append(
            f'<link name="l{i}"><visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry>'
            f'<mesh filename="{fn}" scale="{s}"/></geometry></visual></link>'
        )
        if i:
            joints.append(
                f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
                f'<child link="l{i}"/><origin xyz="0 0.1 0"/><axis xyz="0 0 1"/>'
                '<limit lower="-2" upper="2" effort="1" velocity="1"/></joint>'
            )
    return '<?xml version="1.0"?>\n<robot name="meshes">' + "".join(links + joints) + "</robot>"


@pytest.fixture
def converted(tmp_path: Path) -> dict[str, Path]:
    if not VTP_FILES:
        pytest.skip("shared geometry data not found")
    pkg = tmp_path / "pkgroot" / "mrsolve_meshes"
    return {n: convert_mesh(GEOMETRY / f"{n}.vtp", pkg) for n in LOAD_MESHES}


@pytest.mark.parametrize("style", ["absolute", "package"])
def test_converted_mesh_loads_in_pinocchio(
    tmp_path: Path, converted: dict[str, Path], style: str
) -> None:
    pin = pytest.importorskip("pinocchio")
    names = list(converted)
    if style == "absolute":
        files = [str(converted[n]) for n in names]
    else:
        files = [f"package://mrsolve_meshes/{converted[n].name}" for n in names]
    urdf = tmp_path / "model.urdf"
    urdf.write_text(_urdf(files, SCALE))
    model, visual = pin.buildModelsFromUrdf(
        str(urdf), str(tmp_path / "pkgroot"), geometry_types=pin.GeometryType.VISUAL
    )
    assert model.njoints == len(names)  # universe + revolute joints
    assert visual.ngeoms == len(names)
    for obj, n in zip(visual.geometryObjects, names, strict=True):
        mesh = read_vtp(GEOMETRY / f"{n}.vtp")
        assert Path(obj.meshPath).resolve() == converted[n].resolve()
        np.testing.assert_allclose(np.asarray(obj.meshScale).ravel(), SCALE)
        geo = obj.geometry
        assert geo.num_tris == mesh.n_faces
        # assimp joins the repeated STL corners back into shared vertices.
        assert geo.num_vertices == len(np.unique(mesh.faces))
        v = np.asarray(geo.vertices())
        lo, hi = mesh.bounds()
        np.testing.assert_allclose(v.min(axis=0), lo * SCALE, atol=1e-6)
        np.testing.assert_allclose(v.max(axis=0), hi * SCALE, atol=1e-6)


def test_converted_mesh_loads_in_yourdfpy(tmp_path: Path, converted: dict[str, Path]) -> None:
    yourdfpy = pytest.importorskip("yourdfpy")
    names = list(converted)
    urdf = tmp_path / "model.urdf"
    urdf.write_text(_urdf([str(converted[n]) for n in names], SCALE))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        robot = yourdfpy.URDF.load(str(urdf), build_scene_graph=True, load_meshes=True)
    geoms = robot.scene.geometry
    assert len(geoms) == len(names)
    by_faces = sorted(len(g.faces) for g in geoms.values())
    want = sorted(read_vtp(GEOMETRY / f"{n}.vtp").n_faces for n in names)
    assert by_faces == want
    # trimesh applies the URDF scale to the loaded geometry (face counts are
    # distinct among LOAD_MESHES, so they identify the mesh).
    first = read_vtp(GEOMETRY / f"{names[0]}.vtp")
    lo, hi = first.bounds()
    (g0,) = [g for g in geoms.values() if len(g.faces) == first.n_faces]
    np.testing.assert_allclose(g0.bounds[0], lo * SCALE, atol=1e-6)
    np.testing.assert_allclose(g0.bounds[1], hi * SCALE, atol=1e-6)


# --------------------------------------------------------------------------
# Hand-written files
# --------------------------------------------------------------------------

QUAD_POINTS = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.2, 0.0], [0.0, 0.2, 0.0]])


def _vtp(
    *,
    points: str = "0 0 0  0.1 0 0  0.1 0.2 0  0 0.2 0",
    n_points: int = 4,
    conn: str = "0 1 2 3",
    offsets: str = "4",
    n_polys: int = 1,
    extra_piece: str = "",
    root_attrs: str = 'type="PolyData" version="0.1" byte_order="LittleEndian"',
) -> str:
    return f"""<?xml version="1.0"?>
<VTKFile {root_attrs}>
  <PolyData>
    <Piece NumberOfPoints="{n_points}" NumberOfVerts="0" NumberOfLines="0"
           NumberOfStrips="0" NumberOfPolys="{n_polys}">
      {extra_piece}
      <Points>
        <DataArray type="Float32" NumberOfComponents="3" format="ascii">
          {points}
        </DataArray>
      </Points>
      <Polys>
        <DataArray type="Int32" Name="connectivity" format="ascii">{conn}</DataArray>
        <DataArray type="Int32" Name="offsets" format="ascii">{offsets}</DataArray>
      </Polys>
    </Piece>
  </PolyData>
</VTKFile>
"""


def test_quad_round_trip(tmp_path: Path) -> None:
    src = tmp_path / "quad.vtp"
    src.write_text(_vtp())
    mesh = read_vtp(src)
    np.testing.assert_allclose(mesh.vertices, QUAD_POINTS, atol=1e-7)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3]])
    assert mesh.normals is None

    out = convert_mesh(src, tmp_path / "out")
    normals, tris = _read_binary_stl(out)
    np.testing.assert_allclose(tris, QUAD_POINTS[[[0, 1, 2], [0, 2, 3]]], atol=1e-7)
    np.testing.assert_allclose(normals, [[0, 0, 1], [0, 0, 1]])

    # Scaled write; a mirroring scale flips the winding to keep normals outward.
    normals, tris = _read_binary_stl(write_stl(mesh, tmp_path / "s.stl", scale=(2, 3, 4)))
    np.testing.assert_allclose(tris[0], [[0, 0, 0], [0.2, 0, 0], [0.2, 0.6, 0]], atol=1e-6)
    normals, _ = _read_binary_stl(write_stl(mesh, tmp_path / "m.stl", scale=(1, 1, -1)))
    np.testing.assert_allclose(normals, [[0, 0, -1], [0, 0, -1]])
    with pytest.raises(ValueError):
        write_stl(mesh, tmp_path / "bad.stl", scale=(1, 0, 1))

    obj = write_obj(mesh, tmp_path / "quad.obj")
    text = obj.read_text()
    assert "f 1 2 3\nf 1 3 4\n" in text
    assert text.count("\nv ") == 4


def test_fan_triangulation_of_mixed_polygons(tmp_path: Path) -> None:
    # A triangle, then a pentagon: 1 + 3 triangles.
    pts = " ".join(f"{np.cos(a):.6f} {np.sin(a):.6f} 0" for a in np.linspace(0, 6, 8))
    src = tmp_path / "mixed.vtp"
    src.write_text(_vtp(points=pts, n_points=8, conn="0 1 2  3 4 5 6 7", offsets="3 8", n_polys=2))
    mesh = read_vtp(src)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7]])


def test_strips_and_normals(tmp_path: Path) -> None:
    text = """<?xml version="1.0"?>
<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">
 <PolyData>
  <Piece NumberOfPoints="5" NumberOfVerts="1" NumberOfLines="0" NumberOfStrips="1"
         NumberOfPolys="0">
   <PointData Normals="nrm">
    <DataArray type="Float32" Name="other" NumberOfComponents="1" format="ascii">
      1 2 3 4 5</DataArray>
    <DataArray type="Float32" Name="nrm" NumberOfComponents="3" format="ascii">
      0 0 1 0 0 1 0 0 1 0 0 1 0 0 1</DataArray>
   </PointData>
   <Points>
    <DataArray type="Float64" NumberOfComponents="3" format="ascii">
      0 0 0  0 1 0  1 0 0  1 1 0  2 0 0</DataArray>
   </Points>
   <Verts>
    <DataArray type="Int32" Name="connectivity" format="ascii">0</DataArray>
    <DataArray type="Int32" Name="offsets" format="ascii">1</DataArray>
   </Verts>
   <Strips>
    <DataArray type="Int64" Name="connectivity" format="ascii">0 1 2 3 4</DataArray>
    <DataArray type="Int64" Name="offsets" format="ascii">5</DataArray>
   </Strips>
  </Piece>
 </PolyData>
</VTKFile>
"""
    src = tmp_path / "strip.vtp"
    src.write_text(text)
    mesh = read_vtp(src)
    # VTK's strip decomposition: even triangles (i, i+1, i+2), odd (i+1, i, i+2).
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [2, 1, 3], [2, 3, 4]])
    assert mesh.normals is not None
    np.testing.assert_allclose(mesh.normals, np.tile([0, 0, 1.0], (5, 1)))
    # All triangles wind the same way (here: all face -z).
    v = mesh.vertices[mesh.faces]
    assert np.all(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2] < 0)
    obj = write_obj(mesh, tmp_path / "strip.obj").read_text()
    assert obj.count("\nvn ") == 5 and "f 1//1 2//2 3//3" in obj


def test_mesh_is_frozen_and_read_only() -> None:
    mesh = Mesh(QUAD_POINTS, np.array([[0, 1, 2]]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        mesh.vertices = QUAD_POINTS  # type: ignore[misc]
    with pytest.raises(ValueError):
        mesh.vertices[0, 0] = 1.0
    with pytest.raises(ValueError):
        Mesh(QUAD_POINTS, np.array([[0, 1, 4]]))
    with pytest.raises(ValueError):
        Mesh(QUAD_POINTS[:, :2], np.array([[0, 1, 2]]))


# --- binary encodings, built the way VTK writes them ---------------------


def _b64_inline(values: np.ndarray, compressed: bool, header: str = "<u4") -> str:
    data = values.tobytes()
    if not compressed:
        return base64.b64encode(np.array([len(data)], header).tobytes() + data).decode()
    block = 1 << 15
    chunks = [data[i : i + block] for i in range(0, len(data), block)] or [b""]
    comp = [zlib.compress(c) for c in chunks]
    hdr = np.array([len(chunks), block, len(chunks[-1]), *map(len, comp)], header)
    return base64.b64encode(hdr.tobytes()).decode() + base64.b64encode(b"".join(comp)).decode()


def _raw_appended(values: np.ndarray, compressed: bool, header: str = "<u4") -> bytes:
    data = values.tobytes()
    if not compressed:
        return np.array([len(data)], header).tobytes() + data
    comp = zlib.compress(data)
    return np.array([1, len(data), len(data), len(comp)], header).tobytes() + comp


def _binary_vtp(mode: str, compressed: bool, header_type: str = "UInt32") -> bytes:
    """The 200-point, 150-quad grid as VTK would write it in ``mode``
    ("binary", "appended-raw", "appended-base64")."""
    header = "<u4" if header_type == "UInt32" else "<u8"
    n = 11
    xs, ys = np.meshgrid(np.arange(n) * 0.01, np.arange(2 * n - 2) * 0.01)
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1).astype("<f4")
    quads = []
    for j in range(2 * n - 3):
        for i in range(n - 1):
            a = j * n + i
            quads.append([a, a + 1, a + n + 1, a + n])
    conn = np.array(quads, "<i4").ravel()
    offs = (np.arange(len(quads), dtype="<i8") + 1) * 4
    arrays = [pts.ravel(), conn, offs]
    types = ["Float32", "Int32", "Int64"]
    comp_attr = ' compressor="vtkZLibDataCompressor"' if compressed else ""
    head = (
        f'<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" '
        f'byte_order="LittleEndian" header_type="{header_type}"{comp_attr}>\n'
        f'<PolyData><Piece NumberOfPoints="{len(pts)}" NumberOfPolys="{len(quads)}">\n'
    )
    if mode == "binary":
        bodies = [_b64_inline(a, compressed, header) for a in arrays]
        els = [
            f'<DataArray type="{t}" {nm} format="binary">\n  {b}\n</DataArray>'
            for t, nm, b in zip(types, _NAMES, bodies, strict=True)
        ]
        tail = b""
    else:
        if mode == "appended-raw":
            blobs = [_raw_appended(a, compressed, header) for a in arrays]
        else:
            blobs = [
                _b64_inline(a, compressed, header).encode()
                if compressed
                else base64.b64encode(np.array([a.nbytes], header).tobytes())
                + base64.b64encode(a.tobytes())
                for a in arrays
            ]
        starts = np.cumsum([0] + [len(b) for b in blobs[:-1]])
        els = [
            f'<DataArray type="{t}" {nm} format="appended" offset="{o}"/>'
            for t, nm, o in zip(types, _NAMES, starts, strict=True)
        ]
        enc = "raw" if mode == "appended-raw" else "base64"
        tail = (
            f'<AppendedData encoding="{enc}">\n   _'.encode()
            + b"".join(blobs)
            + (b"\n</AppendedData>\n")
        )
    body = f"<Points>{els[0]}</Points>\n<Polys>{els[1]}\n{els[2]}</Polys>\n</Piece></PolyData>\n"
    return (head + body).encode() + tail + b"</VTKFile>\n"


_NAMES = ['NumberOfComponents="3"', 'Name="connectivity"', 'Name="offsets"']


@pytest.mark.parametrize("mode", ["binary", "appended-raw", "appended-base64"])
@pytest.mark.parametrize("compressed", [False, True], ids=["plain", "zlib"])
@pytest.mark.parametrize("header_type", ["UInt32", "UInt64"])
def test_binary_encodings(tmp_path: Path, mode: str, compressed: bool, header_type: str) -> None:
    src = tmp_path / "grid.vtp"
    src.write_bytes(_binary_vtp(mode, compressed, header_type))
    mesh = read_vtp(src)
    assert mesh.n_vertices == 11 * 20
    assert mesh.n_faces == 2 * 10 * 19
    lo, hi = mesh.bounds()
    np.testing.assert_allclose(lo, [0, 0, 0], atol=1e-7)
    np.testing.assert_allclose(hi, [0.1, 0.19, 0], atol=1e-6)
    np.testing.assert_array_equal(mesh.faces[:2], [[0, 1, 12], [0, 12, 11]])


def test_real_vtk_compressed_block() -> None:
    """A zlib-compressed Float32 points array exactly as VTK writes it (four
    corners of the unit square)."""
    ctx = meshes._Ctx("<", "<u4", True, None, None, [])
    got = meshes._decode_b64_inline(
        "AQAAAACAAAAwAAAAFQAAAA==eAFjYEAGDfYIHoiNzmdgAAA65AL9", np.dtype("<f4"), ctx
    )
    np.testing.assert_array_equal(got.reshape(-1, 3), [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])


# --- malformed input -----------------------------------------------------

MALFORMED = {
    "empty": "",
    "not_xml": "this is not xml <<<",
    "truncated": _vtp()[:300],
    "wrong_root": '<?xml version="1.0"?><VTKFile type="UnstructuredGrid"></VTKFile>',
    "no_piece": '<VTKFile type="PolyData"><PolyData></PolyData></VTKFile>',
    "bad_number": _vtp(points="0 0 0  0.1 0 0  0.1 zero 0  0 0.2 0"),
    "nan_point": _vtp(points="0 0 0  0.1 0 0  0.1 nan 0  0 0.2 0"),
    "points_count": _vtp(n_points=5),
    "index_range": _vtp(conn="0 1 2 4"),
    "offsets_end": _vtp(offsets="5"),
    "polys_count": _vtp(n_polys=2),
    "two_point_poly": _vtp(conn="0 1  1 2 3", offsets="2 5", n_polys=2),
    "bad_type": _vtp().replace('type="Float32"', 'type="Float128"'),
    "bad_format": _vtp().replace('format="ascii"', 'format="hex"', 1),
    "bad_base64": _vtp().replace('format="ascii"', 'format="binary"', 1),
    "lz4": _vtp(
        root_attrs='type="PolyData" byte_order="LittleEndian" compressor="vtkLZ4DataCompressor"'
    ).replace('format="ascii"', 'format="binary"', 1),
    "appended_missing": _vtp().replace('format="ascii"', 'format="appended" offset="0"', 1),
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_vtp_raises(tmp_path: Path, name: str) -> None:
    src = tmp_path / f"{name}.vtp"
    src.write_text(MALFORMED[name])
    with pytest.raises(ModelFileError) as info:
        read_vtp(src)
    err = info.value
    assert err.path == str(src) and err.element == "" and err.problem
    assert str(src) in str(err)
    # convert_mesh reports the same error and leaves nothing behind.
    with pytest.raises(ModelFileError):
        convert_mesh(src, tmp_path / "out")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_missing_file_raises(tmp_path: Path) -> None:
    missing = tmp_path / "nope.vtp"
    with pytest.raises(ModelFileError, match="not found") as info:
        read_vtp(missing)
    assert info.value.path == str(missing)
    with pytest.raises(ModelFileError, match="not found"):
        convert_mesh(missing, tmp_path)
