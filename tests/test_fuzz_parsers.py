"""The file readers against mutated copies of the shared files: every case
ends in mrsolve's one clear error (a :class:`MrsolveError`, which the
command line prints as one line with exit code 2) or in a result that is
whole (finite numbers of the right shapes), never in another exception.

Mutations (seeded, so every run tries the same cases): truncation, deleted
and duplicated lines, garbage bytes, two columns swapped, a number replaced
by NaN, inf or a huge value, a line's fields shuffled. Files: gait10dof18musc's
model, motion, loads (xml and its data file) and marker trajectories; the
loads xml is mutated beside an intact data file, and the data file beside
an intact xml. A sample of the cases also runs through ``mrsolve`` itself.
"""

from __future__ import annotations

import random
import shutil
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.external_loads import read_external_loads
from mrsolve.kinematics.pipeline import load_motion
from mrsolve.kinematics.trc import read_trc
from mrsolve.models.exceptions import MrsolveError
from mrsolve.models.osim import read_osim
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data

pytestmark = needs_data

GAIT = DATA / "gait10dof18musc"
SEED = 20261216
#: Cases per file kind.
CASES = 60
#: Of those, this many also run through the command line.
CLI_CASES = 6

FILES = {
    "osim": "subject01.osim",
    "mot": "subject01_walk_IK.mot",
    "loads_xml": "subject01_walk_grf.xml",
    "loads_mot": "subject01_walk_grf.mot",
    "trc": "subject01_walk.trc",
}


def _mutate(text: bytes, rng: random.Random) -> tuple[str, bytes]:
    lines = text.split(b"\n")
    kind = rng.choice(["truncate", "delete", "duplicate", "garbage", "swap", "number", "shuffle"])
    if kind == "truncate":
        return kind, text[: rng.randrange(len(text))]
    if kind == "delete":
        k = rng.randrange(len(lines))
        del lines[k : k + rng.randint(1, 5)]
    elif kind == "duplicate":
        k = rng.randrange(len(lines))
        lines[k:k] = lines[k : k + rng.randint(1, 5)]
    elif kind == "garbage":
        data = bytearray(text)
        for _ in range(rng.randint(1, 20)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        return kind, bytes(data)
    elif kind == "swap":
        k = rng.randrange(len(lines))
        cells = lines[k].split(b"\t")
        if len(cells) > 2:
            i, j = rng.sample(range(len(cells)), 2)
            cells[i], cells[j] = cells[j], cells[i]
            lines[k] = b"\t".join(cells)
    elif kind == "number":
        k = rng.randrange(len(lines))
        words = lines[k].split()
        numeric = [i for i, w in enumerate(words) if w.replace(b".", b"").lstrip(b"-").isdigit()]
        if numeric:
            i = rng.choice(numeric)
            words[i] = rng.choice([b"NaN", b"nan", b"inf", b"-inf", b"1e308", b"-1e300", b"1e999"])
            lines[k] = b" ".join(words)
    else:
        k = rng.randrange(len(lines))
        cells = lines[k].split(b"\t")
        rng.shuffle(cells)
        lines[k] = b"\t".join(cells)
    return kind, b"\n".join(lines)


def _finite(*arrays) -> None:
    for a in arrays:
        assert np.all(np.isfinite(np.asarray(a, dtype=float)))


def _read(kind: str, folder: Path) -> None:
    """Read the (possibly mutated) files of `folder` as mrsolve does."""
    if kind == "osim":
        model = read_osim(folder / FILES["osim"])
        assert model.muscles and model.coordinates
    elif kind == "mot":
        motion = load_motion(folder / FILES["osim"], folder / FILES["mot"])
        _finite(motion.q)
        assert motion.q.shape == (motion.table.n_rows, len(motion.model.coordinates))
    elif kind in ("loads_xml", "loads_mot"):
        loads = read_external_loads(folder / FILES["loads_xml"])
        _finite(loads.data.data)
    else:
        markers = read_trc(folder / FILES["trc"])
        assert markers.positions.shape[1:] == (len(markers.names), 3)


def _cases():
    rng = random.Random(SEED)
    out = []
    for kind in FILES:
        for k in range(CASES):
            out.append((kind, k, random.Random(rng.random())))
    return out


def _prepared(tmp_path: Path, kind: str, rng: random.Random) -> tuple[Path, str]:
    folder = tmp_path / "data"
    folder.mkdir()
    for name in FILES.values():
        shutil.copyfile(GAIT / name, folder / name)
    target = folder / FILES[kind]
    how, mutated = _mutate(target.read_bytes(), rng)
    target.write_bytes(mutated)
    return folder, how


@pytest.mark.parametrize(
    ("kind", "k", "rng"), _cases(), ids=lambda v: str(v) if not isinstance(v, random.Random) else ""
)
def test_mutated_file_is_refused_cleanly_or_read_whole(tmp_path, kind, k, rng):
    folder, how = _prepared(tmp_path, kind, rng)
    try:
        _read(kind, folder)
    except MrsolveError as e:
        message = str(e)
        assert message and "\n" not in message.strip(), (how, message)
    # Anything else (a traceback) fails the test.


@pytest.mark.parametrize("kind", list(FILES))
def test_mutated_files_through_the_command_line(tmp_path, capsys, kind):
    rng = random.Random(SEED + list(FILES).index(kind))
    for case in range(CLI_CASES):
        sub = tmp_path / f"case{case}"
        sub.mkdir()
        folder, how = _prepared(sub, kind, random.Random(rng.random()))
        out = sub / "out"
        if kind in ("osim", "mot"):
            args = ["geometry", "--model", str(folder / FILES["osim"]), "--ik"]
            args += [str(folder / FILES["mot"]), "--t0", "1.0", "--t1", "1.2", "--out", str(out)]
        elif kind == "trc":
            args = ["ik", "--model", str(folder / FILES["osim"]), "--markers"]
            args += [str(folder / FILES["trc"]), "--t0", "1.0", "--t1", "1.05", "--out", str(out)]
        else:
            args = [
                "id",
                "--model",
                str(folder / FILES["osim"]),
                "--ik",
                str(folder / FILES["mot"]),
            ]
            args += ["--loads", str(folder / FILES["loads_xml"]), "--t0", "1.0", "--t1", "1.2"]
            args += ["--out", str(out)]
        code = main(args)
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        errors = [line for line in err if not line.startswith("warning:")]
        assert code in (0, 2), (how, code, err)
        if code == 2:
            assert len(errors) == 1 and errors[0].startswith("mrsolve "), (how, err)
            assert not out.exists() or not any(out.iterdir()), how
        else:
            assert not errors, (how, err)
