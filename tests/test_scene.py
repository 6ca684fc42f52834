"""Scene parsing: the paper's conversions and clear errors for bad input."""

import math

import pytest

from femshell.io.scene import (
    SceneError,
    capillary_length,
    default_scene_path,
    dimensionless_pressure,
    load_scene,
    parse_scene,
    scene_to_toml,
)

import tomllib

PAPER = {"E": 7e9, "nu": 0.3, "R": 1.0, "t": 5e-5, "L": 0.8}


def physical(pressure, **extra):
    shell = dict(PAPER, pressure=pressure)
    shell.update(extra)
    return {"name": "x", "shell": shell}


@pytest.mark.parametrize("pressure, tau", [(1e3, 188), (5e3, 944), (10e3, 1888)])
def test_paper_tau(pressure, tau):
    # Paper, section 4: p = 1, 5, 10 kPa give tau = 188, 944, 1888.  By hand the values are
    # 188.83, 944.15, 1888.3: the paper truncates to an integer.
    scene = parse_scene(physical(pressure))
    assert math.floor(scene.shell.tau) == tau


def test_paper_capillary_length():
    # Paper, section 4: l_p >~ 5 cm; by hand (1e3 * 1 / (7e9 * 5e-5))^(1/2) = 0.053452 m
    lp = capillary_length(7e9, 5e-5, 1.0, 1e3)
    assert lp == pytest.approx(0.053452, rel=1e-4)
    scene = parse_scene(physical(1e3))
    assert scene.shell.cap_radius == pytest.approx(0.8 / lp, rel=1e-12)
    assert scene.shell.cap_radius == pytest.approx(14.97, abs=0.01)


def test_tau_formula_by_hand():
    # tau = p R^2 sqrt(12 (1 - nu^2)) / (E t^2): the same expression written out
    tau = dimensionless_pressure(7e9, 5e-5, 1.0, 0.3, 1e3)
    assert tau == pytest.approx(1e3 * math.sqrt(12 * 0.91) / (7e9 * 2.5e-9), rel=1e-12)


def test_flat_punch_radius_converted_to_lp():
    raw = physical(1e3)
    raw["indenter"] = {"kind": "flat", "radius": 0.005, "depths": [1.0]}
    scene = parse_scene(raw)
    assert scene.indenter.radius == pytest.approx(0.005 / 0.053452, rel=1e-4)


def test_default_scene_loads_and_round_trips():
    scene = load_scene(default_scene_path())
    assert scene.shell.tau == pytest.approx(188.8, abs=0.1)
    again = parse_scene(tomllib.loads(scene_to_toml(scene)))
    assert again.shell.tau == pytest.approx(scene.shell.tau, rel=1e-15)
    assert again.mesh == scene.mesh and again.solver == scene.solver
    assert again.indenter == scene.indenter and again.outputs == scene.outputs


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda r: r["shell"].update(nu=0.5), ["[shell] nu", "[0, 0.5)"]),
        (lambda r: r["shell"].update(nu=-0.1), ["[shell] nu", "[0, 0.5)"]),
        (lambda r: r["shell"].update(t=0.0), ["[shell] t", "(0, R)"]),
        (lambda r: r["shell"].update(t=-1e-5), ["[shell] t"]),
        (lambda r: r["shell"].update(pressure=0.0), ["[shell] pressure", "> 0"]),
        (lambda r: r["shell"].update(E="7 GPa"), ["[shell] E", "number"]),
        (lambda r: r["shell"].update(nu=True), ["[shell] nu", "number"]),
        (lambda r: r["shell"].update(tau=188.0), ["mixes physical"]),
        (lambda r: r["shell"].pop("L"), ["lacks L"]),
        (lambda r: r["shell"].update(colour="red"), ["unknown key", "colour"]),
        (lambda r: r.update(extra=1), ["unknown key", "extra"]),
        (lambda r: r.update(indenter={"kind": "flat", "radius": 1.0, "depths": [1.0]}),
         ["radius", "smaller than the cap"]),
        (lambda r: r.update(indenter={"kind": "flat", "depths": [1.0]}), ["radius > 0"]),
        (lambda r: r.update(indenter={"kind": "cone", "depths": [1.0]}), ["kind", "point, flat"]),
        (lambda r: r.update(indenter={"kind": "point", "depths": [2.0, 1.0]}), ["increasing"]),
        (lambda r: r.update(indenter={"kind": "point", "depths": []}), ["depths is empty"]),
        (lambda r: r.update(mesh={"element": "quad"}), ["[mesh] element", "morley, argyris"]),
        (lambda r: r.update(mesh={"m_max": 2.5}), ["[mesh] m_max", "auto"]),
        (lambda r: r.update(outputs={"vtk": "yes"}), ["[outputs] vtk", "true or false"]),
        (lambda r: r.update(solver={"tol": 1.0}), ["[solver] tol", "out of range"]),
        (lambda r: r.update(solver={"step_growth": 0.9}), ["[solver] step_growth", "[1, 10]"]),
        (lambda r: r.update(solver={"step_shrink": 0.0}), ["[solver] step_shrink", "(0, 1]"]),
        (lambda r: r.update(solver={"rtol_stagnation": 0.1}),
         ["[solver] rtol_stagnation", "out of range"]),
        (lambda r: r.update(solver={"fast_iterations": 12}),
         ["slow_iterations = 10", "fast_iterations = 12"]),
        (lambda r: r.update(solver={"first_attempt_max_iter": 0}),
         ["[solver] first_attempt_max_iter", "[1, 1000]"]),
        (lambda r: r.update(indenter={"kind": "point", "depths": [300.0]},
                            outputs={"wrinkles": True}), ["(0, 200]"]),
        (lambda r: r.update(indenter={"kind": "point", "depths": [150.0]},
                            outputs={"wrinkles": True}), ["too small for the wrinkled zone"]),
        # m_edge = 2.26 (188.83 * 5)^(1/2) = 69.4 -> 70 needed (paper, section 6)
        (lambda r: r.update(indenter={"kind": "point", "depths": [5.0]}, mesh={"m_max": 40},
                            outputs={"wrinkles": True}), ["m_max = 40", "m_max >= 70"]),
    ],
)
def test_bad_input_names_key(edit, words):
    raw = physical(1e3)
    edit(raw)
    with pytest.raises(SceneError) as err:
        parse_scene(raw)
    for word in words:
        assert word in str(err.value)


def test_malformed_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("name = \n[shell\n")
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(path)


def test_missing_file(tmp_path):
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "nope.toml")


def test_dimensionless_form():
    scene = parse_scene({"shell": {"tau": 188.0, "cap_radius": 14.97},
                         "indenter": {"kind": "point", "depths": [0.5, 1.0]}})
    assert scene.shell.physical is None and scene.shell.nu == 0.3
    assert scene.indenter.depths == (0.5, 1.0)
    assert scene.max_depth == 1.0


def test_solver_keys_reach_the_tuning_rules():
    # [solver]'s Newton and step keys map onto femshell.options' dataclasses; the defaults are
    # the dataclasses' (a scene without them runs as before the keys existed)
    from femshell.options import NewtonOptions, StepControl
    from femshell.run import _newton_options, step_control

    default = parse_scene(physical(1e3))
    control, newton = step_control(default), NewtonOptions(**_newton_options(default))
    assert control == StepControl(max_step=1.0, min_step=1e-4, initial_step=0.25)
    assert newton == NewtonOptions(max_iter=40)        # [solver] max_iter's own default
    raw = physical(1e3)
    raw["solver"] = dict(rtol_stagnation=1e-7, fast_iterations=3, slow_iterations=8,
                         step_growth=2.0, step_shrink=0.5, first_attempt_max_iter=25,
                         initial_step=0.1, max_step=0.5)
    scene = parse_scene(raw)
    assert step_control(scene) == StepControl(initial_step=0.1, max_step=0.5,
                                              fast_iterations=3, slow_iterations=8,
                                              growth=2.0, shrink=0.5,
                                              first_attempt_max_iter=25)
    assert _newton_options(scene)["rtol_stagnation"] == 1e-7
    again = parse_scene(tomllib.loads(scene_to_toml(scene)))
    assert again.solver == scene.solver
