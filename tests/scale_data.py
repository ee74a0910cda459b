"""What the scaling tests share: the Rajagopal 2016 files, the static
pose's objective computed from the model's markers (independently of the
inverse kinematics code), and ``tests/data/scale_parts.osim`` with a
synthetic static trial and setups written for it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ik_data import write_trc
from mrsolve.kinematics.scale_setup import read_scale_setup
from mrsolve.kinematics.scaling import default_pose, marker_positions
from mrsolve.kinematics.trc import read_trc
from mrsolve.models.model import Model
from mrsolve.models.osim import read_osim
from shared_data import DATA

RAJ = DATA / "rajagopal2016"
SETUPS = RAJ / "setups"
SCALE_ONLY = SETUPS / "scale_setup_walk_scaleOnly.xml"
PLACEMENT = SETUPS / "scale_setup_walk.xml"
STATIC_POSE = RAJ / "scale_output_walk.mot"  # OpenSim's static pose (8 decimals)


def placement_objective(model: Model, q: np.ndarray) -> float:
    """The Rajagopal static pose's weighted marker error at pose `q`: over the
    applied marker tasks of ``scale_setup_walk.xml`` that the trial has,
    sum w |p - o|^2 / (2 sum w) [m^2], o the trial's mean over 0 to 0.1 s."""
    trial = read_trc(RAJ / "static_walk_2.trc")
    tasks = read_scale_setup(PLACEMENT).placer.marker_tasks
    weights = {t.name: t.weight for t in tasks if t.apply and t.name in trial.names}
    keep = (trial.times >= 0.0) & (trial.times <= 0.1)
    observed = trial.positions[keep].mean(axis=0)
    p = marker_positions(model, q, set(weights))
    total = sum(
        w * np.sum((p[n] - observed[trial.names.index(n)]) ** 2) for n, w in weights.items()
    )
    return total / (2 * sum(weights.values()))


# ---- tests/data/scale_parts.osim and setups for it --------------------------------------

PARTS = Path(__file__).parent / "data" / "scale_parts.osim"
#: The synthetic subject: the model's markers at a pose, stretched by this
#: about the ground origin.
STRETCH = 1.1
#: scale_parts' measurements: (name, marker pairs, (body, axes)).
PARTS_MEASUREMENTS = (
    ("base_size", (("m_base", "m_tag"), ("m_frame", "m_tip")), (("base", "X Y"),)),
    ("arm_length", (("m_arm", "m_tip"),), (("arm", "Y"), ("tag", "X Y Z"))),
    ("slider_size", (("m_follow", "m_base"),), (("slider", "X Y Z"), ("follower", "Z"))),
)
#: scale_parts' manual scale factors (the measurements then set the axes they name).
PARTS_MANUAL = (("base", "1.1 0.9 1.2"), ("arm", "0.8 1.3 1.05"), ("follower", "0.9 1.0 1.1"))


def write_parts_trial(folder: Path, name: str = "parts_static.trc", n: int = 12) -> Path:
    """A static trial of scale_parts' markers: the model at elbow_angle 0.7,
    stretched by :data:`STRETCH`, n frames at 100 Hz (mm)."""
    model = read_osim(PARTS)
    q = default_pose(model)
    q[model.coordinate_names.index("elbow_angle")] = 0.7
    p = marker_positions(model, q)
    names = [m.name for m in model.markers]
    times = np.arange(n) / 100.0
    positions = np.array([[STRETCH * p[k] for k in names]] * n)
    return write_trc(folder / name, times, names, positions)


def write_parts_setup(
    folder: Path,
    trc: str = "parts_static.trc",
    *,
    measurements=PARTS_MEASUREMENTS,
    manual=PARTS_MANUAL,
    order: str = "manualScale measurements",
    time_range: str = "0 0.1",
    mass: float = 9.0,
    preserve: bool = False,
    marker_set: str = "Unassigned",
    placer: str = "<MarkerPlacer><apply>false</apply></MarkerPlacer>",
    model: Path | str = PARTS,
    name: str = "parts_setup.xml",
) -> Path:
    """A ScaleTool setup for scale_parts.osim (by default: manual factors,
    then the measurements over them on the axes they name, masses by volume,
    then to 9 kg; no marker placement)."""
    m_xml = "".join(
        f'<Measurement name="{m}"><apply>true</apply><MarkerPairSet><objects>'
        + "".join(
            f"<MarkerPair><markers> {' '.join(pair)}</markers></MarkerPair>" for pair in pairs
        )
        + "</objects><groups /></MarkerPairSet><BodyScaleSet><objects>"
        + "".join(f'<BodyScale name="{b}"><axes> {axes}</axes></BodyScale>' for b, axes in bodies)
        + "</objects><groups /></BodyScaleSet></Measurement>"
        for m, pairs, bodies in measurements
    )
    s_xml = "".join(
        f"<Scale><scales> {f}</scales><segment>{b}</segment><apply>true</apply></Scale>"
        for b, f in manual
    )
    path = folder / name
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="40000">\n'
        f'<ScaleTool name="parts_subject"><mass>{mass}</mass>\n'
        f"<GenericModelMaker><model_file>{model}</model_file>"
        f"<marker_set_file>{marker_set}</marker_set_file></GenericModelMaker>\n"
        f"<ModelScaler><apply>true</apply><scaling_order> {order}</scaling_order>"
        f"<MeasurementSet><objects>{m_xml}</objects><groups /></MeasurementSet>"
        f"<ScaleSet><objects>{s_xml}</objects><groups /></ScaleSet>"
        f"<marker_file>{trc}</marker_file><time_range> {time_range}</time_range>"
        f"<preserve_mass_distribution>{str(preserve).lower()}</preserve_mass_distribution>"
        "<output_model_file>parts_scaled.osim</output_model_file></ModelScaler>\n"
        f"{placer}\n</ScaleTool>\n</OpenSimDocument>\n"
    )
    return path
