"""The kinematics layer's commands: ``mrsolve geometry``, ``id``, ``fk``,
``ik`` and ``scale``."""

from __future__ import annotations

import argparse
import json
import time
from fnmatch import fnmatch
from pathlib import Path

from mrsolve.models.commandline import add_flags, output_folder, report_written
from mrsolve.models.exceptions import DataFileError, OptionError

__all__ = ["register"]


#: The files each command writes into --out (shell patterns). A folder
#: holding only these holds an earlier run's output and is replaced as a
#: whole (no moment-arm file of another model stays behind); a folder holding
#: any other file is refused.
_OUTPUTS = {
    "geometry": (
        "muscle_tendon_length.sto",
        "muscle_tendon_velocity.sto",
        "moment_arm_*.sto",
        "path_switches.json",
    ),
    "id": ("inverse_dynamics.sto",),
    "fk": ("body_origins.sto", "body_rotations.sto"),
}


def _out(path: str, expected: str = "the name of a folder for the results") -> str:
    """--out, refused when empty (it would name the current folder)."""
    if not path.strip():
        raise OptionError("--out", path, f"{expected} ('' names the current folder)")
    return path


def _foreign(command: str, folder: Path) -> list[str]:
    """The entries of `folder` that `command` does not write."""
    return sorted(
        e.name
        for e in folder.iterdir()
        if not (e.is_file() and any(fnmatch(e.name, pat) for pat in _OUTPUTS[command]))
    )


def _results_folder(command: str, path: str) -> Path:
    """--out of `command`, checked before any work: a new or empty folder,
    or one holding only an earlier output of `command` (DataFileError)."""
    out = output_folder(_out(path))
    # The folder is replaced as a whole: never the one we stand in, or the root.
    if out.resolve() == Path.cwd().resolve() or not out.resolve().name:
        what = "the current folder" if out.resolve() == Path.cwd().resolve() else "the root folder"
        raise DataFileError(str(out), f"is {what}; give a folder for the results")
    if out.is_dir():
        others = _foreign(command, out)
        if others:
            listed = ", ".join(others[:3]) + (" ..." if len(others) > 3 else "")
            raise DataFileError(
                str(out),
                f"holds {listed}, which mrsolve {command} does not write; choose a new or empty "
                f"folder (or one holding only an earlier mrsolve {command} output, which is "
                "replaced)",
            )
    return out


def _motion(a: argparse.Namespace):
    from .pipeline import load_motion

    return load_motion(a.model, a.ik, ignore_unsupported=a.ignore_unsupported)


def _write(command: str, out: Path, files: dict, started: float) -> int:
    """Make `out` hold exactly `files` (name -> Table or text): every table
    is rendered and checked first, then the folder is replaced as a whole
    (:func:`~mrsolve.models.files.replace_folder`)."""
    from mrsolve.models.files import replace_folder

    from .storage import sto_file_texts

    texts = sto_file_texts(out, {k: v for k, v in files.items() if not isinstance(v, str)})
    texts.update({k: v for k, v in files.items() if isinstance(v, str)})
    try:
        written = replace_folder(out, texts, lambda folder: not _foreign(command, folder))
    except OSError as e:
        raise DataFileError(str(out), f"cannot write the results ({e.strerror or e})") from e
    report_written(written, started)
    return 0


def _geometry(a: argparse.Namespace) -> int:
    from .filtering import cutoff_frequency
    from .path_switches import describe_switches, switch_report
    from .pipeline import geometry_files, geometry_tables

    started = time.perf_counter()
    out = _results_folder("geometry", a.out)
    cutoff = cutoff_frequency(a.cutoff)
    motion = _motion(a)
    geo, times = geometry_tables(motion, a.t0, a.t1, cutoff)
    print(f"{len(times)} frames, {len(motion.model.muscles)} muscles")
    rows = describe_switches(geo.switches, times, motion.model.coordinate_names)
    for line in switch_report(rows):
        print(line)
    files = geometry_files(motion, geo, times)
    if rows:
        files["path_switches.json"] = json.dumps(rows, indent=1) + "\n"
    return _write("geometry", out, files, started)


def _id(a: argparse.Namespace) -> int:
    from .filtering import cutoff_frequency
    from .pipeline import inverse_dynamics_table

    started = time.perf_counter()
    out = _results_folder("id", a.out)
    cutoff = cutoff_frequency(a.cutoff)
    motion = _motion(a)
    table = inverse_dynamics_table(motion, a.loads, a.t0, a.t1, cutoff)
    print(f"{table.n_rows} frames, {len(table.labels)} coordinates")
    return _write("id", out, {"inverse_dynamics.sto": table}, started)


def _fk(a: argparse.Namespace) -> int:
    from .pipeline import body_tables

    started = time.perf_counter()
    out = _results_folder("fk", a.out)
    origins, rotations = body_tables(_motion(a), a.t0, a.t1)
    files = {"body_origins.sto": origins, "body_rotations.sto": rotations}
    return _write("fk", out, files, started)


class _Progress:
    """Prints the frames done, at most once a second."""

    def __init__(self, what: str) -> None:
        self.what, self.last = what, 0.0

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if now - self.last >= 1.0 or done == total:
            self.last = now
            print(f"{self.what}: {done} of {total} frames", flush=True)


def _ik(a: argparse.Namespace) -> int:
    from mrsolve.models.commandline import UsageError

    from .ik_output import write_ik_results
    from .ik_setup import read_ik_setup
    from .inverse_kinematics import inverse_kinematics

    started = time.perf_counter()
    out = output_folder(_out(a.out))
    setup = read_ik_setup(a.setup) if a.setup else None
    model = a.model or (setup.model_file if setup else None)
    markers = a.markers or (setup.marker_file if setup else None)
    if model is None or markers is None:
        raise UsageError("give --model and --markers (or a --setup that names them)")
    progress = None if a.quiet else _Progress("inverse kinematics")
    result = inverse_kinematics(model, markers, setup, a.t0, a.t1, progress)
    name = setup.output_motion_file.name if setup and setup.output_motion_file else "ik.mot"
    locations = bool(setup and setup.report_marker_locations)
    written = write_ik_results(out, result, name, marker_locations=locations)
    print(
        f"{result.times.size} frames: marker RMS error {1e3 * result.rms_error.mean():.2f} mm on "
        f"average, largest marker error {1e3 * result.max_error.max():.2f} mm"
    )
    report_written(written, started)
    return 0


def _scale(a: argparse.Namespace) -> int:
    from mrsolve.models.commandline import output_file
    from mrsolve.models.files import ensure_folder
    from mrsolve.models.osim_writer import write_osim

    from .scaling import scale_model

    started = time.perf_counter()
    out = output_file(_out(a.out, "a file name ending in .osim"), ".osim")
    say = (lambda _line: None) if a.quiet else (lambda line: print(line, flush=True))
    result = scale_model(a.setup, a.model, say, static_pose=a.static_pose)
    ensure_folder(out.resolve().parent)
    try:
        written = write_osim(result.document, out)
    except OSError as e:
        raise DataFileError(str(out), f"cannot write the scaled model ({e.strerror or e})") from e
    report_written([written], started)
    return 0


def _common(p: argparse.ArgumentParser, loads: bool = False) -> None:
    p.add_argument("--model", required=True, help="OpenSim model (.osim)")
    p.add_argument("--ik", required=True, help="inverse kinematics motion (.mot/.sto)")
    if loads:
        p.add_argument("--loads", help="ExternalLoads (.xml) with its data file")
    p.add_argument("--t0", type=float, help="start time [s] (default: first frame)")
    p.add_argument("--t1", type=float, help="end time [s] (default: last frame)")
    p.add_argument("--out", required=True, help="output folder")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("geometry", help="muscle-tendon lengths, velocities and moment arms")
    _common(p)
    p.add_argument(
        "--cutoff",
        type=float,
        default=None,
        help="low-pass cutoff [Hz] of the coordinates for velocities (default: none)",
    )
    add_flags(p)
    p.set_defaults(run=_geometry)

    p = sub.add_parser("id", help="inverse dynamics generalized forces")
    _common(p, loads=True)
    p.add_argument(
        "--cutoff",
        type=float,
        default=6.0,
        help="low-pass cutoff [Hz] of the coordinates (default 6; negative: no filter)",
    )
    add_flags(p)
    p.set_defaults(run=_id)

    p = sub.add_parser("fk", help="body origins and rotations in ground")
    _common(p)
    add_flags(p)
    p.set_defaults(run=_fk)

    p = sub.add_parser(
        "ik",
        help="marker inverse kinematics (as OpenSim's IK tool): .trc in, .mot out",
        description="Solve, frame by frame, the weighted least squares OpenSim's "
        "InverseKinematicsTool solves (marker weights and coordinate tasks of the setup; "
        "locked, clamped and coupled coordinates). Writes the motion in OpenSim's .mot "
        "layout and the marker errors per frame.",
    )
    p.add_argument("--model", help="OpenSim model (.osim; default: the setup's)")
    p.add_argument("--markers", help="marker trajectories (.trc; default: the setup's)")
    p.add_argument("--setup", help="OpenSim IK setup (.xml): tasks, weights, time range")
    p.add_argument("--t0", type=float, help="start time [s] (default: the setup's, else first)")
    p.add_argument("--t1", type=float, help="end time [s] (default: the setup's, else last)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--quiet", action="store_true", help="do not show the frames done")
    add_flags(p, unsupported=False)
    p.set_defaults(run=_ik)

    p = sub.add_parser(
        "scale",
        help="scale a generic model to a subject (as OpenSim's ScaleTool): .osim out",
        description="Run an OpenSim scale setup: the marker set on the generic model, "
        "measurement-based and manual scale factors (body masses, inertias, joint frames, path "
        "points, wrap surfaces, markers; muscle fiber and tendon slack lengths by the path "
        "length ratio at the default pose), then marker placement on the static trial (its "
        "pose solved by inverse kinematics). Writes the scaled model, which OpenSim opens.",
    )
    p.add_argument("--model", help="generic OpenSim model (.osim; default: the setup's)")
    p.add_argument("--setup", required=True, help="OpenSim scale setup (.xml)")
    p.add_argument("--out", required=True, help="the scaled model to write (.osim)")
    p.add_argument(
        "--static-pose",
        help="place the markers at this pose (.mot/.sto: coordinates, or OpenSim's static "
        "pose states) instead of solving it",
    )
    p.add_argument("--quiet", action="store_true", help="do not show the steps")
    add_flags(p, unsupported=False)
    p.set_defaults(run=_scale)
