"""Where the tests find the shared example data (``mrsolve.models.paths``),
and a marker for tests that need it."""

from pathlib import Path

import pytest
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.paths import data_dir


def _data() -> Path:
    try:
        return data_dir()
    except DataFileError:
        return Path("/nonexistent")


DATA = _data()
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="shared data not found")


def example_problem(name: str, coordinates: tuple[str, ...] | None = None):
    """The muscle redundancy problem of example `name` (its files, window
    and loads), balancing `coordinates` (default: the example's)."""
    from mrsolve.ocp.examples import example
    from mrsolve.ocp.problem import build_problem

    ex = example(name)
    return build_problem(ex.spec(coordinates=coordinates or ex.coordinates))
