"""Example problems on the shared data: the paper's two models on their
walking trial, the Rajagopal 2016 model on its walking trial, and arm26.

Files are read from :func:`mrsolve.models.paths.data_dir` (``$MRSOLVE_DATA``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from mrsolve.models.exceptions import OptionError
from mrsolve.models.paths import data_dir

from .parameters import ParameterGroup
from .problem import ProblemSpec
from .tracking import EMGSpec, FiberLengthSpec

if TYPE_CHECKING:
    from .from_markers import MarkerTrial
    from .study import Study

__all__ = ["Example", "EXAMPLES", "STUDIES", "example", "us_tracking"]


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
        id_file: An inverse dynamics file in the folder to use instead of
            `loads`.
        emg: The EMG file in the folder, with `emg_map` (channel, muscles)
            and `emg_options` (:class:`~mrsolve.ocp.tracking.EMGSpec`'s
            other fields).
        options: Other ProblemSpec fields of the example.
        formulation: The formulation it is solved with.
        scale_setups, markers, ik_setup: The raw motion capture in the
            folder (ScaleTool setups, the trial's .trc, its IK setup), for
            ``--from-markers`` (:mod:`mrsolve.ocp.from_markers`).
    """

    name: str
    folder: str
    model: str
    ik: str
    loads: str | None
    t0: float
    t1: float
    coordinates: tuple[str, ...]
    id_file: str | None = None
    emg: str | None = None
    emg_map: tuple[tuple[str, tuple[str, ...]], ...] = ()
    emg_options: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    formulation: int = 3
    scale_setups: tuple[str, ...] = ()
    markers: str | None = None
    ik_setup: str | None = None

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
            "id_file": self.path("id_file"),
            **self.options,
        }
        if self.emg is not None:
            fields["emg"] = EMGSpec(str(self.path("emg")), self.emg_map, **self.emg_options)
        return ProblemSpec(**(fields | changes))

    def marker_trial(self, coordinates: tuple[str, ...] | None = None) -> MarkerTrial:
        """The example from its raw motion capture (OptionError if it has
        none)."""
        if self.markers is None:
            with_markers = [n for n, e in EXAMPLES.items() if e.markers is not None]
            raise OptionError(
                "from-markers",
                self.name,
                f"an example with motion capture: {', '.join(with_markers)}",
            )
        from .from_markers import MarkerTrial  # IK and scaling: only here

        folder = data_dir() / self.folder
        return MarkerTrial(
            scale_setups=tuple(str(folder / s) for s in self.scale_setups),
            markers=str(folder / self.markers),
            ik_setup=None if self.ik_setup is None else str(folder / self.ik_setup),
            loads=None if self.loads is None else str(folder / self.loads),
            coordinates=coordinates or self.coordinates,
            t0=self.t0,
            t1=self.t1,
        )


#: emg_walking's left channels and the muscles the MuscleRedundancySolver
#: example maps them to (its EMGheaders, in the file's column order).
EMG_WALKING_MAP = (
    ("PerB_l", ("per_brev_l",)),
    ("TA_l", ("tib_ant_l",)),
    ("PerL_l", ("per_long_l",)),
    ("GL_l", ("lat_gas_l",)),
    ("GM_l", ("med_gas_l",)),
    ("Sol_l", ("soleus_l",)),
    ("VL_l", ("vas_lat_l", "vas_int_l")),
    ("VM_l", ("vas_med_l",)),
    ("AddL_l", ("add_long_l",)),
    ("RF_l", ("rect_fem_l",)),
    ("TFL_l", ("tfl_l",)),
    ("GluMed_l", ("glut_med2_l",)),
    ("HamL_l", ("bifemsh_l",)),
    ("HamM_l", ("bifemlh_l",)),
)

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
        # OpenSim's pipeline: scaling on static_walk_1, marker placement on
        # static_walk_2, IK of the walking trial.
        scale_setups=("setups/scale_setup_walk_scaleOnly.xml", "setups/scale_setup_walk.xml"),
        markers="motion_capture_walk.trc",
        ik_setup="setups/ik_setup_walk.xml",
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
    # The MuscleRedundancySolver's EMG-constrained walking example: the
    # left leg's sagittal moments with the 14 left EMG channels (vastus
    # lateralis driving vastus intermedius too) as bands of +-0.1 around
    # each channel's scaled EMG, its weights (averaged cost terms), and
    # formulation 4 (its fiber velocity bounds keep the fibers within
    # v_M^max; with formulation 3 the bands leave no feasible force for
    # bifemlh_l in late swing).
    "emg_walking": Example(
        "emg_walking",
        "emg_walking",
        "ScaledModel.osim",
        "IK_gait.mot",
        None,
        1.2,
        2.3,
        ("ankle_angle_l", "knee_angle_l", "hip_flexion_l"),
        id_file="ID_gait.sto",
        emg="EMG_gait.mot",
        emg_map=EMG_WALKING_MAP,
        emg_options={"mode": "bound", "bound": 0.1, "scale": (0.01, 5.0), "weight": 0.1},
        options={"effort_weight": 0.001, "weight": 10.0, "averaged_cost": True},
        formulation=4,
    ),
}


def us_tracking() -> Study:
    """The MuscleRedundancySolver's ultrasound example: from trials 1, 2
    and 4, the tendon stiffness of med_gas_l, lat_gas_l and soleus_l (one
    factor, 0.2 to 1.2) and the optimal fiber and tendon slack lengths of
    med_gas_l and lat_gas_l (one factor each, 0.7 to 1.5), tracking
    med_gas_l's measured fiber length (weight 1) on the left ankle, knee
    and hip; trials 3 and 5 held out."""
    from .study import Study  # not at import: ocp.study loads the solver

    folder = data_dir() / "us_tracking"
    groups = (
        ParameterGroup("kT", ("med_gas_l", "lat_gas_l", "soleus_l"), (0.2, 1.2)),
        ParameterGroup("l_M0", ("med_gas_l", "lat_gas_l"), (0.7, 1.5)),
        ParameterGroup("l_Ts", ("med_gas_l", "lat_gas_l"), (0.7, 1.5)),
    )

    def trial(i: int) -> tuple[str, ProblemSpec]:
        return (
            f"trial_{i}",
            ProblemSpec(
                model=folder / "model.osim",
                motion=folder / f"trial_{i}_IK.mot",
                id_file=folder / f"trial_{i}_ID.mot",
                coordinates=("ankle_angle_l", "knee_angle_l", "hip_flexion_l"),
                fiber_lengths=FiberLengthSpec(folder / f"trial_{i}_US.mot", 1.0),
                estimate=groups,
            ),
        )

    return Study(tuple(trial(i) for i in (1, 2, 4)), tuple(trial(i) for i in (3, 5)))


#: Examples that estimate parameters (:class:`~mrsolve.ocp.study.Study`), by name.
STUDIES = {"us_tracking": us_tracking}


def example(name: str) -> Example:
    """The example called `name` (OptionError names the others)."""
    try:
        return EXAMPLES[name]
    except KeyError:
        raise OptionError("example", name, ", ".join([*EXAMPLES, *STUDIES])) from None
