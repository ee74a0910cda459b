"""Writing files so that nobody sees half of one: every output of mrsolve
goes through :func:`write_atomic` (one file) or :func:`replace_folder` (a
folder of results).

A file is written to a temporary file in its own folder and moved into
place with :func:`os.replace`, which is atomic on POSIX and Windows within
one file system: a reader (another process, a crash, Ctrl-C) finds either
the old file or the whole new one. Files get the ordinary mode (0644 less
the umask), not the 0600 of :func:`tempfile.mkstemp`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

from .exceptions import DataFileError

__all__ = [
    "write_atomic",
    "replace_folder",
    "ensure_folder",
    "read_xml_part",
    "setup_path",
    "exclusive",
    "not_a_file",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def ensure_folder(folder: str | os.PathLike[str]) -> Path:
    """Create `folder` (and its parents); DataFileError if that fails or a
    file is in the way."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise DataFileError(str(out), "is a file; give a folder for the output")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DataFileError(str(out), f"cannot create the folder ({e.strerror or e})") from None
    return out


@contextlib.contextmanager
def exclusive(lock: str | os.PathLike[str], wait: bool = True) -> Iterator[bool]:
    """Hold an exclusive lock on the file `lock` (created if missing) for
    the block: the processes that would build the same cache entry at once
    build it one after the other. Yields whether the lock is held: with
    `wait` False, False at once when another process holds it (and the
    block runs without it). POSIX ``flock``; elsewhere, or on a file
    system that refuses locks, no lock (yields True; the entries are still
    written atomically)."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield True
        return
    with open(lock, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        except OSError:  # e.g. ENOLCK on a network file system
            yield True
            return
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def write_atomic(
    path: str | os.PathLike[str], content: str | bytes | Callable[[Path], None]
) -> Path:
    """Write `content` to `path` atomically: text (UTF-8, ``\\n`` line ends),
    bytes, or a callable that writes the file at the path it is given (e.g.
    a plotting library's ``savefig``). The folder must exist."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        if callable(content):
            os.close(fd)
            content(Path(tmp))
        else:
            data = content.encode("utf-8") if isinstance(content, str) else content
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def replace_folder(
    folder: str | os.PathLike[str],
    files: Mapping[str, str | bytes | Callable[[Path], None]],
    is_ours: Callable[[Path], bool],
) -> list[Path]:
    """Make `folder` hold exactly `files` (name -> content as for
    :func:`write_atomic`), replacing whatever an earlier run left there.

    The files are written into a new sibling folder first, which then takes
    the old one's place (two renames), so an interrupted run leaves either
    the old results or the new ones, never a mixture. A folder that exists,
    is not empty and is not one of ours (`is_ours`) is refused: it may hold
    the user's own files.
    """
    out = Path(folder)
    if out.exists():
        if not out.is_dir():
            raise DataFileError(str(out), "is a file; give a folder for the results")
        if any(out.iterdir()) and not is_ours(out):
            raise DataFileError(
                str(out),
                "exists and does not hold mrsolve results; choose an empty or new folder",
            )
    parent = ensure_folder(out.resolve().parent)
    staging = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out.name}.new."))
    try:
        os.chmod(staging, 0o777 & ~_umask())
        for name, content in files.items():
            (staging / name).parent.mkdir(parents=True, exist_ok=True)
            write_atomic(staging / name, content)
        if out.exists():
            old = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out.name}.old."))
            os.replace(out, old / out.name)
            os.replace(staging, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return [out / name for name in files]


def not_a_file(path: str | os.PathLike[str], what: str) -> str | None:
    """Why `path` cannot be read as `what` (e.g. "an OpenSim .mot or .sto
    file"): not found, or a folder; None when it is a file. Each reader
    raises it with its own error class and the file's name."""
    p = Path(path)
    if p.is_file():
        return None
    if p.is_dir():
        return f"is a folder, not a file (expected {what})"
    return f"file not found (expected {what})"


def setup_path(setup: str | os.PathLike[str], written: str) -> Path:
    """The file a path written in the OpenSim setup `setup` (an .xml) names:
    relative to the setup's folder, as OpenSim reads it from there.

    Setups written on Windows separate folders with backslashes, which
    POSIX takes as part of a name (OpenSim on Linux then fails too). Such a
    path that is not found as written is tried with the backslashes as
    separators; when that one exists it is used, with a warning naming the
    setup and the path used. Otherwise the path as written is returned,
    for the reader's "file not found" to name it.
    """
    folder = Path(setup).parent
    path = Path(os.path.normpath(folder / written))
    if "\\" not in written or path.exists():
        return path
    posix = Path(os.path.normpath(folder / written.replace("\\", "/")))
    if not posix.exists():
        return path
    warnings.warn(
        f"{setup}: '{written}' is not found as written; reading {posix} (the backslashes "
        "taken as folder separators, as on Windows)",
        stacklevel=2,
    )
    return posix


def read_xml_part(path: str | os.PathLike[str], tag: str, what: str):
    """The `tag` element of an XML file (its root or a child of the root:
    OpenSim setups come with and without an ``<OpenSimDocument>``), for a
    file that is `what` (e.g. "an OpenSim IK setup .xml"); a missing,
    unreadable or malformed file, or one without it, raises DataFileError
    naming the file."""
    import xml.etree.ElementTree as ET

    p = Path(path)
    if problem := not_a_file(p, what):
        raise DataFileError(str(p), problem)
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as e:
        raise DataFileError(str(p), f"malformed XML ({e})") from None
    except OSError as e:
        raise DataFileError(str(p), f"cannot be read ({e.strerror})") from None
    part = root if root.tag == tag else root.find(tag)
    if part is None:
        raise DataFileError(str(p), f"<{root.tag}> holds no <{tag}>; not {what}")
    return part
