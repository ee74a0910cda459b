"""mrsolve.kinematics: geometry and dynamics of a model's motion, with
Pinocchio.

- :mod:`~mrsolve.kinematics.skeleton`: the Pinocchio model and the coupling
  of model coordinates to its joints;
- :mod:`~mrsolve.kinematics.muscle_paths`: l_MT, v_MT, moment arms;
- :mod:`~mrsolve.kinematics.path_wrapping`: paths over wrap objects, as
  OpenSim builds them; :mod:`~mrsolve.kinematics.wrap_segment` (the
  single-segment interface), :mod:`~mrsolve.kinematics.wrap_cylinder`,
  :mod:`~mrsolve.kinematics.wrap_sphere`,
  :mod:`~mrsolve.kinematics.wrap_ellipsoid`, :mod:`~mrsolve.kinematics.wrap_torus`:
  the surfaces;
  :mod:`~mrsolve.kinematics.path_switches`: where wrapped paths switch;
- :mod:`~mrsolve.kinematics.couplers`: coordinate couplers (the coupler
  Jacobian, moment arms on the constraint manifold);
- :mod:`~mrsolve.kinematics.inverse_dynamics`: RNEA with external loads;
- :mod:`~mrsolve.kinematics.inverse_kinematics`: marker inverse kinematics
  as OpenSim's InverseKinematicsTool (setups in
  :mod:`~mrsolve.kinematics.ik_setup`, files out in
  :mod:`~mrsolve.kinematics.ik_output`);
- :mod:`~mrsolve.kinematics.scaling`: OpenSim's ScaleTool (scale factors
  from marker distances and by hand, the scaled document, marker
  placement), its setups in :mod:`~mrsolve.kinematics.scale_setup`;
- :mod:`~mrsolve.kinematics.filtering`: OpenSim's ID coordinate filtering;
- :mod:`~mrsolve.kinematics.storage`, :mod:`~mrsolve.kinematics.trc`,
  :mod:`~mrsolve.kinematics.external_loads`: the file formats;
- :mod:`~mrsolve.kinematics.pipeline`: from files to results.
"""

from .couplers import coupler_jacobian, dependent_values, independent_coordinates
from .ik_output import write_ik_results
from .ik_setup import IKSetup, read_ik_setup
from .inverse_dynamics import AppliedLoad, applied_loads, inverse_dynamics
from .inverse_kinematics import IKResult, inverse_kinematics
from .muscle_paths import PathGeometry, body_kinematics, path_geometry, path_points
from .path_switches import PathSwitch, describe_switches
from .pipeline import (
    Motion,
    body_tables,
    geometry_tables,
    inverse_dynamics_table,
    load_motion,
)
from .scale_setup import ScaleSetup, read_scale_setup
from .scaling import ScaleResult, scale_model
from .skeleton import Skeleton
from .storage import Table, read_table, write_sto
from .wrap_ellipsoid import wrap_ellipsoid, wrap_ellipsoid_batch
from .wrap_segment import SegmentWrap, wrap_segment
from .wrap_torus import torus_rows, wrap_torus

__all__ = [
    "AppliedLoad",
    "IKResult",
    "IKSetup",
    "Motion",
    "PathGeometry",
    "PathSwitch",
    "ScaleResult",
    "ScaleSetup",
    "SegmentWrap",
    "Skeleton",
    "Table",
    "applied_loads",
    "body_kinematics",
    "body_tables",
    "coupler_jacobian",
    "dependent_values",
    "describe_switches",
    "geometry_tables",
    "independent_coordinates",
    "inverse_dynamics",
    "inverse_dynamics_table",
    "inverse_kinematics",
    "load_motion",
    "path_geometry",
    "path_points",
    "scale_model",
    "read_ik_setup",
    "read_scale_setup",
    "read_table",
    "torus_rows",
    "wrap_ellipsoid",
    "wrap_ellipsoid_batch",
    "wrap_segment",
    "wrap_torus",
    "write_ik_results",
    "write_sto",
]
