"""The Meshcat scene of a solve: skeleton, muscles and ground reaction forces,
animated over the solved window.

What is drawn, all in OpenSim's ground frame (y up) under one root node
turned so that y points up in Meshcat (z up):

- **bones**: every body's meshes, the STL files of the model's cached
  conversion (:func:`mrsolve.models.convert.cached_conversion`), placed with
  the mesh offsets and scale factors of the model; a mesh the conversion does
  not have (and a massive body with no mesh at all) is drawn as a small
  ellipsoid at the body's centre of mass;
- **wrap surfaces**: every active wrap object of the model at its body's
  pose times its wrap frame: cylinders (OpenSim's axis is the wrap frame's
  z; three.js cylinders run along y, so each is turned by +90 degrees about
  x) of the object's radius and length, spheres, ellipsoids (a unit sphere
  scaled by the semi-axes) and tori (three.js ``TorusGeometry``: ``radius``
  is OpenSim's ``outer_radius``, the centre line, ``tube`` its
  ``inner_radius``; both lie about z), translucent in one neutral color
  (:data:`mrsolve.viz.colormap.WRAP_COLOR`, opacity
  :data:`~mrsolve.viz.colormap.WRAP_OPACITY`, no depth writes), all under
  the node :data:`WRAP_NODE` so they can be hidden at once (Meshcat's
  controls; the HTML page's overlay has a checkbox);
- **muscles**: every muscle of the model, as tubes (one cylinder per segment)
  along its current path points (:func:`mrsolve.kinematics.muscle_paths.
  path_points`: conditional points only while active, moving points where
  they move, and over a wrap surface its arc, points about 2 mm apart on
  the surface, not the chord). Muscles of the solution are colored by
  their activation with viridis over [0, 1] (:mod:`mrsolve.viz.colormap`),
  tube radius ``5 mm * (1 + F_T / F_M0)`` with the normalized tendon force
  capped at 1.5 (``thickness=False``: 8 mm); the others are grey, 4 mm;
- **ground reaction forces**: one red arrow per enabled external force of the
  loads file, from its point of application, 1 m per 1000 N
  (:data:`NEWTONS_PER_METRE`), hidden below 10 N;
- a floor grid at y = 0 (lines every 0.25 m).

The poses are those the solve used: the motion's coordinates through
:func:`mrsolve.kinematics.pipeline.coordinate_splines`, low-passed at the
summary's ``cutoff_hz`` (none when it is null), at the solve's times (the rows
of ``activations.sto``; ``frames=N`` resamples the window at N evenly spaced
times, activations and forces interpolated linearly).

The animation is one Meshcat clip per moving node, keyframes at the frame
times (animation time 0 = first frame, real time). The root node moves
along with the pelvis (a straight line from its first to its last position)
so the subject stays in front of the camera, which looks from the subject's
right side.

The inputs come from :mod:`mrsolve.viz.scene_inputs`, the commands are
:mod:`mrsolve.viz.meshcat_commands`' (the same list feeds a live viewer,
:func:`mrsolve.viz.live.show`, and a self-contained HTML file,
:func:`mrsolve.viz.html.static_html`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import umsgpack
from mrsolve.models.model import WrapCylinder, WrapEllipsoid, WrapObject, WrapSphere, WrapTorus

from .colormap import BONE_COLOR, GREY, GRF_COLOR, WRAP_COLOR, WRAP_OPACITY, colormap
from .meshcat_commands import (
    ARROW_HEAD,
    UNIT_CYLINDER,
    UNIT_SPHERE,
    Commands,
    continuous,
    lambert,
    packed_bytes,
    packed_floats,
    phong,
    quaternions,
    rgb_int,
    safe_name,
    y_to,
)
from .scene_inputs import SceneInputs

__all__ = ["NEWTONS_PER_METRE", "RADIUS_SOLVED", "WRAP_NODE", "Scene", "build_scene", "wrap_shape"]

#: Arrow length scale of the ground reaction forces [N per m].
NEWTONS_PER_METRE = 1000.0
#: Forces below this are not drawn [N].
MIN_FORCE = 10.0
#: Muscle tube radii [m].
RADIUS_SOLVED = 0.005
RADIUS_FIXED = 0.008
RADIUS_OTHER = 0.004
#: Cap of the normalized tendon force in the tube radius.
MAX_NORMALIZED_FORCE = 1.5
#: Fraction of the muscle color also emitted, so that colors stay close to
#: the colormap's on the unlit side of a tube.
EMISSIVE = 0.45
#: Scale of hidden objects (a zero scale makes singular matrices).
_HIDDEN = 1e-5

# OpenSim ground (y up) -> Meshcat world (z up): a +90 degree turn about x.
# The same turn takes a three.js cylinder's axis (y) onto OpenSim's (z).
UP_AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_ROOT = "/meshcat/mrsolve"
#: The node holding every wrap surface (hide it to hide them all).
WRAP_NODE = f"{_ROOT}/wrap_surfaces"
# Facets of the wrap surfaces: smooth enough at 5 cm, few enough triangles.
_ROUND_SEGMENTS = 32


@dataclass(frozen=True, eq=False)
class Scene:
    """A scene as Meshcat commands.

    Attributes:
        commands: Lowered Meshcat commands, in the order to send them.
        times: (n,) frame times [s]; animation time is ``times - times[0]``.
        window: (t0, t1) the reported window [s] (0 to 100 % of the cycle).
        title: What it shows.
        stats: Counts of what was drawn (bodies, meshes, fallback shapes,
            wrap surfaces, muscles, solved muscles, tube segments, force
            arrows, frames).
        seconds: Time spent per step [s].
    """

    commands: list[dict]
    times: np.ndarray
    window: tuple[float, float]
    title: str
    stats: dict[str, int]
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if self.times.size else 0.0

    def packed(self) -> list[bytes]:
        """The commands as msgpack messages (what Meshcat's server forwards)."""
        return [umsgpack.packb(c) for c in self.commands]


# ---- scene -------------------------------------------------------------------


def _bones(cmd: Commands, inp: SceneInputs, quats, tau: np.ndarray, stats: dict) -> None:
    model = inp.motion.model
    for b, body in enumerate(model.bodies):
        path = f"{_ROOT}/bodies/{safe_name(body.name)}"
        shapes = []
        for g in body.meshes:
            stl = inp.mesh_dir / f"{Path(g.file).stem}.stl"
            matrix = g.offset.matrix() @ np.diag([*np.asarray(g.scale, dtype=float), 1.0])
            if stl.is_file():
                data = packed_bytes(stl.read_bytes())
                geom = {"type": "_meshfile_geometry", "format": "stl", "data": data}
                shapes.append((geom, matrix, g.color))
                stats["meshes"] += 1
            else:
                shapes.append(None)
        if body.name != "ground" and body.mass > 0 and (not body.meshes or None in shapes):
            # Missing mesh: a small ellipsoid at the centre of mass.
            matrix = np.diag([0.035, 0.035, 0.035, 1.0])
            matrix[:3, 3] = body.mass_center
            shapes.append((UNIT_SPHERE, matrix, BONE_COLOR))
            stats["fallback_shapes"] += 1
        shapes = [s for s in shapes if s is not None]
        if not shapes:
            continue
        stats["bodies"] += 1
        for k, (geom, matrix, color) in enumerate(shapes):
            # Model colors are mostly white; bones get one tint.
            rgb = BONE_COLOR if np.allclose(color, 1.0) else color
            cmd.set_object(f"{path}/{k}", "Mesh", geom, phong(rgb), matrix)
        _follow(cmd, path, inp, quats, b, tau)


def _follow(cmd: Commands, path: str, inp: SceneInputs, quats: np.ndarray, b: int, tau) -> None:
    """Move node `path` with body `b`: one transform if the body stays put,
    else position and quaternion tracks (quats: (n, B, 4) continuous)."""
    org, quat = inp.origins[:, b], quats[:, b]
    if np.ptp(org, axis=0).max() < 1e-12 and np.ptp(quat, axis=0).max() < 1e-12:
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = inp.rotations[0, b], org[0]
        cmd.set_transform(path, m)
    else:
        cmd.animate(path, tau, [("position", "vector3", org), ("quaternion", "quaternion", quat)])


def wrap_shape(w: WrapObject) -> tuple[dict, np.ndarray]:
    """The three.js geometry of wrap object `w` and its 4x4 placement in the
    body frame (wrap frame times the geometry's own turn or scale) [m]."""
    frame = w.frame.matrix()
    if isinstance(w, WrapCylinder):
        geometry = {
            "type": "CylinderGeometry",
            "radiusTop": w.radius,
            "radiusBottom": w.radius,
            "height": w.length,
            "radialSegments": _ROUND_SEGMENTS,
            "heightSegments": 1,
            "openEnded": False,
        }
        turn = np.eye(4)
        turn[:3, :3] = UP_AXES  # three.js y -> wrap frame z
        return geometry, frame @ turn
    if isinstance(w, WrapSphere):
        return _sphere(w.radius), frame
    if isinstance(w, WrapEllipsoid):
        return _sphere(1.0), frame @ np.diag([*np.asarray(w.dimensions, dtype=float), 1.0])
    if isinstance(w, WrapTorus):
        geometry = {
            "type": "TorusGeometry",
            "radius": w.outer_radius,
            "tube": w.inner_radius,
            "radialSegments": _ROUND_SEGMENTS // 2,
            "tubularSegments": 2 * _ROUND_SEGMENTS,
        }
        return geometry, frame
    raise TypeError(f"no shape for wrap object type {type(w).__name__}")


def _sphere(radius: float) -> dict:
    return {
        "type": "SphereGeometry",
        "radius": radius,
        "widthSegments": _ROUND_SEGMENTS,
        "heightSegments": _ROUND_SEGMENTS // 2,
    }


def _wrap_surfaces(cmd: Commands, inp: SceneInputs, quats, tau: np.ndarray, stats: dict) -> None:
    """Every active wrap object, grouped by body under WRAP_NODE; each body's
    group moves with the body, the surfaces sit still in it."""
    model = inp.motion.model
    active = [w for w in model.wrap_objects if w.active]
    material = phong(WRAP_COLOR, transparent=True, opacity=WRAP_OPACITY, depthWrite=False)
    for body in dict.fromkeys(w.body for w in active):
        group = f"{WRAP_NODE}/{safe_name(body)}"
        _follow(cmd, group, inp, quats, model.body_names.index(body), tau)
        for w in (w for w in active if w.body == body):
            geometry, matrix = wrap_shape(w)
            cmd.set_object(f"{group}/{safe_name(w.name)}", "Mesh", geometry, material, matrix)
            stats["wrap_surfaces"] += 1


def _muscles(
    cmd: Commands, inp: SceneInputs, tau: np.ndarray, thickness: bool, stats: dict
) -> None:
    model = inp.motion.model
    n = tau.size
    counts = np.array([[len(p) for p in frame] for frame in inp.points])  # (n, M)
    slots = np.maximum(counts.max(axis=0) - 1, 0)
    first = np.r_[0, np.cumsum(slots)]
    total = int(first[-1])
    a = np.zeros((n, total, 3))
    b = np.zeros((n, total, 3))
    valid = np.zeros((n, total), dtype=bool)
    for t, frame in enumerate(inp.points):
        for m, p in enumerate(frame):
            s = len(p) - 1
            if s > 0:
                a[t, first[m] : first[m] + s] = p[:-1]
                b[t, first[m] : first[m] + s] = p[1:]
                valid[t, first[m] : first[m] + s] = True
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    valid &= length > 1e-9
    direction = d / np.where(valid, length, 1.0)[..., None]
    direction[~valid] = (0.0, 1.0, 0.0)
    quat = continuous(y_to(direction))
    mid = 0.5 * (a + b)
    owner = np.repeat(np.arange(len(slots)), slots)  # muscle of each slot
    solved = ~np.isnan(inp.activation[0])
    if thickness:
        f = np.nan_to_num(inp.normalized_force, nan=0.0)
        radius = RADIUS_SOLVED * (1.0 + np.clip(f, 0.0, MAX_NORMALIZED_FORCE))
    else:
        radius = np.full(inp.activation.shape, RADIUS_FIXED)
    radius[:, ~solved] = RADIUS_OTHER
    r = radius[:, owner]  # (n, S)
    scale = np.stack([r, length, r], axis=-1)
    scale[~valid] = _HIDDEN
    colors = colormap(np.nan_to_num(inp.activation, nan=0.0))  # (n, M, 3)
    for m, muscle in enumerate(model.muscles):
        rgb0 = colors[0, m] if solved[m] else GREY
        for k in range(slots[m]):
            s = first[m] + k
            path = f"{_ROOT}/muscles/{safe_name(muscle.name)}/{k}"
            cmd.set_object(path, "Mesh", UNIT_CYLINDER, lambert(rgb0, EMISSIVE if solved[m] else 0))
            tracks = [
                ("position", "vector3", mid[:, s]),
                ("quaternion", "quaternion", quat[:, s]),
                ("scale", "vector3", scale[:, s]),
            ]
            if solved[m]:
                tracks.append(("material.color", "color", colors[:, m]))
                tracks.append(("material.emissive", "color", colors[:, m] * EMISSIVE))
            cmd.animate(path + "/<object>", tau, tracks)
            stats["segments"] += 1
    stats["muscles"] = len(model.muscles)
    stats["solved_muscles"] = int(solved.sum())


def _forces(cmd: Commands, inp: SceneInputs, tau: np.ndarray, stats: dict) -> None:
    shaft_r, head_r, head_len = 0.008, 0.02, 0.06
    for k, load in enumerate(inp.loads):
        f = load.force
        mag = np.linalg.norm(f, axis=1)
        show = mag >= MIN_FORCE
        if not show.any():
            continue
        length = mag / NEWTONS_PER_METRE
        u = f / np.where(show, mag, 1.0)[:, None]
        u[~show] = (0.0, 1.0, 0.0)
        quat = continuous(y_to(u))
        head = np.minimum(head_len, 0.5 * length)
        shaft = length - head
        p = load.point
        base = f"{_ROOT}/forces/{k}_{safe_name(load.body)}"
        mat = lambert(GRF_COLOR, 0.3)
        cmd.set_object(f"{base}/shaft", "Mesh", UNIT_CYLINDER, mat)
        cmd.set_object(f"{base}/head", "Mesh", ARROW_HEAD, mat)
        s_scale = np.column_stack([np.full_like(mag, shaft_r), shaft, np.full_like(mag, shaft_r)])
        h_scale = np.column_stack([np.full_like(mag, head_r), head, np.full_like(mag, head_r)])
        s_scale[~show] = _HIDDEN
        h_scale[~show] = _HIDDEN
        cmd.animate(
            f"{base}/shaft/<object>",
            tau,
            [
                ("position", "vector3", p + u * (0.5 * shaft)[:, None]),
                ("quaternion", "quaternion", quat),
                ("scale", "vector3", s_scale),
            ],
        )
        cmd.animate(
            f"{base}/head/<object>",
            tau,
            [
                ("position", "vector3", p + u * (shaft + 0.5 * head)[:, None]),
                ("quaternion", "quaternion", quat),
                ("scale", "vector3", h_scale),
            ],
        )
        stats["force_arrows"] += 1


def _floor(cmd: Commands, x_range: tuple[float, float], z_center: float) -> None:
    step = 0.25
    x0 = np.floor(x_range[0] / step) * step - 1.0
    x1 = np.ceil(x_range[1] / step) * step + 1.0
    z0, z1 = z_center - 1.0, z_center + 1.0
    segs = [((x, 0.0, z0), (x, 0.0, z1)) for x in np.arange(x0, x1 + 1e-9, step)]
    segs += [((x0, 0.0, z), (x1, 0.0, z)) for z in np.arange(z0, z1 + 1e-9, step)]
    pos = np.array(segs, dtype=float).reshape(-1, 3)
    geom = {
        "type": "BufferGeometry",
        "data": {
            "attributes": {
                "position": {
                    "itemSize": 3,
                    "type": "Float32Array",
                    "array": packed_floats(pos),
                    "normalized": False,
                }
            }
        },
    }
    material = {"type": "LineBasicMaterial", "color": rgb_int((0.62, 0.64, 0.68)), "linewidth": 1}
    cmd.set_object(f"{_ROOT}/floor", "LineSegments", geom, material)


def _view(cmd: Commands, inp: SceneInputs, tau: np.ndarray) -> None:
    """Background, lights' helpers off, the tracking root and the camera."""
    cmd.set_property("/Grid", "visible", False)
    cmd.set_property("/Axes", "visible", False)
    cmd.set_property("/Background", "top_color", [0.44, 0.47, 0.52])
    cmd.set_property("/Background", "bottom_color", [0.17, 0.18, 0.21])
    model = inp.motion.model
    root_body = model.joints[0].child if model.joints else model.bodies[0].name
    pelvis = inp.origins[:, model.body_names.index(root_body)]  # (n, 3)
    n = tau.size
    w = np.linspace(0.0, 1.0, n)[:, None] if n > 1 else np.zeros((1, 1))
    center = pelvis[0] + w * (pelvis[-1] - pelvis[0])
    # Body centre height: the pelvis' mean height, lowered a little (the
    # body spans about 0 to 1.9 times the pelvis height).
    center[:, 1] = 0.95 * pelvis[:, 1].mean()
    center[:, 2] = pelvis[:, 2].mean()
    m = np.eye(4)
    m[:3, :3] = UP_AXES
    m[:3, 3] = -UP_AXES @ center[0]
    cmd.set_transform(_ROOT, m)
    if n > 1:
        cmd.animate(_ROOT, tau, [("position", "vector3", -(center @ UP_AXES.T))])
    _floor(cmd, (float(pelvis[:, 0].min()), float(pelvis[:, 0].max())), float(center[0, 2]))
    # Camera from the subject's right (OpenSim +z), a little in front and
    # above; Meshcat places it in a y-up frame: world (x, y, z) = (a, -c, b).
    height = max(1.9 * float(pelvis[:, 1].mean()), 0.5)
    dist = 0.8 * height
    world = dist * _CAMERA / np.linalg.norm(_CAMERA)
    cmd.set_property(
        "/Cameras/default/rotated/<object>", "position", [world[0], world[2], -world[1]]
    )


#: Direction from the subject to the camera, Meshcat world axes (x forward,
#: y left, z up): the subject's right side, a little in front and above.
_CAMERA = np.array([0.30, -0.95, 0.10])


def _legend(cmd: Commands, stats: dict) -> None:
    """The legend on a plane facing the camera, up and behind the subject
    (world-fixed, so it stays in view as the root follows the subject)."""
    import base64

    from .legend import LEGEND_SIZE, legend_png

    png = legend_png(
        stats["solved_muscles"],
        stats["muscles"],
        NEWTONS_PER_METRE,
        1000 * RADIUS_SOLVED,
        stats["wrap_surfaces"],
    )
    width = 0.75
    height = width * LEGEND_SIZE[1] / LEGEND_SIZE[0]
    normal = _CAMERA / np.linalg.norm(_CAMERA)
    up = np.array([0.0, 0.0, 1.0])
    y = up - normal * (up @ normal)
    y /= np.linalg.norm(y)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = np.cross(y, normal), y, normal
    m[:3, 3] = (-0.95, 0.35, 0.62)
    tex, image = cmd.uuid(), cmd.uuid()
    url = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    cmd.set_object(
        "/meshcat/legend",
        "Mesh",
        {"type": "PlaneGeometry", "width": width, "height": height},
        {"type": "MeshBasicMaterial", "map": tex, "transparent": True, "side": 2},
        m,
        {
            "textures": [{"uuid": tex, "image": image, "wrap": [1001, 1001], "repeat": [1, 1]}],
            "images": [{"uuid": image, "url": url}],
        },
    )


def build_scene(
    inputs: SceneInputs, *, thickness: bool = True, legend: bool = False, play: bool = True
) -> Scene:
    """The scene of `inputs` (see the module documentation).

    Args:
        inputs: From :func:`scene_inputs`.
        thickness: Tube radius by tendon force (else one radius).
        legend: Draw the legend on a plane in the scene (for the live viewer;
            the HTML page has its own overlay).
        play: Start the animation at once.
    """
    started = time.perf_counter()
    inp = inputs
    tau = inp.times - inp.times[0]
    stats = dict.fromkeys(
        ("bodies", "meshes", "fallback_shapes", "wrap_surfaces", "muscles", "solved_muscles"), 0
    )
    stats["segments"] = stats["force_arrows"] = 0
    cmd = Commands()
    _view(cmd, inp, tau)
    quats = continuous(quaternions(inp.rotations))  # (n, B, 4)
    _bones(cmd, inp, quats, tau, stats)
    _wrap_surfaces(cmd, inp, quats, tau, stats)
    _muscles(cmd, inp, tau, thickness, stats)
    _forces(cmd, inp, tau, stats)
    if legend:
        _legend(cmd, stats)
    stats["frames"] = int(tau.size)
    commands = cmd.finish(play)
    s = inp.result.summary
    what = inp.result.label
    title = f"{inp.motion.model.name}: {what}" if s else inp.motion.model.name
    seconds = {**inp.seconds, "commands": time.perf_counter() - started}
    return Scene(commands, inp.times, inp.result.window, title, stats, seconds)
