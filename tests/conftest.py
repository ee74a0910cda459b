"""Test session setup.

The `opensim` and `casadi` wheels ship incompatible builds of libcasadi, so
whichever is imported second in a process fails to import. mrsolve needs
CasADi; importing it first makes every in-process ``importorskip("opensim")``
skip cleanly (those comparisons are optional: the OpenSim reference files in
../shared/data are what the parity tests use), whatever order pytest
collects the modules in.
"""

import casadi  # noqa: F401
