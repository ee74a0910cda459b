"""The window cache (:mod:`mrsolve.kinematics.window_cache`): a hit gives
exactly what computing gives, every input file and setting is in the key,
and a solve whose window is cached loads neither Pinocchio nor SciPy's
interpolation (what makes a repeated run start fast)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from mrsolve.kinematics.external_loads import loads_datafile
from mrsolve.kinematics.motion import load_motion
from mrsolve.kinematics.window import window_data
from mrsolve.kinematics.window_cache import cached_window_data
from mrsolve.ocp.examples import example
from shared_data import needs_data

pytestmark = needs_data


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MRSOLVE_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("MRSOLVE_NO_WINDOW_CACHE", raising=False)
    return tmp_path / "cache" / "windows"


def _spec():
    return example("gait10dof18musc").spec()


def _window(spec, motion=None, **changes):
    motion = motion or load_motion(spec.model, spec.motion)
    args = {"pad_frames": 5, "loads": spec.loads, "id_file": None, "cutoff_hz": 6.0}
    return cached_window_data(motion, spec.coordinates, spec.t0, spec.t1, **(args | changes))


def _same(a, b):
    for name in ("times", "length", "velocity", "moment_arm", "torque"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.muscles == b.muscles and a.coordinates == b.coordinates
    assert a.switches == b.switches


def test_hit_equals_computed(cache):
    spec = _spec()
    motion = load_motion(spec.model, spec.motion)
    first = _window(spec, motion)
    assert len(list(cache.glob("*.npz"))) == 1
    again = _window(spec, load_motion(spec.model, spec.motion))
    direct = window_data(motion, spec.coordinates, spec.t0, spec.t1, pad_frames=5, loads=spec.loads)
    _same(first, direct)
    _same(again, direct)


def test_settings_and_files_are_in_the_key(cache, tmp_path):
    spec = _spec()
    _window(spec)
    _window(spec, cutoff_hz=8.0)
    _window(spec, pad_frames=3)
    assert len(list(cache.glob("*.npz"))) == 3
    # The same motion with one value changed is another window.
    changed = _bump_last_value(spec.motion, tmp_path / "motion.mot")
    _window(spec, load_motion(spec.model, changed))
    assert len(list(cache.glob("*.npz"))) == 4
    # So is the same loads xml beside a data file with one value changed.
    xml = tmp_path / os.path.basename(spec.loads)
    shutil.copyfile(spec.loads, xml)
    datafile = loads_datafile(spec.loads)
    _bump_last_value(datafile, tmp_path / datafile.name)
    assert loads_datafile(xml) == tmp_path / datafile.name
    _window(spec, loads=str(xml))
    assert len(list(cache.glob("*.npz"))) == 5


def _bump_last_value(source, target):
    """`source` copied to `target` with the last value of its last row
    changed by 1e-3."""
    lines = open(source).read().splitlines()
    cells = lines[-1].split("\t")
    cells[-1] = repr(float(cells[-1]) + 1e-3)
    target.write_text("\n".join([*lines[:-1], "\t".join(cells)]) + "\n")
    return target


def test_cache_can_be_turned_off(cache, monkeypatch):
    monkeypatch.setenv("MRSOLVE_NO_WINDOW_CACHE", "1")
    _window(_spec())
    assert not cache.exists() or not list(cache.glob("*.npz"))


def test_cached_solve_path_loads_no_geometry_libraries(cache):
    """A fresh process building a problem whose window is cached imports
    neither Pinocchio nor scipy.interpolate."""
    probe = (
        "import json, sys, warnings\n"
        "warnings.simplefilter('ignore')\n"
        "from mrsolve.ocp.examples import example\n"
        "from mrsolve.ocp.problem import build_problem\n"
        "build_problem(example('gait10dof18musc').spec())\n"
        "print(json.dumps([m for m in ('pinocchio', 'scipy.interpolate') if m in sys.modules]))\n"
    )
    env = os.environ | {"MRSOLVE_CACHE": str(cache.parent)}

    def loaded():
        done = subprocess.run(
            [sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True
        )
        return json.loads(done.stdout.strip().splitlines()[-1])

    assert "pinocchio" in loaded()  # first run: the geometry is computed
    assert loaded() == []  # second: from the cache
