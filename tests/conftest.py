"""Test session setup.

The `opensim` and `casadi` wheels ship incompatible builds of libcasadi, so
whichever is imported second in a process fails to import. mrsolve needs
CasADi, so CasADi is imported first here, and the tests that call OpenSim
in-process (marked ``@pytest.mark.opensim``) are left out of this session;
``tests/test_opensim_process.py`` runs them all in a fresh process that
never imports CasADi (``MRSOLVE_OPENSIM_PROCESS=1``) whenever OpenSim is
installed.
"""

import os

OPENSIM_PROCESS = os.environ.get("MRSOLVE_OPENSIM_PROCESS") == "1"

if not OPENSIM_PROCESS:
    import casadi  # noqa: F401


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "opensim: calls OpenSim in-process; run by tests/test_opensim_process.py in a "
        "fresh process without CasADi",
    )


def pytest_collection_modifyitems(config, items):
    if OPENSIM_PROCESS:
        return
    kept = [item for item in items if item.get_closest_marker("opensim") is None]
    if len(kept) < len(items):
        config.hook.pytest_deselected(items=[i for i in items if i not in kept])
        items[:] = kept
