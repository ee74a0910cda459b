"""Inputs for the inverse kinematics tests: the small leg of
``data/ik_leg.osim``, a smooth motion of it, its markers (computed with
:func:`mrsolve.kinematics.muscle_paths.body_kinematics`, independently of
the IK code), a ``.trc`` writer, setups, and OpenSim's InverseKinematicsTool
in a process of its own (``benchmarks/opensim_ik_worker.py``)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.muscle_paths import body_kinematics
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.models.model import Model

LEG = Path(__file__).parent / "data" / "ik_leg.osim"
WORKER = Path(__file__).resolve().parents[1] / "benchmarks" / "opensim_ik_worker.py"
needs_opensim = pytest.mark.skipif(
    importlib.util.find_spec("opensim") is None,
    reason="OpenSim 4.6 (pip opensim) is not installed: no comparison with its IK tool",
)
# OpenSim's IK of the small leg or of a short window takes seconds; stop a
# hung worker well before pytest's patience runs out.
WORKER_TIMEOUT_S = 600


def leg_motion(model: Model, n: int = 51, rate: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """Times (n,) [s] and a smooth motion of the leg (n, n_coord) [rad, m]
    within its ranges: the locked ankle at its default, knee_beta from the
    coupler."""
    t = np.arange(n) / rate
    w = 2 * np.pi * t
    values = {
        "pelvis_tilt": 0.1 * np.sin(w),
        "pelvis_list": 0.05 * np.cos(w),
        "pelvis_tx": 0.5 + 1.2 * t,
        "pelvis_ty": 0.9 + 0.02 * np.sin(2 * w),
        "hip_flexion": 0.3 + 0.5 * np.sin(w),
        "knee_angle": 0.8 + 0.6 * np.sin(w + 1.0),
        "ankle_angle": np.full(n, model.coordinate("ankle_angle").default_value),
    }
    (coupler,) = model.couplers
    values["knee_beta"] = coupler.scale_factor * coupler.function.value(values["knee_angle"])
    return t, np.column_stack([values[c] for c in model.coordinate_names])


def model_markers(model: Model, q: np.ndarray, names=None) -> np.ndarray:
    """Model markers in ground at poses q (n, n_coord), shape (n, m, 3) [m]."""
    skel = Skeleton.from_model(model)
    fk = body_kinematics(skel, q, jacobians=False)
    bodies = model.body_names
    chosen = [m for m in model.markers if names is None or m.name in names]
    out = np.empty((q.shape[0], len(chosen), 3))
    for k, m in enumerate(chosen):
        b = bodies.index(m.body)
        out[:, k] = np.einsum("tij,j->ti", fk.rotations[:, b], m.location) + fk.origins[:, b]
    return out


def write_trc(
    path: Path,
    times: np.ndarray,
    names: list[str],
    positions: np.ndarray,
    units: str = "mm",
    scale: float = 1000.0,
) -> Path:
    """A .trc as OpenSim's TRCFileAdapter reads it; positions (n, m, 3) [m]
    written times `scale`, NaN as blank cells."""
    n, m = positions.shape[:2]
    rate = 1.0 / (times[1] - times[0])
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
        "OrigDataStartFrame\tOrigNumFrames",
        f"{rate:.2f}\t{rate:.2f}\t{n}\t{m}\t{units}\t{rate:.2f}\t1\t{n}",
        "Frame#\tTime\t" + "\t\t\t".join(names),
        "\t\t" + "\t".join(f"{a}{k + 1}" for k in range(m) for a in "XYZ"),
        "",
    ]
    for i in range(n):
        cells = [str(i + 1), f"{times[i]:.6f}"]
        for k in range(m):
            p = positions[i, k]
            cells += [""] * 3 if np.isnan(p).any() else [f"{v * scale:.9f}" for v in p]
        lines.append("\t".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def write_setup(
    path: Path,
    marker_weights: dict[str, float],
    coordinate_tasks: list[dict] = (),
    *,
    name: str = "leg",
    time_range: tuple[float, float] | None = None,
    extra: str = "",
) -> Path:
    """An InverseKinematicsTool setup: marker tasks (apply, weight) and
    coordinate tasks (dicts of name, weight, value_type, value, apply)."""
    tasks = [
        f'<IKMarkerTask name="{n}"><apply>true</apply><weight>{w}</weight></IKMarkerTask>'
        for n, w in marker_weights.items()
    ]
    for c in coordinate_tasks:
        tasks.append(
            f'<IKCoordinateTask name="{c["name"]}"><apply>{str(c.get("apply", True)).lower()}'
            f"</apply><weight>{c['weight']}</weight><value_type>{c['value_type']}</value_type>"
            f"<value>{c.get('value', 0.0)}</value></IKCoordinateTask>"
        )
    time = f"<time_range>{time_range[0]} {time_range[1]}</time_range>" if time_range else ""
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="40000">\n'
        f'<InverseKinematicsTool name="{name}">\n<model_file>leg.osim</model_file>\n'
        f"<IKTaskSet><objects>{''.join(tasks)}</objects><groups /></IKTaskSet>\n"
        f"<marker_file>markers.trc</marker_file>{time}{extra}\n"
        "</InverseKinematicsTool>\n</OpenSimDocument>\n"
    )
    return path


def run_opensim_ik(out: Path, model, markers, setup=None, **options) -> dict:
    """OpenSim's InverseKinematicsTool (see the worker); returns its
    result.json (``motion``, ``errors``, ``seconds``)."""
    spec = {"setup": str(setup) if setup else None, "model": str(model), "markers": str(markers)}
    spec.update(options, out=str(out))
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.json").write_text(json.dumps(spec))
    done = subprocess.run(
        [sys.executable, str(WORKER), str(out / "spec.json")],
        capture_output=True,
        text=True,
        timeout=WORKER_TIMEOUT_S,
    )
    assert done.returncode == 0, f"OpenSim worker failed: {done.stderr[-2000:]}"
    return json.loads((out / "result.json").read_text())
