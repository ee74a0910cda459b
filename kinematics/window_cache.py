"""Window data kept on disk, so that solving the same trial again neither
rebuilds the skeleton nor recomputes its geometry and inverse dynamics.

An entry is keyed by the bytes of every input file (model, motion, external
loads and their data file, inverse dynamics file), the window's settings
and the source of the code that computes it (``mrsolve.models`` and
``mrsolve.kinematics``): a changed file, setting or geometry code is a new
key, never a stale entry. Entries are ``.npz`` files under
``cache_dir()/windows``, written atomically (concurrent workers may fill the
cache at once). ``MRSOLVE_NO_WINDOW_CACHE=1`` turns the cache off.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from functools import cache
from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.files import not_a_file, write_atomic
from mrsolve.models.paths import cache_dir

from .external_loads import loads_datafile
from .motion import Motion
from .window import WindowData, window_data

__all__ = ["cached_window_data", "window_key"]

#: Layout of an entry; a new layout makes new keys.
FORMAT = 1
_PACKAGES = (Path(__file__).resolve().parent, Path(__file__).resolve().parents[1] / "models")


@cache
def _code_digest() -> bytes:
    """Digest of the models' and kinematics' source files."""
    h = hashlib.sha256()
    for folder in _PACKAGES:
        for path in sorted(folder.glob("*.py")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.digest()


def window_key(motion: Motion, settings: dict, files: list[tuple[str | Path, str]]) -> str:
    """The cache key of a window of `motion` with `settings` (JSON-able)
    computed from `files` besides the model and the motion: (path, what it
    is) pairs; a missing one is refused (DataFileError) with what it is, as
    the computation would refuse it."""
    h = hashlib.sha256(f"window {FORMAT}".encode())
    h.update(_code_digest())
    h.update(json.dumps(settings, sort_keys=True).encode())
    for f in (motion.model.source, motion.table.source):
        h.update(Path(f).read_bytes())
    for f, what in files:
        if problem := not_a_file(f, what):
            raise DataFileError(str(f), problem)
        h.update(Path(f).read_bytes())
    return h.hexdigest()[:32]


def cached_window_data(
    motion: Motion,
    coordinates: tuple[str, ...],
    t0: float | None,
    t1: float | None,
    **options,
) -> WindowData:
    """:func:`~mrsolve.kinematics.window.window_data` (same arguments and
    result), from the cache when it holds this window."""
    loads, id_file = options.get("loads"), options.get("id_file")
    if os.environ.get("MRSOLVE_NO_WINDOW_CACHE") == "1" or not motion.table.source:
        return window_data(motion, coordinates, t0, t1, **options)
    files = []
    if loads is not None:
        files += [
            (loads, "an OpenSim ExternalLoads .xml"),
            (loads_datafile(loads), f"the loads .mot that the <datafile> of {loads} names"),
        ]
    if id_file is not None:
        files.append((id_file, "an inverse dynamics .sto or .mot file"))
    # The files are keyed by their bytes, the rest by value.
    settings = {
        k: v if k not in ("loads", "id_file") else v is not None for k, v in options.items()
    }
    settings |= {"coordinates": list(coordinates), "t0": t0, "t1": t1}
    path = cache_dir() / "windows" / f"{window_key(motion, settings, files)}.npz"
    if path.exists():
        with np.load(path) as z:
            return WindowData(
                z["times"],
                tuple(str(m) for m in z["muscles"]),
                tuple(str(c) for c in z["coordinates"]),
                z["length"],
                z["velocity"],
                z["moment_arm"],
                z["torque"],
                tuple(json.loads(str(z["switches"]))),
            )
    w = window_data(motion, coordinates, t0, t1, **options)
    buffer = io.BytesIO()
    np.savez(
        buffer,
        times=w.times,
        muscles=np.array(w.muscles),
        coordinates=np.array(w.coordinates),
        length=w.length,
        velocity=w.velocity,
        moment_arm=w.moment_arm,
        torque=w.torque,
        switches=np.array(json.dumps(list(w.switches))),
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, buffer.getvalue())
    return w
