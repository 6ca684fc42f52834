"""Every packaged scene parses, and its mesh resolves the wave numbers it is expected to show.

No solving: the scenes are read, their mesh recipes built from the scene (as ``femshell run``
does, :func:`femshell.run.mesh_recipe`) and the recipe's sector count compared with the
far-from-threshold edge prediction ``m_edge = 2.26 (tau delta_max)^(1/2)`` of the deepest depth.
"""

import math

import pytest

from femshell.reference import theory
from femshell.run import mesh_recipe
from femshell.io.scene import load_scene, packaged_scenes, resolved_m_max

SCENES = packaged_scenes()

#: The paper's FE study (section 4): (tau, deepest delta) of every packaged paper scene.
PAPER_RUNS = {
    "default": (188.8, 5.0),
    "paper-tau188-d15": (188.8, 15.0),
    "paper-tau188-d33": (188.8, 33.0),
    "paper-tau188-d60": (188.8, 60.0),
    "paper-tau944-d5": (944.2, 5.0),
    "paper-tau1888-d5": (1888.3, 5.0),
}


def test_the_paper_runs_are_packaged():
    missing = sorted(set(PAPER_RUNS) - set(SCENES))
    assert not missing, f"packaged scenes missing: {missing}"


@pytest.mark.parametrize("name", sorted(SCENES))
def test_scene_parses_and_mesh_covers_m_edge(name):
    scene = load_scene(SCENES[name])
    assert scene.max_depth > 0
    m_edge = theory.edge_wave_number(scene.shell.tau, scene.max_depth)
    m_max = resolved_m_max(scene)
    assert m_max >= m_edge, f"{name}: m_max {m_max} < m_edge {m_edge:.1f}"
    recipe = mesh_recipe(scene)
    assert recipe.m_max == m_max
    # sectors at the outside: elements_per_wavelength per wavelength 2 pi / m_max
    assert recipe.n_sectors >= scene.mesh.elements_per_wavelength * m_edge
    # the finely graded zone reaches past the predicted outer edge of the wrinkled zone
    _, outer = theory.wrinkled_zone(scene.max_depth)
    assert recipe.fine_radius >= min(outer, scene.shell.cap_radius)


@pytest.mark.parametrize("name", sorted(set(PAPER_RUNS) & set(SCENES)))
def test_paper_scene_parameters(name):
    scene = load_scene(SCENES[name])
    tau, delta = PAPER_RUNS[name]
    assert math.isclose(scene.shell.tau, tau, rel_tol=2e-3)
    assert scene.max_depth == delta
    assert scene.indenter.kind == "flat"
    assert scene.shell.physical is not None
    assert math.isclose(scene.shell.physical.L, 0.8) and math.isclose(scene.shell.physical.t, 5e-5)
    # the punch is the paper's 5 mm one, in units of l_p
    assert math.isclose(scene.indenter.radius * scene.shell.physical.length_scale(), 0.005,
                        rel_tol=1e-9)
    assert scene.outputs.wrinkles
    # the wrinkles are counted on the face: validation/reports/fiber_study_default/ (the faces
    # see them on ~10x more rings than the mid-surface)
    assert scene.outputs.fiber == "bottom"
    if name != "default":  # the paper scenes: follow the branch, auto mesh, VTK and plots
        assert scene.wrinkling.follow and scene.mesh.m_max == "auto"
        assert scene.outputs.vtk and scene.outputs.plots


def test_scene_name_beside_a_folder_of_that_name(tmp_path, monkeypatch, capsys):
    # `femshell run paper-tau944-d5 --out paper-tau944-d5 --resume`, from the folder holding the
    # run: the argument names a folder there, not a scene file, so it is the packaged scene
    # (not "cannot read scene file ...: Is a directory").  A file of that name still wins.
    from femshell.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper-tau944-d5").mkdir()
    assert main(["check", "paper-tau944-d5"]) == 0
    assert 'name = "paper-tau944-d5"' in capsys.readouterr().out
    (tmp_path / "default").write_text('name = "mine"\n[shell]\ntau = 50.0\ncap_radius = 5.0\n'
                                      '[indenter]\nkind = "point"\ndepths = [1.0]\n')
    assert main(["check", "default"]) == 0
    assert 'name = "mine"' in capsys.readouterr().out
