"""Dynamic relaxation (``[solver] path = "dynamic"``): the lumped mass, the damped relaxation
against Newton, the ramped run's steps.csv and its polished equilibria, and the options' errors.

All on the coarse tiny cap (tau = 20, radius 5, 592 triangles), far below its onset."""

import csv
import json
import logging

import numpy as np
import pytest

from femshell.fem.model import EquilibriumProblem, ShellModel
from femshell.io.scene import SceneError, parse_scene
from femshell.options import DynamicOptions, OptionsError
from femshell.solve.dynamic import (STEP_COLUMNS, TimeStepper, dynamic_indent, kinetic_energy,
                                    lumped_mass, strain_energy)
from femshell.solve.newton import newton
from femshell.solve.path import indent, indenter_dofs

from conftest import TINY_CAP, TINY_TAU


def mesh_area(mesh):
    a, b = (mesh.p[:, mesh.t[i]] - mesh.p[:, mesh.t[0]] for i in (1, 2))
    return 0.5 * np.abs(a[0] * b[1] - a[1] * b[0]).sum()


@pytest.mark.parametrize("element", ["morley", "argyris"])
def test_lumped_mass_carries_the_areal_mass_on_the_value_dofs(tiny, element):
    # value dofs: vertex areas, so they sum to density x mesh area (round-off, 1e-12);
    # each in-plane component likewise (HRZ); derivative dofs positive and O(h^2) smaller
    model = ShellModel(tiny[0].mesh, TINY_TAU, 0.3, element=element)
    density = 2.5
    m = lumped_mass(model, density)
    area = mesh_area(model.mesh)
    m_u, m_w = m[model.inplane_dofs], m[model.deflection_dofs]
    values = np.zeros(model.n_deflection, dtype=bool)
    values[model.deflection_basis.nodal_dofs[0]] = True
    assert m_w[values].sum() == pytest.approx(density * area, rel=1e-12)
    for component in model.inplane_basis.split_indices():
        assert m_u[component].sum() == pytest.approx(density * area, rel=1e-12)
    assert np.all(m > 0)


def test_lumped_mass_of_derivative_dofs_scales_as_h_squared(tiny):
    # Morley's edge normal-derivative basis functions scale as h: on the mesh shrunk by 2 their
    # HRZ masses fall by 2^4 (area x h^2), the vertex values' by 2^2 (area): exact, 1e-10
    from skfem import MeshTri

    mesh = tiny[0].mesh
    m = [lumped_mass(ShellModel(MeshTri(mesh.p / k, mesh.t), TINY_TAU, 0.3))
         for k in (1.0, 2.0)]
    model = tiny[0]
    values = model.n_inplane + model.deflection_basis.nodal_dofs[0]
    normals = model.n_inplane + model.deflection_basis.facet_dofs[0]
    assert m[1][values] == pytest.approx(m[0][values] / 4, rel=1e-10)
    assert m[1][normals] == pytest.approx(m[0][normals] / 16, rel=1e-10)


def test_damped_relaxation_at_fixed_depth_reaches_the_newton_equilibrium(tiny):
    # backward Euler with alpha = 2 held at delta = 0.5 from the pressurized state: once the
    # out-of-balance residual is below 1e-10 the state is the Newton equilibrium to ~ the
    # inverse tangent times that (|K^-1| ~ 1e2 here): 1e-6 on the state, 1e-12 on the energy
    model, constraints, x_p = tiny
    dofs, s = indenter_dofs(model)
    prescribed = constraints.with_prescribed(dofs, x_p[dofs])
    stepper = TimeStepper(model, prescribed, dofs, s, x_p[dofs], lumped_mass(model),
                          DynamicOptions(dt=1.0, dt_max=1.0))
    cons = stepper.constraints(0.5)
    y, v = cons.restrict(x_p), np.zeros(cons.n_free)
    for steps in range(1, 401):
        y, v, _, _ = stepper.step(y, v, 0.5, 1.0)
        out_of_balance = np.linalg.norm(cons.reduce_vector(stepper.full_residual))
        if out_of_balance / stepper.residual_scale < 1e-10:
            break
    assert out_of_balance / stepper.residual_scale < 1e-10
    assert kinetic_energy(v, stepper.mass) < 1e-12 * strain_energy(model, cons.expand(y))
    equilibrium = newton(EquilibriumProblem(model, cons), y, rtol=1e-12)
    assert np.abs(cons.expand(y) - cons.expand(equilibrium.state)).max() < 1e-6
    assert model.energy(cons.expand(y)) == pytest.approx(equilibrium.energy, rel=1e-12)
    # the factorization is reused across steps (M/dt^2 dominates): far fewer than the steps
    assert stepper.factorizations < steps / 4


def test_ramped_path_saves_polished_equilibria(tiny):
    # the saved states are the quasi-static path's equilibria (the same equilibrium, both
    # polished to rtol = 1e-10: the force agrees to 1e-6); the seeded noise decays below onset
    model, constraints, x_p = tiny
    rtol = 1e-10
    quasi = indent(model, constraints, x_p, [0.3, 0.5], rtol=rtol)
    rows = []
    result = dynamic_indent(model, constraints, x_p, [0.3, 0.5],
                            options=DynamicOptions(ramp_rate=0.05, noise=1e-6, seed=3),
                            on_step=lambda r, x: rows.append(r), rtol=rtol)
    assert [r["delta"] for r, _ in result.saved] == [0.3, 0.5]
    for (record, x), (q_record, q_x) in zip(result.saved, quasi):
        assert record["residual"] <= rtol and record["negative_eigenvalues"] == 0
        assert record["relaxed_negative_eigenvalues"] == 0
        assert record["force"] == pytest.approx(q_record["force"], rel=1e-6)
        assert np.abs(x - q_x).max() < 1e-6
    ramp = [r for r in rows if r["stage"] == "dynamic" and r["phase"] == "ramp"]
    assert len(ramp) == pytest.approx(0.5 / 0.05 / 0.25, abs=1)     # dt = 0.25 throughout
    assert sum(r["newton_iterations"] for r in rows if r["stage"] == "dynamic") > len(ramp)
    assert 0 < result.max_ke_se < 0.1 and result.ke_se_warnings == 0
    assert result.factorizations < result.steps / 5                # reused across steps


def test_fast_ramp_warns(tiny, caplog):
    model, constraints, x_p = tiny
    with caplog.at_level(logging.WARNING, logger="femshell.solve.dynamic"):
        result = dynamic_indent(model, constraints, x_p, [0.1],
                                options=DynamicOptions(ramp_rate=0.2, ke_se_warn=1e-6))
    assert result.ke_se_warnings > 0 and result.max_ke_se > 1e-6
    assert "KE/SE" in caplog.text and "not quasi-static" in caplog.text


SCENE = dict(name="tiny-dynamic", shell=dict(tau=TINY_TAU, nu=0.3, cap_radius=TINY_CAP),
             indenter=dict(kind="point", depths=[0.3, 0.5]), mesh=dict(m_max=16, level=-2),
             solver=dict(tol=1e-10))


def _saved_rows(out):
    with open(out / "steps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return rows, [r for r in rows if r["stage"] == "indent" and r["saved"] == "True"]


def test_dynamic_scene_writes_energies_and_matches_quasi_static(tmp_path, monkeypatch):
    from femshell.run import run_scene

    monkeypatch.setenv("FEMSHELL_MESH_CACHE", str(tmp_path / "mesh-cache"))
    run_scene(parse_scene(SCENE), tmp_path / "qs")
    scene = parse_scene(dict(SCENE, solver=dict(tol=1e-10, path="dynamic"),
                             dynamic=dict(ramp_rate=0.05, noise=1e-6, start_depth=0.2,
                                          relax_tol=1e-6, record_every=4)))
    summary = run_scene(scene, tmp_path / "dyn")
    rows, saved = _saved_rows(tmp_path / "dyn")
    qs_rows, qs_saved = _saved_rows(tmp_path / "qs")
    assert not set(STEP_COLUMNS) & set(qs_rows[0])             # the default path: unchanged
    assert set(STEP_COLUMNS) <= set(rows[0])
    dynamic = [r for r in rows if r["stage"] == "dynamic"]
    assert dynamic and all(float(r["kinetic_energy"]) >= 0 and float(r["strain_energy"]) > 0
                           for r in dynamic)
    assert float(dynamic[0]["delta"]) > 0.2                   # the ramp starts at start_depth
    assert [float(r["delta"]) for r in saved] == [0.3, 0.5]
    for r, q in zip(saved, qs_saved):
        assert float(r["residual"]) <= 1e-10 and r["negative_eigenvalues"] == "0"
        assert float(r["force"]) == pytest.approx(float(q["force"]), rel=1e-6)
        assert float(r["strain_energy"]) > 0 and r["kinetic_energy"] != ""
    assert summary["status"] == "complete" and summary["dynamic"]["max_ke_se"] < 0.1
    on_disk = json.loads((tmp_path / "dyn" / "summary.json").read_text())
    # a row every 4 time steps, and the last of each ramp and hold
    assert on_disk["dynamic"]["steps"] / 4 <= len(dynamic) <= on_disk["dynamic"]["steps"] / 4 + 4
    assert dynamic[-1]["phase"] == "hold" and float(dynamic[-1]["delta"]) == 0.5


@pytest.mark.parametrize("field, value, named", [
    ("dt", -1.0, "DynamicOptions.dt"), ("dt_max", 0.1, "DynamicOptions.dt_max"),
    ("alpha", -2.0, "DynamicOptions.alpha"), ("shrink", 1.0, "DynamicOptions.shrink"),
    ("seed", -1, "DynamicOptions.seed"), ("refactor_ratio", 0.0, "DynamicOptions.refactor_ratio"),
    ("record_every", 0, "DynamicOptions.record_every"),
])
def test_bad_dynamic_options_name_the_field(field, value, named):
    with pytest.raises(OptionsError, match=named):
        DynamicOptions(**{field: value})


@pytest.mark.parametrize("change, named", [
    (dict(dynamic=dict(dt=0.0)), "[dynamic] dt"),
    (dict(dynamic=dict(dt=0.5)), "dt_max"),
    (dict(solver=dict(path="implicit")), "[solver] path"),
    (dict(solver=dict(path="dynamic"), dynamic=dict(start_depth=0.3)), "start_depth"),
    (dict(solver=dict(path="dynamic"), wrinkling=dict(follow=True)), "follow"),
])
def test_bad_dynamic_scene_keys_name_the_key(change, named):
    with pytest.raises(SceneError) as err:
        parse_scene(dict(SCENE, **change))
    assert named in str(err.value)


def test_critical_damping_is_twice_the_slowest_frequency(tiny):
    # alpha_c = 2 omega_1 with omega_1^2 the lowest eigenvalue of K phi = omega^2 M phi: checked
    # against scipy's own shift-invert (SuperLU) on the same reduced pencil (1e-6, Lanczos' tol)
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from femshell.solve.dynamic import critical_damping

    model, constraints, x_p = tiny
    K = model.reduce_tangent(model.tangent(x_p), constraints)
    mass = np.asarray(constraints.Z.multiply(constraints.Z).T @ lumped_mass(model)).ravel()
    lowest = spla.eigsh(K.tocsc(), k=1, M=sp.diags(mass).tocsc(), sigma=0.0, which="LM",
                        return_eigenvectors=False)[0]
    assert critical_damping(K, mass) == pytest.approx(2 * np.sqrt(lowest), rel=1e-6)
