"""Scaling against OpenSim 4.6 itself (``tests/opensim_scale_worker.py``, in
a process of its own; skipped when the ``opensim`` package is missing):

* OpenSim opens the models mrsolve writes (Rajagopal, scaled and then with
  markers placed) and finds in them what it finds in its own: body masses,
  inertias, muscle lengths at the default pose, optimal fiber and tendon
  slack lengths, markers in ground;
* ``tests/data/scale_parts.osim`` (one of each thing OpenSim scales, see
  the file) scaled by OpenSim's ScaleTool and by mrsolve from the same
  setup, written here: measurements from a synthetic static trial, manual
  non-uniform factors, masses scaled by volume then to a subject mass. The
  two models agree in every value read back and in l_MT at random poses;
* marker placement on the Rajagopal static trial against OpenSim's
  MarkerPlacer steps solved to accuracy 1e-9 (the ScaleTool's own 1e-4 is
  not settable and leaves its pose far from the optimum, see
  ``test_scale.py``).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.scaling import scale_model
from mrsolve.models.osim import read_osim
from mrsolve.models.osim_writer import write_osim
from scale_data import (
    PLACEMENT,
    RAJ,
    SCALE_ONLY,
    STATIC_POSE,
    placement_objective,
    write_parts_setup,
    write_parts_trial,
)
from shared_data import needs_data

WORKER = Path(__file__).parent / "opensim_scale_worker.py"
SCALED = RAJ / "scaled_only_walk.osim"

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("opensim") is None,
    reason="OpenSim 4.6 (pip opensim) is not installed: no comparison with its ScaleTool",
)

# The requirements.
MASS_TOL = 1e-6  # [kg]
LENGTH_TOL = 1e-6  # lM0, lTs, l_MT [m]
MARKER_TOL = 1e-4  # [m]
# Values computed by the same formulas in double on both sides and printed
# with 17 digits: rounding [m, kg m^2].
ROUNDING_TOL = 1e-12
# OpenSim's ScaleTool or one model inspection takes a few seconds.
WORKER_TIMEOUT_S = 300


def _worker(tmp: Path, name: str, **spec) -> dict:
    out = tmp / name
    out.mkdir(parents=True, exist_ok=True)
    spec["out"] = str(out)
    (out / "spec.json").write_text(json.dumps(spec, default=str))
    done = subprocess.run(
        [sys.executable, str(WORKER), str(out / "spec.json")],
        capture_output=True,
        text=True,
        timeout=WORKER_TIMEOUT_S,
    )
    assert done.returncode == 0, f"OpenSim worker failed: {done.stderr[-3000:]}"
    return json.loads((out / "result.json").read_text())


def _compare_inspections(ours: dict, theirs: dict) -> dict[str, float]:
    """Largest differences between two inspections of the same model."""
    assert ours["bodies"].keys() == theirs["bodies"].keys()
    assert ours["muscles"].keys() == theirs["muscles"].keys()
    assert ours["markers"].keys() == theirs["markers"].keys()

    def worst(group, key):
        return max(
            (
                float(np.abs(np.subtract(ours[group][k][key], theirs[group][k][key])).max())
                for k in theirs[group]
            ),
            default=0.0,
        )

    err = {
        "mass": worst("bodies", "mass"),
        "inertia": worst("bodies", "inertia"),
        "mass_center": worst("bodies", "mass_center"),
        "length": worst("muscles", "length"),
        "optimal_fiber_length": worst("muscles", "optimal_fiber_length"),
        "tendon_slack_length": worst("muscles", "tendon_slack_length"),
        "marker_location": worst("markers", "location"),
        "marker_ground": worst("markers", "ground"),
    }
    if "pose_lengths" in theirs:
        err["pose_lengths"] = float(
            np.abs(np.subtract(ours["pose_lengths"], theirs["pose_lengths"])).max()
        )
    print({k: f"{v:.1e}" for k, v in err.items()})
    return err


@needs_data
def test_opensim_opens_mrsolves_rajagopal_models(tmp_path):
    scaled = scale_model(SCALE_ONLY)
    scaled_file = write_osim(scaled.document, tmp_path / "scaled_only.osim")
    placed = scale_model(
        PLACEMENT,
        scaled_file,
        static_pose=STATIC_POSE,
    )
    placed_file = write_osim(placed.document, tmp_path / "subject.osim")
    for ours, theirs in (
        (scaled_file, SCALED),
        (placed_file, RAJ / "subject_scaled_walk.osim"),
    ):
        a = _worker(tmp_path, f"ours_{ours.stem}", mode="inspect", model=str(ours))
        b = _worker(tmp_path, f"theirs_{ours.stem}", mode="inspect", model=str(theirs))
        err = _compare_inspections(a, b)
        assert abs(a["total_mass"] - b["total_mass"]) < MASS_TOL
        assert err["mass"] < MASS_TOL
        assert err["inertia"] < ROUNDING_TOL and err["mass_center"] < ROUNDING_TOL
        assert err["length"] < LENGTH_TOL
        assert err["optimal_fiber_length"] < LENGTH_TOL
        assert err["tendon_slack_length"] < LENGTH_TOL
        assert err["marker_location"] < MARKER_TOL and err["marker_ground"] < MARKER_TOL


def test_scale_parts_match_opensims_scale_tool(tmp_path):
    write_parts_trial(tmp_path)
    setup = write_parts_setup(tmp_path)
    done = _worker(tmp_path, "opensim", mode="scale", setup=str(setup))
    theirs_file = tmp_path / "opensim" / "parts_scaled.osim"
    assert theirs_file.is_file(), done

    result = scale_model(setup)
    ours_file = write_osim(result.document, tmp_path / "parts_ours.osim")
    assert [m.name for m in result.measurements] == ["base_size", "arm_length", "slider_size"]
    np.testing.assert_array_equal(result.factors["arm"][[0, 2]], [0.8, 1.05])
    assert result.factors["arm"][1] == result.measurements[1].factor

    rng = np.random.default_rng(3)
    poses = [
        {"yaw": y, "elbow_angle": e, "slide": s}
        for y, e, s in zip(
            rng.uniform(-1, 1, 6),
            rng.uniform(-1.5, 1.8, 6),
            rng.uniform(-0.15, 0.15, 6),
            strict=True,
        )
    ]
    a = _worker(tmp_path, "inspect_ours", mode="inspect", model=str(ours_file), poses=poses)
    b = _worker(tmp_path, "inspect_theirs", mode="inspect", model=str(theirs_file), poses=poses)
    err = _compare_inspections(a, b)
    assert abs(a["total_mass"] - 9.0) < MASS_TOL and abs(b["total_mass"] - 9.0) < MASS_TOL
    assert err["mass"] < MASS_TOL
    assert err["inertia"] < ROUNDING_TOL and err["mass_center"] < ROUNDING_TOL
    for key in ("length", "optimal_fiber_length", "tendon_slack_length", "pose_lengths"):
        assert err[key] < LENGTH_TOL, key
    assert err["marker_location"] < ROUNDING_TOL and err["marker_ground"] < ROUNDING_TOL
    # The rigid-tendon RigidTendonMuscle keeps its lengths; the others change.
    assert a["muscles"]["stiff"]["optimal_fiber_length"] == 0.07
    assert a["muscles"]["flexor"]["optimal_fiber_length"] != 0.08

    # What OpenSim does not report through its API: read both files back.
    ours, theirs = read_osim(ours_file), read_osim(theirs_file)
    wraps = {w.name: w for w in ours.wrap_objects}
    for w in theirs.wrap_objects:
        mine = wraps[w.name]
        for attr in ("radius", "length", "dimensions", "inner_radius", "outer_radius"):
            if hasattr(w, attr):
                assert np.abs(np.subtract(getattr(mine, attr), getattr(w, attr))).max() < (
                    ROUNDING_TOL
                ), (w.name, attr)
        assert np.abs(mine.frame.translation - w.frame.translation).max() < ROUNDING_TOL
    for ja, jb in zip(ours.joints, theirs.joints, strict=True):
        assert np.abs(ja.parent_offset.translation - jb.parent_offset.translation).max() < (
            ROUNDING_TOL
        )
        x = np.linspace(-2, 2, 7)
        for fa, fb in zip(ja.axes, jb.axes, strict=True):
            assert np.abs(fa.function.value(x) - fb.function.value(x)).max() < ROUNDING_TOL
    (ka,), (kb,) = ours.couplers, theirs.couplers
    assert abs(ka.scale_factor - kb.scale_factor) < ROUNDING_TOL
    assert kb.scale_factor != 1.0  # the translational coupler was scaled


@needs_data
def test_marker_placement_matches_opensim_solved_tightly(tmp_path):
    model = read_osim(SCALED)
    theirs = _worker(
        tmp_path,
        "place",
        mode="place",
        model=str(SCALED),
        trc=str(RAJ / "static_walk_2.trc"),
        setup=str(PLACEMENT),
        t0=0.0,
        t1=0.1,
        accuracy=1e-9,
    )
    q = np.array([theirs["q"][c] for c in model.coordinate_names])
    # The markers moved at OpenSim's pose are OpenSim's.
    at_theirs = scale_model(PLACEMENT, SCALED, static_pose=q).placement.moved
    assert at_theirs.keys() == theirs["markers"].keys()
    moving = max(np.linalg.norm(at_theirs[n] - v) for n, v in theirs["markers"].items())
    # mrsolve's own pose is at least as good an optimum; the markers it moves
    # differ where OpenSim's interior point solver stays off a bound (pro_sup_l
    # 1.521 rad, its bound 1.571) along a direction of little curvature.
    ours = scale_model(PLACEMENT, SCALED).placement
    objective = placement_objective(model, ours.q), placement_objective(model, q)
    far = {n: np.linalg.norm(ours.moved[n] - v) for n, v in theirs["markers"].items()}
    worst = max(far, key=far.get)
    print(
        f"markers moved at OpenSim's pose {moving:.1e} m; own pose: objective {objective[0]:.6e} "
        f"(OpenSim {objective[1]:.6e}) m^2, markers up to {far[worst]:.1e} m ({worst}), "
        f"{sum(d < MARKER_TOL for d in far.values())} of {len(far)} within {MARKER_TOL} m"
    )
    assert moving < MARKER_TOL
    assert objective[0] <= objective[1]
