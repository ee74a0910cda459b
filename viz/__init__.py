"""mrsolve.viz."""
