"""What the scaling tests share: the Rajagopal 2016 files and the static
pose's objective computed from the model's markers, independently of the
inverse kinematics code."""

from __future__ import annotations

import numpy as np
from mrsolve.kinematics.scale_setup import read_scale_setup
from mrsolve.kinematics.scaling import marker_positions
from mrsolve.kinematics.trc import read_trc
from mrsolve.models.model import Model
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
