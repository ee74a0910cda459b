"""mrsolve.models."""
