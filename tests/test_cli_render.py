"""``femshell render DIR``: figures and renders of an existing run folder, clear errors otherwise.

One tiny run (tau = 20 on a cap of radius 5, point indenter to delta = 1 and 2, a 592-triangle
mesh, VTK series and wrinkle counts on) is made once and copied for each test.
"""

import json
import shutil
from pathlib import Path

import pytest

from femshell.io import render
from femshell.cli import EXIT_USAGE, main

SCENE = """\
name = "tiny-render"
[shell]
tau = 20.0
cap_radius = 5.0
[indenter]
kind = "point"
depths = [1.0, 2.0]
[mesh]
m_max = 20
level = -2
[outputs]
vtk = true
wrinkles = true
"""

FIGURES = {"force_indentation.png", "wave_number_profiles.png", "normalized_wave_number.png",
           "mps_rings.png", "ring_spectra.png"}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A finished tiny run folder (do not modify: tests work on copies)."""
    root = tmp_path_factory.mktemp("render_run")
    scene = root / "scene.toml"
    scene.write_text(SCENE)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FEMSHELL_MESH_CACHE", str(root / "mesh-cache"))
        assert main(["run", str(scene), "--out", str(root / "run")]) == 0
    return root / "run"


@pytest.fixture
def run_copy(tiny_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(tiny_run, out)
    return out


def _printed(capsys):
    out, err = capsys.readouterr()
    return [line for line in out.splitlines() if line], err


def test_render_writes_figures_and_renders(run_copy, capsys, can_render):
    assert main(["render", str(run_copy)]) == 0
    printed, err = _printed(capsys)
    figures = {p.name for p in (run_copy / "figures").glob("*.png")}
    renders = sorted(p.name for p in (run_copy / "renders").glob("*.png"))
    assert FIGURES <= figures
    assert renders == ["mps_00000.png", "mps_00001.png"]  # one per saved depth
    # every file written is printed, one per line, and exists
    assert {p.rsplit("/", 1)[-1] for p in printed} == figures | set(renders)
    assert all(Path(p).is_file() for p in printed)
    assert f"{len(printed)} file(s) written" in err
    summary = json.loads((run_copy / "summary.json").read_text())
    assert "renders/mps_00001.png" in summary["outputs_written"]
    assert "figures/force_indentation.png" in summary["outputs_written"]
    assert summary["status"] == "complete"  # the rest of the summary is untouched


def test_figures_only_and_renders_only(run_copy, capsys, can_render):
    assert main(["render", str(run_copy), "--figures-only"]) == 0
    assert FIGURES <= {p.name for p in (run_copy / "figures").glob("*.png")}
    assert not (run_copy / "renders").exists()
    shutil.rmtree(run_copy / "figures")
    capsys.readouterr()
    assert main(["render", str(run_copy), "--renders-only"]) == 0
    printed, _ = _printed(capsys)
    assert len(printed) == 2 and all("renders" in p for p in printed)
    assert not (run_copy / "figures").exists()


def test_not_a_run_folder(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    for folder in (tmp_path / "empty", tmp_path / "missing"):
        assert main(["render", str(folder)]) == EXIT_USAGE
        out, err = capsys.readouterr()
        assert "is not a run folder" in err and str(folder) in err
        assert ("has no summary.json" if folder.exists() else "does not exist") in err
        assert "Traceback" not in err and not out
    assert not (tmp_path / "empty" / "figures").exists()


def test_run_without_vtk_gets_figures_only(run_copy, capsys):
    (run_copy / "shell.pvd").unlink()
    for vtu in run_copy.glob("shell_*.vtu"):
        vtu.unlink()
    assert main(["render", str(run_copy)]) == 0
    printed, err = _printed(capsys)
    assert "[outputs] vtk = true" in err
    assert not (run_copy / "renders").exists()
    assert printed and all("figures" in p for p in printed)
    # asking for renders only is then an error that says why
    assert main(["render", str(run_copy), "--renders-only"]) == EXIT_USAGE
    _, err = capsys.readouterr()
    assert "no shell.pvd" in err and "vtk = true" in err


def test_no_opengl_skips_renders_keeps_figures(run_copy, capsys, monkeypatch):
    def broken():
        raise RuntimeError("no OpenGL here")

    monkeypatch.setattr(render, "_checked", {})
    monkeypatch.setattr(render, "_pyvista", broken)
    assert main(["render", str(run_copy)]) == 0
    printed, err = _printed(capsys)
    assert "renders skipped" in err and "no OpenGL here" in err
    assert FIGURES <= {p.name for p in (run_copy / "figures").glob("*.png")}
    assert not list(run_copy.glob("renders/*.png"))
    assert printed and all("figures" in p for p in printed)


def test_damaged_summary_is_a_clear_error(run_copy, capsys):
    (run_copy / "summary.json").write_text("{ not json")
    assert main(["render", str(run_copy), "--figures-only"]) == EXIT_USAGE
    _, err = capsys.readouterr()
    assert "summary.json" in err and "not valid JSON" in err and "Traceback" not in err
