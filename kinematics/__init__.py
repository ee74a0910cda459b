"""mrsolve.kinematics."""
