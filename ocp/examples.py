"""Example problems on the shared data: the paper's two models on their
walking trial, the Rajagopal 2016 model on its walking trial, and arm26.

Files are read from :func:`mrsolve.models.paths.data_dir` (``$MRSOLVE_DATA``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mrsolve.models.exceptions import OptionError
from mrsolve.models.paths import data_dir

from .problem import ProblemSpec

__all__ = ["Example", "EXAMPLES", "example"]


@dataclass(frozen=True)
class Example:
    """One problem: files, time window [s], coordinates to balance and,
    where the paper names them, the muscles.

    Attributes:
        name: Example name.
        folder: Folder under the data directory.
        model, ik, loads: File names in that folder (loads None: no
            external loads).
        t0, t1: The window [s] (for gait: a right gait cycle, heel strike
            to heel strike).
        coordinates: Coordinates whose inverse dynamics moments the muscles
            must produce.
    """

    name: str
    folder: str
    model: str
    ik: str
    loads: str | None
    t0: float
    t1: float
    coordinates: tuple[str, ...]

    def path(self, which: str) -> Path | None:
        name = getattr(self, which)
        return None if name is None else data_dir() / self.folder / name

    def spec(self, **changes) -> ProblemSpec:
        """The example's problem (`changes`: other ProblemSpec fields)."""
        fields = {
            "model": self.path("model"),
            "motion": self.path("ik"),
            "coordinates": self.coordinates,
            "t0": self.t0,
            "t1": self.t1,
            "loads": self.path("loads"),
        }
        return ProblemSpec(**(fields | changes))


RIGHT_LEG = ("hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r")

EXAMPLES: dict[str, Example] = {
    "gait10dof18musc": Example(
        "gait10dof18musc",
        "gait10dof18musc",
        "subject01.osim",
        "subject01_walk_IK.mot",
        "subject01_walk_grf.xml",
        0.618,
        1.853,
        ("hip_flexion_r", "knee_angle_r", "ankle_angle_r"),
    ),
    "gait2392": Example(
        "gait2392",
        "gait2392",
        "subject01_simbody.osim",
        "subject01_walk1_ik.mot",
        "subject01_walk1_grf.xml",
        0.618,
        1.853,
        ("hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r"),
    ),
    # Rajagopal et al. 2016 (wrap cylinders, patella couplers), OpenSim's
    # scaled subject and IK of the walking trial: the right gait cycle.
    "rajagopal2016": Example(
        "rajagopal2016",
        "rajagopal2016",
        "subject_scaled_walk.osim",
        "ik_walk.mot",
        "grf_walk.xml",
        0.268,
        1.412,
        RIGHT_LEG,
    ),
    # Both legs at once: solved as two independent blocks.
    "rajagopal2016_both_legs": Example(
        "rajagopal2016_both_legs",
        "rajagopal2016",
        "subject_scaled_walk.osim",
        "ik_walk.mot",
        "grf_walk.xml",
        0.268,
        1.412,
        RIGHT_LEG + tuple(c.removesuffix("_r") + "_l" for c in RIGHT_LEG),
    ),
    # The arm's elbow flexion (cylinders and ellipsoids; no external loads).
    "arm26": Example(
        "arm26",
        "arm26",
        "arm26.osim",
        "arm26_InverseKinematics.mot",
        None,
        0.0,
        1.0,
        ("r_shoulder_elev", "r_elbow_flex"),
    ),
}


def example(name: str) -> Example:
    """The example called `name` (OptionError names the others)."""
    try:
        return EXAMPLES[name]
    except KeyError:
        raise OptionError("example", name, ", ".join(EXAMPLES)) from None
