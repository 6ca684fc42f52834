"""The pressurized default cap in 2D against the converged 1D axisymmetric solver.

The clamped edge's nonlinear boundary layer contracts the interior radially (U_r ≈ -c ρ), so the
interior deflection is not the membrane value (1-ν)/2 but (1-ν)/2 + c: with σ = ½ I the interior
strain ε_rr = dU_r/dρ + W = -c + W must equal (1-ν)σ = (1-ν)/2 (EQ:err).  The 1D solver
(femshell.reference.axisym, converged to ~1e-9) gives W(0) = 0.3689286 on the paper's cap (tau = 188.83,
L = 14.965, nu = 0.3), i.e. c = 0.0189.
"""

import numpy as np
import pytest

from femshell.reference.axisym import solve_cap
from femshell.fem.mesh import polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.solve.path import pressurize

TAU, NU = 188.83099019266635, 0.3
CAP = 0.8 / 0.05345224838248488  # L / l_p of the paper's shell at 1 kPa


@pytest.fixture(scope="module")
def reference():
    return solve_cap(TAU, NU, CAP, 0.0)


def pole_deflection(level):
    mesh = polar_mesh(recipe_for(CAP, 24, delta_max=2.0, tau=TAU, level=level))
    model = ShellModel(mesh, TAU, NU)
    constraints = model.clamped_edge()
    x = pressurize(model, constraints, rtol=1e-11).state
    return model.nodal_deflection(x)[0]


def test_pressurized_pole_deflection_converges_to_1d(reference):
    w_ref = reference.W_pressurized_pole
    assert w_ref == pytest.approx(0.3689286, abs=2e-7)  # the 1D solver's converged value
    errors = [abs(pole_deflection(level) - w_ref) for level in (-2, -1)]
    # measured: 6.0e-3, 1.5e-3 (rate 2.0); then 2.2e-4 at level 0
    assert errors[1] < 2.5e-3
    assert errors[1] < errors[0] / 3
    # the contraction c is real: the membrane value alone is off by 0.019
    assert abs((1 - NU) / 2 - w_ref) > 0.018
