"""The scene of a solve (no browser): muscle path points, the colormap, the
Meshcat commands, the HTML page's content, speed on the complex model, and
the ``view`` command (its errors, a live viewer started and stopped)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.couplers import dependent_values
from mrsolve.kinematics.muscle_paths import body_kinematics, path_geometry, path_points
from mrsolve.kinematics.pipeline import Motion, load_motion
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.kinematics.storage import Table
from mrsolve.kinematics.wrap_segment import DRAW_STEP
from mrsolve.models.osim import read_osim
from mrsolve.ocp.examples import example
from mrsolve.ocp.output import read_result
from mrsolve.viz.cli import main
from mrsolve.viz.colormap import (
    BONE_COLOR,
    GREY,
    GRF_COLOR,
    VIRIDIS,
    WRAP_COLOR,
    WRAP_OPACITY,
    colormap,
    is_high_end,
)
from mrsolve.viz.html import network_references, static_html
from mrsolve.viz.meshcat_commands import quaternions, rgb_int
from mrsolve.viz.scene import WRAP_NODE, build_scene, wrap_shape
from mrsolve.viz.scene_inputs import SceneInputs, scene_inputs
from shared_data import needs_data
from viz_data import fake_result, scene_of, small_solve

# ---- colormap ------------------------------------------------------------------------------


def test_colormap_ends_and_clipping():
    np.testing.assert_allclose(colormap([0.0, 1.0]), VIRIDIS[[0, -1]])
    np.testing.assert_allclose(colormap([-3.0, 7.0]), VIRIDIS[[0, -1]])
    assert colormap(np.zeros((4, 5))).shape == (4, 5, 3)


def test_colormap_lightness_increases():
    rgb = colormap(np.linspace(0, 1, 101))
    luma = rgb @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(np.diff(luma) > 0)


@pytest.mark.parametrize("light", [0.55, 1.0])
def test_high_end_detection(light):
    def px(rgb):
        return np.clip(255 * light * np.asarray(rgb), 0, 255)

    assert is_high_end(px(colormap(np.array([0.85, 0.9, 1.0])))).all()
    assert not is_high_end(px(colormap(np.linspace(0.0, 0.75, 20)))).any()
    assert not is_high_end(px(np.array([GREY, GRF_COLOR, BONE_COLOR]))).any()


def test_quaternions_round_trip():
    rng = np.random.default_rng(1)
    a, _ = np.linalg.qr(rng.normal(size=(50, 3, 3)))
    r = a * np.sign(np.linalg.det(a))[:, None, None]
    x, y, z, w = quaternions(r).T
    back = np.stack(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    ).transpose(2, 0, 1)
    np.testing.assert_allclose(back, r, atol=1e-12)


# ---- path points ---------------------------------------------------------------------------


@needs_data
@pytest.mark.parametrize("name", ["gait10dof18musc", "gait2392"])
def test_path_points_are_the_measured_paths(name):
    ex = example(name)
    motion = load_motion(ex.path("model"), ex.path("ik"))
    q = motion.q[::7]
    pts = path_points(motion.skeleton, q)
    geo = path_geometry(motion.skeleton, q)
    assert len(pts) == q.shape[0] and all(len(f) == len(motion.model.muscles) for f in pts)
    length = np.array([[np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in f] for f in pts])
    np.testing.assert_allclose(length, geo.length, atol=1e-12)
    sel = path_points(motion.skeleton, q[:2], muscles=(motion.model.muscle_names[-1],))
    np.testing.assert_allclose(sel[1][0], pts[1][-1])


# ---- scene ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return small_solve(tmp_path_factory)


def _targets(commands) -> set[str]:
    out = set()
    for c in commands:
        if c["type"] in ("set_object", "set_transform"):
            out.add(c["path"])
            out.add(c["path"] + "/<object>")
    return out


@needs_data
def test_scene_of_the_small_solve(small):
    scene = scene_of(small)
    st = scene.stats
    rows = read_result(small).times.size
    assert st["frames"] == rows == scene.times.size
    assert st["muscles"] == 18 and st["solved_muscles"] == 9
    assert st["meshes"] == 19 and st["fallback_shapes"] == 0
    assert st["force_arrows"] == 2
    assert st["segments"] >= st["muscles"]
    animation = scene.commands[-1]
    assert animation["type"] == "set_animation"
    # Every clip moves something the scene made (bodies are animated groups).
    targets = _targets(scene.commands) | {"/meshcat/mrsolve"}
    bodies = {c["path"].rsplit("/", 1)[0] for c in scene.commands if "/bodies/" in c["path"]}
    for clip in animation["animations"]:
        assert clip["path"] in targets | bodies, clip["path"]
        for track in clip["clip"]["tracks"]:
            times = np.frombuffer(track["times"].data, dtype="<f4")
            assert times.size == rows and times[0] == 0
            assert np.frombuffer(track["values"].data, dtype="<f4").size % rows == 0


@needs_data
def test_unsolved_muscles_are_grey_and_colors_follow_activation(small):
    scene = scene_of(small)
    grey = int(round(255 * GREY[0]))
    colors = {}
    for c in scene.commands:
        if c["type"] == "set_object" and "/muscles/" in c["path"]:
            name = c["path"].split("/muscles/")[1].split("/")[0]
            colors[name] = c["object"]["materials"][0]["color"]
    solved = set(read_result(small).muscles)
    for name, rgb in colors.items():
        is_grey = rgb == (grey << 16 | grey << 8 | grey)
        assert is_grey == (name not in solved), name
    # The animated colors are the colormap of the activations.
    act = read_result(small).table("activations")
    clips = scene.commands[-1]["animations"]
    gastroc = next(c for c in clips if "/muscles/gastroc_r/0/" in c["path"])
    track = next(t for t in gastroc["clip"]["tracks"] if t["name"] == ".material.color")
    rgb = np.frombuffer(track["values"].data, dtype="<f4").reshape(-1, 3)
    np.testing.assert_allclose(rgb, colormap(act.column("gastroc_r")), atol=1e-6)


@needs_data
def test_frames_resample_the_window(small):
    inputs = scene_inputs(read_result(small), frames=50)
    assert inputs.times.size == 50
    scene = build_scene(inputs)
    assert scene.stats["frames"] == 50


@needs_data
def test_complex_model_all_muscles_drawn(tmp_path):
    folder = fake_result(tmp_path / "r", "gait2392", ("soleus_r", "med_gas_r", "glut_med1_r"))
    scene = scene_of(folder, frames=121)
    page = static_html(scene)
    st = scene.stats
    assert st["muscles"] == 92 and st["solved_muscles"] == 3 and st["frames"] == 121
    assert st["meshes"] == 20 and st["force_arrows"] == 2
    assert network_references(page) == []


@needs_data
def test_missing_mesh_drawn_as_a_shape(small, tmp_path):
    inputs = scene_inputs(read_result(small))
    empty = tmp_path / "meshes"
    empty.mkdir()
    st = build_scene(dataclasses.replace(inputs, mesh_dir=empty)).stats
    assert st["meshes"] == 0 and st["fallback_shapes"] == st["bodies"] > 5


# ---- view command --------------------------------------------------------------------------


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    err = [e for e in err if not e.startswith("warning:")]
    assert len(err) == 1, err
    return err[0]


def test_view_missing_folder(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nothing")]) == 2
    assert "no such folder" in _one_error_line(capsys)


def test_view_folder_without_summary(tmp_path, capsys):
    assert main(["view", str(tmp_path), "--html", str(tmp_path / "x.html")]) == 2
    assert "summary.json" in _one_error_line(capsys)
    assert not (tmp_path / "x.html").exists()


@needs_data
def test_view_summary_without_problem(small, tmp_path, capsys):
    folder = tmp_path / "copy"
    folder.mkdir()
    summary = json.loads((small / "summary.json").read_text())
    del summary["problem"]
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / "activations.sto").write_bytes((small / "activations.sto").read_bytes())
    assert main(["view", str(folder), "--no-wait"]) == 2
    assert "records no problem" in _one_error_line(capsys)


@needs_data
def test_view_html_command(small, tmp_path, capsys):
    page = tmp_path / "scene.html"
    assert main(["view", str(small), "--html", str(page)]) == 0
    assert f"wrote {page}" in capsys.readouterr().out
    text = page.read_text()
    assert network_references(text) == []
    assert "muscle activation (viridis)" in text


@needs_data
def test_view_live_no_wait(small, capsys):
    assert main(["view", str(small), "--no-wait"]) == 0
    out = capsys.readouterr().out
    assert "built (--no-wait: the viewer at http://127.0.0.1:" in out


@needs_data
def test_run_then_view(tmp_path, capsys):
    args = ["run", "--example", "gait10dof18musc", "--quiet", "--intervals", "20"]
    assert main([*args, "--out", str(tmp_path), "--view", "--no-wait"]) == 0
    out = capsys.readouterr().out
    assert "results in" in out and "the viewer at http://127.0.0.1:" in out


# ---- wrap surfaces and wrapped muscles -----------------------------------------------------

# Keyframes are float32: positions of a few metres carry ~2e-7 m, unit
# quaternions ~6e-8; composed poses and points derived from them are good to
# about 1e-6 (m, or [-] for rotation entries), so 1e-5 leaves a margin and
# still catches any misplaced surface (their radii are centimetres).
FLOAT32_TOL = 1e-5
# A drawn muscle point counts as on a cylinder when its distance from the
# axis is the radius within this [m]: the float32 keyframes (1e-5 m), and
# far below the 2 mm spacing of the arc points or any chord's sagitta.
ON_SURFACE_TOL = 5e-5
# A path with one PathWrap drawn through arc points 2 mm apart is shorter
# than its length by the chords' deficit, r theta^3 / 24 per step (theta =
# 2 mm / r; 1e-6 m at r = 2 cm): under 1e-4 m for the arcs here. (With
# several PathWraps l_MT is OpenSim's, measured with tangent points cached
# before the last pass, millimetres from the final path that is drawn: see
# mrsolve.kinematics.path_wrapping.)
CHORD_TOL = 1e-4


def _rotation(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (x, y, z, w)."""
    x, y, z, w = np.moveaxis(quat, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _tracks(scene, path: str) -> dict[str, np.ndarray]:
    """The animation tracks of node `path` by property, (n, k) arrays."""
    clip = next(c for c in scene.commands[-1]["animations"] if c["path"] == path)
    n = scene.times.size
    return {
        t["name"][1:]: np.frombuffer(t["values"].data, dtype="<f4").reshape(n, -1).astype(float)
        for t in clip["clip"]["tracks"]
    }


def _node_poses(scene, path: str) -> np.ndarray:
    """(n, 4, 4) poses of a group node (in the root frame): its animation, or
    its one transform when it does not move."""
    m = np.tile(np.eye(4), (scene.times.size, 1, 1))
    if not any(c["path"] == path for c in scene.commands[-1]["animations"]):
        (c,) = (c for c in scene.commands if c["type"] == "set_transform" and c["path"] == path)
        m[:] = np.array(c["matrix"]).reshape(4, 4).T  # three.js: column-major
        return m
    tr = _tracks(scene, path)
    m[:, :3, :3] = _rotation(tr["quaternion"])
    m[:, :3, 3] = tr["position"]
    return m


def _objects(scene, prefix: str) -> dict[str, dict]:
    return {
        c["path"]: c["object"]
        for c in scene.commands
        if c["type"] == "set_object" and c["path"].startswith(prefix + "/")
    }


def _object_matrix(obj: dict) -> np.ndarray:
    return np.array(obj["object"]["matrix"]).reshape(4, 4).T  # three.js: column-major


def _drawn_polyline(scene, muscle: str, t: int) -> np.ndarray:
    """The points of `muscle`'s tube at frame `t`, from its segments' tracks
    (mid point, y turned onto the segment, length as y scale) [m]."""
    base = f"{WRAP_NODE.rsplit('/', 1)[0]}/muscles/{muscle}/"
    clips = [c for c in scene.commands[-1]["animations"] if c["path"].startswith(base)]
    clips.sort(key=lambda c: int(c["path"][len(base) :].split("/")[0]))
    ends = []
    for clip in clips:
        tr = _tracks(scene, clip["path"])
        radius, length = tr["scale"][t, 0], tr["scale"][t, 1]
        if radius < 1e-4:  # a hidden slot (this frame's path has fewer points)
            continue
        half = _rotation(tr["quaternion"][t]) @ np.array([0.0, 0.5 * length, 0.0])
        ends.append((tr["position"][t] - half, tr["position"][t] + half))
    a, b = np.array(ends).transpose(1, 0, 2)
    np.testing.assert_allclose(a[1:], b[:-1], rtol=0, atol=FLOAT32_TOL)  # one polyline
    return np.vstack([a, b[-1:]])


@pytest.fixture(scope="module")
def rajagopal(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rajagopal") / "r"
    fake_result(folder, "rajagopal2016", ("gasmed_r", "vasint_r", "soleus_r"))
    inputs = scene_inputs(read_result(folder))
    return {"folder": folder, "inputs": inputs, "scene": build_scene(inputs)}


def test_wrap_shapes_follow_opensim_conventions():
    model = read_osim(Path(__file__).parent / "data" / "wrapping.osim")
    shapes = {w.name: (w, *wrap_shape(w)) for w in model.wrap_objects}
    w, geom, m = shapes["elbow_roll"]  # a cylinder: three.js y -> wrap frame z
    assert geom["type"] == "CylinderGeometry" and geom["height"] == w.length
    assert geom["radiusTop"] == geom["radiusBottom"] == w.radius
    np.testing.assert_allclose(m[:3, :3] @ [0, 1, 0], w.frame.rotation @ [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(m[:3, 3], w.frame.translation, atol=1e-15)
    w, geom, m = shapes["ring"]  # TorusGeometry lies about its z, as OpenSim's torus
    assert geom["type"] == "TorusGeometry"
    assert (geom["radius"], geom["tube"]) == (w.outer_radius, w.inner_radius)
    np.testing.assert_allclose(m, w.frame.matrix(), atol=0)
    w, geom, m = shapes["forearm_egg"]  # a unit sphere scaled by the semi-axes
    assert geom["type"] == "SphereGeometry" and geom["radius"] == 1.0
    np.testing.assert_allclose(m[:3, :3], w.frame.rotation * w.dimensions, atol=1e-15)
    w, geom, m = shapes["elbow_ball"]
    assert geom["type"] == "SphereGeometry" and geom["radius"] == w.radius


@dataclasses.dataclass
class _Result:
    """What build_scene reads of a result."""

    summary: dict
    label: str
    window: tuple[float, float]


def test_scene_draws_every_wrap_type():
    """wrapping.osim (no shared data): a sphere-, cylinder-, torus- and
    ellipsoid-shaped surface for each of its 7 active objects, none for the
    inactive one, each placed at its body's pose (the upper arm stays put:
    one transform; the forearm moves: animated); paths over ellipsoids and
    tori (whose algorithms may not be there) drawn through their points."""
    model = read_osim(Path(__file__).parent / "data" / "wrapping.osim")
    skel = Skeleton.from_model(model)
    n = 12
    q = np.zeros((n, len(model.coordinates)))
    q[:, 1] = np.linspace(0.1, 2.0, n)
    q = dependent_values(model, q)
    times = np.linspace(0.0, 1.0, n)
    fk = body_kinematics(skel, q, jacobians=False)
    plain = tuple(
        m.name
        for m in model.muscles
        if not any(
            type(model.wrap_object(w.wrap_object)).__name__ in ("WrapEllipsoid", "WrapTorus")
            for w in m.wraps
        )
    )
    drawn = path_points(skel, q, muscles=plain, kinematics=fk)
    points = [
        [
            drawn[t][plain.index(m.name)]
            if m.name in plain
            else np.array([fk.origins[t, model.body_names.index(p.body)] for p in m.path])
            for m in model.muscles
        ]
        for t in range(n)
    ]
    nan = np.full((n, len(model.muscles)), np.nan)
    table = Table(times, model.coordinate_names, q)
    inputs = SceneInputs(
        _Result({}, "test", (0.0, 1.0)),
        Motion(model, table, q),
        Path("/nonexistent"),
        times,
        q,
        fk.rotations,
        fk.origins,
        points,
        nan,
        nan,
        (),
    )
    scene = build_scene(inputs)
    objects = _objects(scene, WRAP_NODE)
    active = [w for w in model.wrap_objects if w.active]
    assert scene.stats["wrap_surfaces"] == len(active) == 7 == len(objects)
    kinds = {o["geometries"][0]["type"] for o in objects.values()}
    assert kinds == {"CylinderGeometry", "SphereGeometry", "TorusGeometry"}
    assert not any("inactive_roll" in path for path in objects)
    moving = {c["path"] for c in scene.commands[-1]["animations"]}
    assert f"{WRAP_NODE}/lower" in moving and f"{WRAP_NODE}/upper" not in moving
    for w in active:
        b = model.body_names.index(w.body)
        body = np.tile(np.eye(4), (n, 1, 1))
        body[:, :3, :3], body[:, :3, 3] = fk.rotations[:, b], fk.origins[:, b]
        shown = _node_poses(scene, f"{WRAP_NODE}/{w.body}") @ _object_matrix(
            objects[f"{WRAP_NODE}/{w.body}/{w.name}"]
        )
        np.testing.assert_allclose(shown, body @ wrap_shape(w)[1], rtol=0, atol=FLOAT32_TOL)


@needs_data
def test_wrap_surfaces_drawn_for_every_active_object(rajagopal):
    scene, model = rajagopal["scene"], rajagopal["inputs"].motion.model
    active = [w for w in model.wrap_objects if w.active]
    assert len(active) == 40 == scene.stats["wrap_surfaces"]
    drawn = _objects(scene, WRAP_NODE)
    assert len(drawn) == len(active)
    for w in active:
        obj = drawn[f"{WRAP_NODE}/{w.body}/{w.name}"]
        geom, material = obj["geometries"][0], obj["materials"][0]
        assert geom["type"] == "CylinderGeometry" and geom["radiusTop"] == w.radius
        assert material["transparent"] is True and material["opacity"] == WRAP_OPACITY
        assert material["color"] == rgb_int(WRAP_COLOR)
    # Nothing else is under the node, so hiding it hides just the surfaces.
    assert all(c["path"].startswith(WRAP_NODE) for c in scene.commands if "wrap" in c["path"])


@needs_data
def test_wrap_surfaces_follow_their_bodies(rajagopal):
    inp, scene = rajagopal["inputs"], rajagopal["scene"]
    model = inp.motion.model
    # Body poses computed afresh, not taken from the scene's inputs.
    fk = body_kinematics(inp.motion.skeleton, inp.q, jacobians=False)
    drawn = _objects(scene, WRAP_NODE)
    moved = 0
    for w in (w for w in model.wrap_objects if w.active):
        b = model.body_names.index(w.body)
        body = np.tile(np.eye(4), (inp.times.size, 1, 1))
        body[:, :3, :3], body[:, :3, 3] = fk.rotations[:, b], fk.origins[:, b]
        shown = _node_poses(scene, f"{WRAP_NODE}/{w.body}") @ _object_matrix(
            drawn[f"{WRAP_NODE}/{w.body}/{w.name}"]
        )
        np.testing.assert_allclose(shown, body @ wrap_shape(w)[1], rtol=0, atol=FLOAT32_TOL)
        # The drawn cylinder's axis is the wrap frame's z in ground.
        axis = fk.rotations[:, b] @ w.frame.rotation[:, 2]
        np.testing.assert_allclose(shown[:, :3, 1], axis, rtol=0, atol=FLOAT32_TOL)
        moved += np.ptp(shown[:, :3, 3], axis=0).max() > 0.1
    assert moved == 40  # every surface travels with the walking subject


def _cylinder_distance(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Distance of points (P, 3) from the axis (local y) of a drawn cylinder
    at `pose` (4, 4), and their height along it [m]."""
    local = (points - pose[:3, 3]) @ pose[:3, :3]
    return np.hypot(local[:, 0], local[:, 2]), local[:, 1]


@needs_data
@pytest.mark.parametrize("name", ["gasmed_r", "semimem_r"])
def test_wrapped_muscle_drawn_along_its_arcs(rajagopal, name):
    """gasmed_r over the shank cylinder (every frame) and the femoral condyles
    cylinder (20 of 30 frames), semimem_r over its condyles cylinder (15 of
    30): the drawn polyline is path_points' (arc points included). Where the
    path wraps a surface, its points on that surface are consecutive and
    less than 2 DRAW_STEP apart (path_points divides each arc into steps of
    at least DRAW_STEP): it follows the arc, where a chord would jump from
    one tangent point to the other (gasmed_r's shank arc: at least 15
    points). Where it does not wrap, no point is on the surface."""
    inp, scene = rajagopal["inputs"], rajagopal["scene"]
    model = inp.motion.model
    muscle = model.muscle(name)
    geo = path_geometry(inp.motion.skeleton, inp.q, muscles=(name,))
    states = geo.wrap_states[name].wraps  # (n, K)
    assert states.any(axis=0).all() and not states.all()
    drawn = _objects(scene, WRAP_NODE)
    expected = path_points(inp.motion.skeleton, inp.q, muscles=(name,))
    on_arc = np.zeros_like(states, dtype=int)
    for t in range(inp.times.size):
        line = _drawn_polyline(scene, name, t)
        np.testing.assert_allclose(line, expected[t][0], rtol=0, atol=FLOAT32_TOL)
        if len(muscle.wraps) == 1:
            length = np.linalg.norm(np.diff(line, axis=0), axis=1).sum()
            assert abs(length - geo.length[t, 0]) < CHORD_TOL
        for k, pw in enumerate(muscle.wraps):
            w = model.wrap_object(pw.wrap_object)
            path = f"{WRAP_NODE}/{w.body}"
            pose = _node_poses(scene, path)[t] @ _object_matrix(drawn[f"{path}/{w.name}"])
            r, h = _cylinder_distance(line, pose)
            on = np.flatnonzero(
                (np.abs(r - w.radius) < ON_SURFACE_TOL) & (np.abs(h) <= 0.5 * w.length)
            )
            on_arc[t, k] = on.size
            if states[t, k]:
                assert on.size >= 2 and np.all(np.diff(on) == 1), (t, k, on)
                gaps = np.linalg.norm(np.diff(line[on], axis=0), axis=1)
                assert gaps.max() < 2 * DRAW_STEP + FLOAT32_TOL, (t, k, gaps)
    assert (on_arc[~states] == 0).all(), on_arc
    if name == "gasmed_r":  # its arc over the shank cylinder is 3 to 4 cm long
        assert on_arc[:, 0].min() >= 15, on_arc


@needs_data
def test_scene_without_wrap_objects_has_no_surfaces(small):
    scene = scene_of(small)
    assert scene.stats["wrap_surfaces"] == 0
    assert not _objects(scene, WRAP_NODE)
    assert 'id="mrsolve-wraps"' not in static_html(scene)


@needs_data
def test_html_page_has_the_wrap_toggle(rajagopal):
    page = static_html(rajagopal["scene"])
    assert 'id="mrsolve-wraps" checked' in page and "wrap surfaces (40," in page
    info = page.split('id="mrsolve-info">')[1].split("</script>")[0]
    assert json.loads(info)["wrap_node"] == WRAP_NODE
    assert network_references(page) == []
