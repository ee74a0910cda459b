"""mrsolve.muscles."""
