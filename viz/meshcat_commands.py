"""Meshcat's commands as plain data: three.js objects, transforms,
properties and animation clips, built as Meshcat's lowered dictionaries with
keyframe arrays packed as Float32Array msgpack extensions (as Meshcat packs
mesh vertices), so the same list feeds a live viewer
(:func:`mrsolve.viz.live.show`) and a self-contained HTML file
(:func:`mrsolve.viz.html.static_html`). Plus the small geometry these need:
quaternions of rotation matrices, materials, unit shapes."""

from __future__ import annotations

import itertools

import numpy as np
import umsgpack

__all__ = [
    "Commands",
    "quaternions",
    "continuous",
    "y_to",
    "packed_floats",
    "packed_bytes",
    "rgb_int",
    "phong",
    "lambert",
    "safe_name",
    "UNIT_CYLINDER",
    "ARROW_HEAD",
    "UNIT_SPHERE",
    "ANIMATION_PATH",
]

_FLOAT32 = 0x17
_UINT8 = 0x12
#: Where the animation command lives (see :meth:`Commands.finish`).
ANIMATION_PATH = "/meshcat/mrsolve_animation"


def quaternions(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), three.js order (x, y, z, w), of rotation
    matrices (..., 3, 3)."""
    r = np.asarray(r, dtype=float)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    # Squared magnitudes of (w, x, y, z) times 4, all non-negative; build from
    # the largest for accuracy (Shepperd).
    cand = np.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22],
        axis=-1,
    )
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-300)) * 2
    q = np.empty(r.shape[:-2] + (4,))
    d21, d02, d10 = (
        r[..., 2, 1] - r[..., 1, 2],
        r[..., 0, 2] - r[..., 2, 0],
        r[..., 1, 0] - r[..., 0, 1],
    )
    s21, s02, s10 = (
        r[..., 2, 1] + r[..., 1, 2],
        r[..., 0, 2] + r[..., 2, 0],
        r[..., 1, 0] + r[..., 0, 1],
    )
    w = np.select([k == 0, k == 1, k == 2], [s / 4, d21 / s, d02 / s], d10 / s)
    x = np.select([k == 0, k == 1, k == 2], [d21 / s, s / 4, s10 / s], s02 / s)
    y = np.select([k == 0, k == 1, k == 2], [d02 / s, s10 / s, s / 4], s21 / s)
    z = np.select([k == 0, k == 1, k == 2], [d10 / s, s02 / s, s21 / s], s / 4)
    q[..., 0], q[..., 1], q[..., 2], q[..., 3] = x, y, z, w
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 so consecutive quaternions lie on one side."""
    q = q.copy()
    for t in range(1, q.shape[0]):
        flip = np.sum(q[t] * q[t - 1], axis=-1) < 0
        q[t][flip] *= -1
    return q


def y_to(direction: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) turning the y axis onto unit `direction`
    (..., 3)."""
    d = direction
    q = np.stack([d[..., 2], np.zeros(d.shape[:-1]), -d[..., 0], 1.0 + d[..., 1]], axis=-1)
    flat = q[..., 3] < 1e-9  # direction -y: half turn about x
    q[flat] = (1.0, 0.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def packed_floats(a) -> umsgpack.Ext:
    return umsgpack.Ext(_FLOAT32, np.ascontiguousarray(a, dtype="<f4").tobytes())


def rgb_int(rgb) -> int:
    r, g, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgb)
    return (r << 16) | (g << 8) | b


def _colmajor(m: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(m, dtype=float).T.ravel()]


def packed_bytes(data: bytes) -> umsgpack.Ext:
    """Bytes as a msgpack Uint8Array extension (a mesh file's content)."""
    return umsgpack.Ext(_UINT8, data)


def safe_name(name: str) -> str:
    return name.replace("/", "_")


class Commands:
    """Collects commands and animation clips with deterministic uuids."""

    def __init__(self) -> None:
        self.commands: list[dict] = []
        self.clips: list[dict] = []
        self._ids = itertools.count()

    def uuid(self) -> str:
        return f"mrsolve-{next(self._ids):08d}"

    def set_object(
        self,
        path: str,
        kind: str,
        geometry: dict,
        material: dict,
        matrix=None,
        extra: dict | None = None,
    ) -> None:
        """Set the object at `path`; `extra` adds entries (``textures``,
        ``images``) to the three.js JSON."""
        g, m = self.uuid(), self.uuid()
        obj = {"uuid": self.uuid(), "type": kind, "geometry": g, "material": m}
        if matrix is not None:
            obj["matrix"] = _colmajor(matrix)
        self.commands.append(
            {
                "type": "set_object",
                "path": path,
                "object": {
                    "metadata": {"version": 4.5, "type": "Object"},
                    "geometries": [{"uuid": g, **geometry}],
                    "materials": [{"uuid": m, **material}],
                    "object": obj,
                    **(extra or {}),
                },
            }
        )

    def set_transform(self, path: str, matrix: np.ndarray) -> None:
        self.commands.append({"type": "set_transform", "path": path, "matrix": _colmajor(matrix)})

    def set_property(self, path: str, key: str, value) -> None:
        self.commands.append(
            {"type": "set_property", "path": path, "property": key, "value": value}
        )

    def animate(
        self, path: str, tau: np.ndarray, tracks: list[tuple[str, str, np.ndarray]]
    ) -> None:
        """One clip on `path`: tracks (three.js property, type, (n, k) values)
        with keyframes at `tau` [s]."""
        times = packed_floats(tau)
        self.clips.append(
            {
                "path": path,
                "clip": {
                    "fps": 1.0,
                    "name": "default",
                    "tracks": [
                        {
                            "name": "." + prop,
                            "type": kind,
                            "times": times,
                            "values": packed_floats(v),
                        }
                        for prop, kind, v in tracks
                    ],
                },
            }
        )

    def finish(self, play: bool = True) -> list[dict]:
        if self.clips:
            self.commands.append(
                {
                    "type": "set_animation",
                    # The viewer ignores this path; Meshcat's server keeps the
                    # command at that node and replays its tree depth first to
                    # each browser that connects: a node made after all the
                    # others comes after the objects the clips move.
                    "path": ANIMATION_PATH,
                    "animations": self.clips,
                    # Loop until paused.
                    "options": {"play": play, "repetitions": 1_000_000_000},
                }
            )
        return self.commands


def phong(rgb, **extra) -> dict:
    return {
        "type": "MeshPhongMaterial",
        "color": rgb_int(rgb),
        "side": 2,
        "shininess": 15,
        **extra,
    }


def lambert(rgb, emissive: float = 0.0) -> dict:
    e = np.asarray(rgb) * emissive
    return {"type": "MeshLambertMaterial", "color": rgb_int(rgb), "emissive": rgb_int(e)}


UNIT_CYLINDER = {
    "type": "CylinderGeometry",
    "radiusTop": 1.0,
    "radiusBottom": 1.0,
    "height": 1.0,
    "radialSegments": 12,
    "heightSegments": 1,
    "openEnded": False,
}
ARROW_HEAD = {
    "type": "CylinderGeometry",
    "radiusTop": 0.0,
    "radiusBottom": 1.0,
    "height": 1.0,
    "radialSegments": 16,
}
UNIT_SPHERE = {"type": "SphereGeometry", "radius": 1.0, "widthSegments": 16, "heightSegments": 12}
