"""The paper's two example problems on the shared walking trial.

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
        model, ik, loads: File names in that folder.
        t0, t1: The gait cycle [s] (right heel strikes).
        coordinates: Coordinates whose inverse dynamics moments the muscles
            must produce.
    """

    name: str
    folder: str
    model: str
    ik: str
    loads: str
    t0: float
    t1: float
    coordinates: tuple[str, ...]

    def path(self, which: str) -> Path:
        return data_dir() / self.folder / getattr(self, which)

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
}


def example(name: str) -> Example:
    """The example called `name` (OptionError names the others)."""
    try:
        return EXAMPLES[name]
    except KeyError:
        raise OptionError("example", name, ", ".join(EXAMPLES)) from None
