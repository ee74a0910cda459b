"""The scene of a solve (no browser): muscle path points, the colormap, the
Meshcat commands, the HTML page's content, speed on the complex model, and
the ``view`` command (its errors, a live viewer started and stopped)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from mrsolve.kinematics.muscle_paths import path_geometry, path_points
from mrsolve.kinematics.pipeline import load_motion
from mrsolve.kinematics.storage import Table, write_sto
from mrsolve.ocp.examples import example
from mrsolve.ocp.output import SCHEMA, VERSION, read_result
from mrsolve.viz.cli import main
from mrsolve.viz.colormap import BONE_COLOR, GREY, GRF_COLOR, VIRIDIS, colormap, is_high_end
from mrsolve.viz.html import network_references, static_html
from mrsolve.viz.meshcat_commands import quaternions
from mrsolve.viz.scene import build_scene
from mrsolve.viz.scene_inputs import scene_inputs
from shared_data import needs_data
from viz_data import scene_of, small_solve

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


def _fake_result(folder, name: str, muscles: tuple[str, ...]):
    """An output folder as a solve of `name` would write it, activations made up."""
    ex = example(name)
    folder.mkdir()
    t = np.linspace(ex.t0, ex.t1, 30)
    act = 0.5 + 0.5 * np.sin(np.outer(t, np.arange(1, len(muscles) + 1)))
    write_sto(folder / "activations.sto", Table(t, muscles, act, name="activations"))
    write_sto(folder / "tendon_forces.sto", Table(t, muscles, 300 * act, name="tendon_forces"))
    summary = {
        "schema": SCHEMA,
        "version": VERSION,
        "kind": "solve",
        "t0": ex.t0,
        "t1": ex.t1,
        "muscles": list(muscles),
        "coordinates": list(ex.coordinates),
        "problem": ex.spec().to_dict(),
    }
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


@needs_data
def test_complex_model_all_muscles_drawn(tmp_path):
    folder = _fake_result(tmp_path / "r", "gait2392", ("soleus_r", "med_gas_r", "glut_med1_r"))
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
    assert "open http://127.0.0.1:" in out


@needs_data
def test_run_then_view(tmp_path, capsys):
    args = ["run", "--example", "gait10dof18musc", "--quiet", "--intervals", "20"]
    assert main([*args, "--out", str(tmp_path), "--view", "--no-wait"]) == 0
    out = capsys.readouterr().out
    assert "results in" in out and "open http://127.0.0.1:" in out
