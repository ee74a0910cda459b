"""mrsolve.kinematics: geometry and dynamics of a model's motion, with
Pinocchio.

- :mod:`~mrsolve.kinematics.skeleton`: the Pinocchio model and the coupling
  of model coordinates to its joints;
- :mod:`~mrsolve.kinematics.muscle_paths`: l_MT, v_MT, moment arms;
- :mod:`~mrsolve.kinematics.path_wrapping`: paths over wrap objects, as
  OpenSim builds them; :mod:`~mrsolve.kinematics.wrap_segment` (the
  single-segment interface), :mod:`~mrsolve.kinematics.wrap_cylinder`,
  :mod:`~mrsolve.kinematics.wrap_sphere`: the surfaces;
  :mod:`~mrsolve.kinematics.path_switches`: where wrapped paths switch;
- :mod:`~mrsolve.kinematics.couplers`: coordinate couplers (the coupler
  Jacobian, moment arms on the constraint manifold);
- :mod:`~mrsolve.kinematics.inverse_dynamics`: RNEA with external loads;
- :mod:`~mrsolve.kinematics.filtering`: OpenSim's ID coordinate filtering;
- :mod:`~mrsolve.kinematics.storage`, :mod:`~mrsolve.kinematics.trc`,
  :mod:`~mrsolve.kinematics.external_loads`: the file formats;
- :mod:`~mrsolve.kinematics.pipeline`: from files to results.
"""

from .couplers import coupler_jacobian, dependent_values, independent_coordinates
from .inverse_dynamics import AppliedLoad, applied_loads, inverse_dynamics
from .muscle_paths import PathGeometry, body_kinematics, path_geometry, path_points
from .path_switches import PathSwitch, describe_switches
from .pipeline import (
    Motion,
    body_tables,
    geometry_tables,
    inverse_dynamics_table,
    load_motion,
)
from .skeleton import Skeleton
from .storage import Table, read_table, write_sto
from .wrap_segment import SegmentWrap, wrap_segment

__all__ = [
    "AppliedLoad",
    "Motion",
    "PathGeometry",
    "PathSwitch",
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
    "load_motion",
    "path_geometry",
    "path_points",
    "read_table",
    "wrap_segment",
    "write_sto",
]
