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
