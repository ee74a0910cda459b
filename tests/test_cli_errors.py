"""Bad command lines and bad output paths: one line on stderr,
``mrsolve <command>: error: ...``, exit code 2, nothing written (an output
already there is left as it was); ``--help`` still shows the usage."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from mrsolve.viz import commands as viz_commands
from mrsolve.viz.cli import main
from shared_data import needs_data
from viz_data import small_solve


def _exit_code(args: list[str]) -> int:
    """`main`'s exit code, returned or raised (argparse exits)."""
    try:
        return main(args)
    except SystemExit as e:
        return e.code


def _one_error_line(capsys, prefix: str) -> str:
    err = capsys.readouterr().err.splitlines()
    err = [e for e in err if not e.startswith("warning:")]
    assert len(err) == 1, err
    assert err[0].startswith(f"{prefix}: error: "), err[0]
    return err[0]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# ---- usage errors ------------------------------------------------------------------------------

USAGE = {
    # the command's own check after parsing (UsageError)
    "ik without --model": (["ik", "--markers", "X.trc"], "mrsolve ik", "give --model and"),
    # arguments no parser takes are found by the top-level parser
    "run: option of another mode": (
        ["run", "--example", "rajagopal2016", "--from-markers", "--t0", "1"],
        "mrsolve run",
        "unrecognized arguments: --t0 1",
    ),
    "fk: not a number": (
        ["fk", "--t0", "abc", "--model", "m.osim", "--ik", "q.mot"],
        "mrsolve fk",
        "argument --t0: invalid float value: 'abc'",
    ),
    "fk: required options": (["fk"], "mrsolve fk", "required: --model, --ik"),
    "view: not a number": (["view", "f", "--frames", "x"], "mrsolve view", "--frames"),
    "no command": ([], "mrsolve", "required: COMMAND"),
    "unknown command": (["bogus"], "mrsolve", "invalid choice: 'bogus'"),
}


@pytest.mark.parametrize("case", list(USAGE))
def test_usage_error_is_one_line(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args, prefix, expected = USAGE[case]
    out = tmp_path / "out"
    if args and args[0] in ("ik", "fk"):
        args = [*args, "--out", str(out)]
    assert _exit_code(args) == 2
    assert expected in _one_error_line(capsys, prefix)
    assert list(tmp_path.iterdir()) == []


def test_help_shows_the_usage(capsys):
    assert _exit_code(["fk", "--help"]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("usage: mrsolve fk [-h] --model MODEL --ik IK")
    assert "--t0 T0" in printed and "options:" in printed


# ---- plot and view: formats and output paths ---------------------------------------------------


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    return small_solve(tmp_path_factory, 3)


@pytest.fixture
def no_viewer(monkeypatch):
    """A live viewer started by mistake would serve until Ctrl-C."""

    def refuse(*args, **kwargs):
        raise AssertionError("the live viewer was started")

    monkeypatch.setattr(viz_commands, "show_folder", refuse)


BAD_FORMATS = {
    "unknown": ("banana", "unknown file type 'banana'"),
    "one unknown of two": ("png,banana", "unknown file type 'banana'"),
    "empty": ("", "no file type"),
    "only commas": (" , ", "no file type"),
}


@needs_data
@pytest.mark.parametrize("case", list(BAD_FORMATS))
def test_plot_bad_format_writes_nothing(case, solved, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    text, expected = BAD_FORMATS[case]
    out = tmp_path / "figs"
    assert main(["plot", str(solved), "--format", text, "--out", str(out)]) == 2
    line = _one_error_line(capsys, "mrsolve plot")
    assert "--format" in line and expected in line, line
    assert "png, ps, raw" in line  # the supported ones
    assert not out.exists()


@needs_data
def test_plot_bad_format_leaves_earlier_figures(solved, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "figs"
    out.mkdir()
    (out / "excitations.png").write_bytes(b"earlier")
    before = _files(out)
    assert main(["plot", str(solved), "--format", "png,banana", "--out", str(out)]) == 2
    _one_error_line(capsys, "mrsolve plot")
    assert _files(out) == before


@needs_data
@pytest.mark.skipif(shutil.which("xelatex") is not None, reason="xelatex writes pgf")
def test_plot_format_matplotlib_cannot_write_writes_nothing(solved, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "figs"
    args = ["plot", str(solved), "--no-static", "--format", "png,pgf", "--out", str(out)]
    assert main(args) == 2
    assert "cannot write pgf" in _one_error_line(capsys, "mrsolve plot")
    assert not out.exists()


@needs_data
def test_plot_format_case_and_repeats(solved, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "figs"
    args = ["plot", str(solved), "--no-static", "--format", "PNG, svg,png", "--out", str(out)]
    assert main(args) == 0
    assert {p.suffix for p in out.iterdir()} == {".png", ".svg"}


@needs_data
def test_plot_empty_out_refused(solved, tmp_path, capsys, monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)
    assert _exit_code(["plot", str(solved), "--out", ""]) == 2
    assert "--out: empty path" in _one_error_line(capsys, "mrsolve plot")
    assert list(tmp_path.iterdir()) == []


@needs_data
@pytest.mark.parametrize("html", ["", " "])
def test_view_empty_html_refused(html, solved, tmp_path, capsys, monkeypatch, no_viewer):
    monkeypatch.chdir(tmp_path)
    assert _exit_code(["view", str(solved), "--html", html]) == 2
    assert "--html: empty path" in _one_error_line(capsys, "mrsolve view")
    assert list(tmp_path.iterdir()) == []


@needs_data
def test_view_html_under_a_file_cannot_be_written(solved, tmp_path, capsys, no_viewer):
    taken = tmp_path / "taken.txt"
    taken.write_text("mine")
    assert main(["view", str(solved), "--html", str(taken / "page.html")]) == 2
    line = _one_error_line(capsys, "mrsolve view")
    assert f"{taken / 'page.html'}: cannot write the page" in line, line
    assert [p.name for p in tmp_path.iterdir()] == ["taken.txt"]
    assert taken.read_text() == "mine"


@needs_data
@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="no /proc")
def test_view_html_in_proc_cannot_be_written(solved, capsys, no_viewer):
    assert main(["view", str(solved), "--html", "/proc/x.html"]) == 2
    assert "/proc/x.html: cannot write the page" in _one_error_line(capsys, "mrsolve view")
    assert not list(Path("/proc").glob(".x.html*"))
