"""Where mrsolve finds the shared example data and keeps converted models.

Both locations can be overridden with environment variables:
``MRSOLVE_DATA`` (the folder holding ``gait10dof18musc/``, ``gait2392/``, ...)
and ``MRSOLVE_CACHE`` (where converted URDFs, meshes and muscle files go).
"""

from __future__ import annotations

import os
from pathlib import Path

from .exceptions import DataFileError

_REPO_ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    """The shared example data folder.

    Order: ``$MRSOLVE_DATA``; ``../shared/data`` beside the source checkout;
    ``../shared/data`` and ``shared/data`` relative to the working directory.
    """
    env = os.environ.get("MRSOLVE_DATA")
    if env:
        p = Path(env).expanduser()
        if not p.is_dir():
            raise DataFileError(str(p), "MRSOLVE_DATA does not name a folder")
        return p
    candidates = [
        _REPO_ROOT.parent / "shared" / "data",
        Path.cwd().parent / "shared" / "data",
        Path.cwd() / "shared" / "data",
    ]
    for c in candidates:
        if c.is_dir():
            return c
    raise DataFileError(
        str(candidates[0]),
        "example data not found; set MRSOLVE_DATA to the folder holding gait10dof18musc/",
    )


def cache_dir() -> Path:
    """Folder for converted models (git-ignored): ``$MRSOLVE_CACHE`` or
    ``~/.cache/mrsolve``."""
    env = os.environ.get("MRSOLVE_CACHE")
    p = Path(env).expanduser() if env else Path.home() / ".cache" / "mrsolve"
    p.mkdir(parents=True, exist_ok=True)
    return p
