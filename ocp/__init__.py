"""mrsolve.ocp."""
