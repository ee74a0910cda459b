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

from mrsolve.models.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        ".couplers": (
            "coupler_jacobian",
            "dependent_values",
            "independent_coordinates",
        ),
        ".ik_output": ("write_ik_results",),
        ".ik_setup": (
            "IKSetup",
            "read_ik_setup",
        ),
        ".inverse_dynamics": (
            "AppliedLoad",
            "applied_loads",
            "inverse_dynamics",
        ),
        ".inverse_kinematics": (
            "IKResult",
            "inverse_kinematics",
        ),
        ".muscle_paths": (
            "PathGeometry",
            "body_kinematics",
            "path_geometry",
            "path_points",
        ),
        ".path_switches": (
            "PathSwitch",
            "describe_switches",
        ),
        ".pipeline": (
            "Motion",
            "body_tables",
            "geometry_tables",
            "inverse_dynamics_table",
            "load_motion",
        ),
        ".scale_setup": (
            "ScaleSetup",
            "read_scale_setup",
        ),
        ".scaling": (
            "ScaleResult",
            "scale_model",
        ),
        ".skeleton": ("Skeleton",),
        ".storage": (
            "Table",
            "read_table",
            "write_sto",
        ),
        ".wrap_ellipsoid": (
            "wrap_ellipsoid",
            "wrap_ellipsoid_batch",
        ),
        ".wrap_segment": (
            "SegmentWrap",
            "wrap_segment",
        ),
        ".wrap_torus": (
            "torus_rows",
            "wrap_torus",
        ),
    },
)
