"""``mrsolve plot``: the figures of solutions, rendered headless (matplotlib's
Agg canvas), as valid PNG and PDF files of plausible size; several
solutions overlaid; static optimization computed or read from a folder;
the message when matplotlib is missing."""

from __future__ import annotations

import sys

import pytest
from mrsolve.ocp.examples import example
from mrsolve.viz.cli import main
from mrsolve.viz.plots import FIGURES
from shared_data import needs_data
from viz_data import small_solve

pytestmark = needs_data

pytest.importorskip("matplotlib")


def _check_png(path) -> None:
    from PIL import Image

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 20_000
    with Image.open(path) as img:
        img.verify()
    with Image.open(path) as img:
        w, h = img.size
    assert w >= 600 and h >= 400


def _check_pdf(path) -> None:
    data = path.read_bytes()
    assert data.startswith(b"%PDF-") and data.rstrip().endswith(b"%%EOF")
    assert len(data) > 10_000
    assert b"/Type /Page" in data


@pytest.fixture(scope="module")
def solves(tmp_path_factory):
    return small_solve(tmp_path_factory, 3), small_solve(tmp_path_factory, 4)


def test_plot_two_solutions_with_static_computed(solves, tmp_path, capsys):
    f3, f4 = solves
    out = tmp_path / "figs"
    args = ["plot", str(f3), "--compare", str(f4), "--out", str(out), "--format", "png,pdf,svg"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    for name in FIGURES:
        _check_png(out / f"{name}.png")
        _check_pdf(out / f"{name}.pdf")
        assert f"wrote {out / name}.png" in printed
    # Labels, titles and both solutions are in the figures (PDF text is
    # compressed and PNG cannot be read back: the SVG shows them).
    svg = (out / "excitations.svg").read_text()
    for text in ("gastroc_r", "tib_ant_r", "gait cycle [%]", "excitation [-]", f3.name, f4.name):
        assert text in svg, text
    act = (out / "activations.svg").read_text()
    assert "static optimization" in act and "activation [-]" in act
    assert "reserve torque [N m]" in (out / "reserves.svg").read_text()
    assert "tendon force [N]" in (out / "tendon_forces.svg").read_text()


def test_plot_with_a_static_folder(solves, tmp_path):
    ex = example("gait10dof18musc")
    static = tmp_path / "static"
    args = ["static", "--model", str(ex.path("model")), "--ik", str(ex.path("ik"))]
    args += ["--loads", str(ex.path("loads")), "--coordinates", ",".join(ex.coordinates)]
    args += ["--t0", str(ex.t0), "--t1", str(ex.t1), "--quiet", "--out", str(static)]
    assert main(args) == 0
    out = tmp_path / "figs"
    args = ["plot", str(solves[0]), "--static", str(static), "--out", str(out)]
    assert main([*args, "--format", "png,svg"]) == 0
    for name in FIGURES:
        _check_png(out / f"{name}.png")
    assert "static optimization (static)" in (out / "activations.svg").read_text()


def test_plot_without_static(solves, tmp_path):
    out = tmp_path / "figs"
    assert main(["plot", str(solves[0]), "--no-static", "--out", str(out), "--format", "png"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}.png" for n in FIGURES)


def test_plot_default_folder(solves):
    folder = solves[0]
    assert main(["plot", str(folder), "--no-static", "--format", "png"]) == 0
    assert (folder / "plots" / "excitations.png").is_file()


def test_plot_missing_folder(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "nothing")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_plot_without_matplotlib(solves, tmp_path, monkeypatch, capsys):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["plot", str(solves[0]), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "pip install 'mrsolve[plot]'" in err and len(err.strip().splitlines()) == 1
