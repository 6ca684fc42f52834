"""Indentation: the reaction force is dΠ/dδ, and the path lands on the requested depths."""

import numpy as np
import pytest

from femshell.fem.mesh import polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.solve.path import indent, indenter_dofs, pressurize

TAU, CAP = 20.0, 5.0


def pressurized(kind, element="morley"):
    punch = 0.2 if kind == "flat" else None
    mesh = polar_mesh(recipe_for(CAP, 16, delta_max=1.0, tau=TAU, level=-2, punch_radius=punch))
    model = ShellModel(mesh, TAU, 0.3, element=element)
    constraints = model.clamped_edge()
    return model, constraints, pressurize(model, constraints, rtol=1e-12).state, punch


@pytest.mark.parametrize("kind", ["point", "flat"])
def test_force_is_energy_derivative(kind):
    # F = -s.R(x) at the prescribed dofs must equal dΠ/dδ of the equilibrium energy (envelope
    # theorem); central difference with h = 1e-3 has truncation error O(h^2 F''') ~ 1e-7.
    model, constraints, x_p, punch = pressurized(kind)
    h = 1e-3
    saved = indent(model, constraints, x_p, [1 - h, 1.0, 1 + h], kind=kind, punch_radius=punch,
                   rtol=1e-12, initial_step=0.5)
    energy = [record["energy"] for record, _ in saved]
    force = saved[1][0]["force"]
    assert force > 0
    assert force == pytest.approx((energy[2] - energy[0]) / (2 * h), rel=1e-6)


def test_depths_landed_exactly_and_records_complete():
    model, constraints, x_p, _ = pressurized("point")
    seen = []
    saved = indent(model, constraints, x_p, [0.3, 1.0], initial_step=0.25,
                   on_step=lambda record, x: seen.append(record))
    assert [r["delta"] for r, _ in saved] == [0.3, 1.0]
    assert all(r["saved"] == (r["delta"] in (0.3, 1.0)) for r in seen)
    deltas = [r["delta"] for r in seen]
    assert deltas == sorted(deltas) and len(deltas) >= 3
    # the pole sits exactly delta below its pressurized position
    dofs, s = indenter_dofs(model)
    x = saved[-1][1]
    assert x[dofs] == pytest.approx(x_p[dofs] - 1.0, abs=1e-14)
    assert set(seen[0]) >= {"stage", "delta", "force", "energy", "newton_iterations", "residual",
                            "wall_s", "next_step", "stop_reason"}
    # the Newton rule that ended each step: these small steps all converge to rtol
    assert {r["stop_reason"] for r in seen} == {"converged"}


def test_flat_punch_keeps_pressurized_shape():
    model, constraints, x_p, punch = pressurized("flat")
    dofs, s = indenter_dofs(model, "flat", punch)
    x = indent(model, constraints, x_p, [0.5], kind="flat", punch_radius=punch)[-1][1]
    inside = np.linalg.norm(model.mesh.p, axis=0) <= punch * (1 + 1e-9)
    W, Wp = model.nodal_deflection(x), model.nodal_deflection(x_p)
    assert inside.sum() > 1
    assert W[inside] == pytest.approx(Wp[inside] - 0.5, abs=1e-14)
    assert np.all(x[dofs] == x_p[dofs] - 0.5 * s[dofs])


def test_bad_indenter():
    model, constraints, x_p, _ = pressurized("point")
    with pytest.raises(ValueError, match="cone"):
        indenter_dofs(model, "cone")
    with pytest.raises(ValueError, match="increasing"):
        indent(model, constraints, x_p, [1.0, 0.5])
