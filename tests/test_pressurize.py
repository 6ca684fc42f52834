r"""Pressurizing the clamped cap: Laplace's law in the interior, the edge's radial contraction.

Why the interior is uniform, from the energy: where W is free, minimizing
``½ σ:ε - W`` over a uniform deflection gives ``∂/∂W (½ σ:ε) = tr σ = 1`` (pressure work), and
in-plane equilibrium with no edge nearby makes the stress isotropic: ``σ = ½ I`` (Laplace's law,
``σ = p R / 2``), i.e. the isotropic strain ``ε = (1-ν) σ = (1-ν)/2``.  The clamped edge forbids
the free dilation ``U_r = (1-ν) r / 2`` of a flat-state W = 0; instead, through the edge layer
where W must vanish, the cap's interior is pulled in radially, ``U_r ≈ -c r``, and since only the
strain ``ε_rr = dU_r/dr + W + ½ W'² = -c + W`` is fixed by the pressure, the interior deflection
is ``W = (1-ν)/2 + c``.

The edge's influence decays into the interior like ``I0(√2 r) / I0(√2 a)``: linearizing about the
pressurized state, the Airy function of the stress perturbation obeys ``Δ²φ = ΔW'`` and the
vertical balance ``-½ ΔW' + Δφ = 0`` (bending neglected), so ``ΔW' = 2 W'``.  With cap radius
``a = 5`` that leaves ~1% of non-uniformity at ``r = a/2`` (physics, not discretization); the tests
use ``a = 10``, where it is below 1e-3 at ``r = a/2``.

Measured (Morley, levels 3 / 4 / 5 of init_circle scaled to a = 10; ``max |σ - ½ I|`` over the
vertices with r < a/2; ``c`` fitted by least squares to ``U_r = -c r`` there):

==========  ================================  ======================  ========================
tau         max |σ - ½ I|                     c                       -c + W_mean - (1-ν)/2
==========  ================================  ======================  ========================
20          6.6e-4  4.1e-4  3.7e-4            0.0339 0.0298 0.0291    3e-5  -3e-5  -6e-5
188         6.6e-4  4.1e-4  3.7e-4            0.0338 0.0296 0.0283    3e-5  -3e-5  -6e-5
==========  ================================  ======================  ========================

Argyris (level 3, 256 triangles): ``max |σ - ½ I|`` 3.0e-4 (tau 20), 3.4e-4 (tau 188); c = 0.033,
0.032.  femshell's fast Argyris at tau 188, levels 3 / 4 / 5: ``max |σ - ½ I|`` 3.4e-4, 3.65e-4,
3.65e-4 and c = 0.0319, 0.0301, 0.0291: the deviation converges to ~3.6e-4, the physical edge tail
at r = a/2, which the Morley values approach from above; c converges slowly (the bending edge
layer, width ~ 1/(tau √½), is not resolved by these uniform meshes).
"""

import numpy as np
import pytest
from skfem import MeshTri

from femshell.fem.model import ShellModel
from femshell.solve.path import pressurize

NU = 0.3
CAP_RADIUS = 10.0


def interior_measures(model, x, cap_radius=CAP_RADIUS):
    """Max stress deviation from ½ I, radial contraction c, W spread, on r < cap_radius / 2."""
    p = model.mesh.p
    r = np.linalg.norm(p, axis=0)
    inner = r < cap_radius / 2
    W = model.nodal_deflection(x)[inner]
    sigma = model.nodal_membrane_stress(x)[:, inner]
    U = model.nodal_displacement(x)[:, inner]
    u_r = (U * p[:, inner]).sum(axis=0) / np.maximum(r[inner], 1e-300)
    c = -np.sum(u_r * r[inner]) / np.sum(r[inner] ** 2)
    deviation = np.abs(sigma - np.array([[0.5], [0.5], [0.0]])).max()
    return dict(deviation=deviation, c=c, W=W.mean(), spread=np.ptp(W),
                strain_rr=-c + W.mean())   # ε_rr = dU_r/dr + W (+ ½ W'², ~1e-8 here)


@pytest.mark.parametrize("tau", [20.0, 188.0])
def test_pressurized_interior_morley(tau):
    measures = []
    for level in [3, 4, 5]:
        model = ShellModel(MeshTri.init_circle(level).scaled(CAP_RADIUS), tau=tau, nu=NU)
        state = pressurize(model, model.clamped_edge(), pressure_steps=1)
        measures.append(interior_measures(model, state.state))
        print(f"tau={tau:g} level={level}: {measures[-1]}")
    deviation = [m["deviation"] for m in measures]
    assert np.all(np.diff(deviation) < 0)        # isotropic ½ I, improving under refinement
    assert deviation[-1] < 5e-4
    assert measures[-1]["spread"] < 1e-3          # W uniform to the edge's I0(√2 r) tail
    # the interior strain is Laplace's isotropic (1-ν)/2, however large the edge contraction c
    assert 0.02 < measures[-1]["c"] < 0.04
    assert abs(measures[-1]["strain_rr"] - (1 - NU) / 2) < 2e-4
    assert abs(measures[-1]["W"] - (1 - NU) / 2 - measures[-1]["c"]) < 2e-4


def test_pressurized_interior_argyris():
    model = ShellModel(MeshTri.init_circle(3).scaled(CAP_RADIUS), tau=188.0, nu=NU,
                       element="argyris")
    state = pressurize(model, model.clamped_edge(), pressure_steps=2)
    m = interior_measures(model, state.state)
    print(f"argyris tau=188 level=3: {m}")
    assert m["deviation"] < 5e-4
    assert abs(m["strain_rr"] - (1 - NU) / 2) < 2e-4


def test_pressurize_records_and_load_steps():
    model = ShellModel(MeshTri.init_circle(3).scaled(5.0), tau=188.0, nu=NU)
    constraints = model.clamped_edge()
    state = pressurize(model, constraints, pressure_steps=[0.25, 0.5, 1.0])
    assert [s["load_factor"] for s in state.steps] == [0.25, 0.5, 1.0]
    assert all(s["residual"] <= 1e-9 and s["newton_iterations"] >= 1 for s in state.steps)
    # energy at equilibrium decreases with the load (dPi/dλ = -∫W < 0)
    assert np.all(np.diff([s["energy"] for s in state.steps]) < 0)
    one_step = pressurize(model, constraints, pressure_steps=1)
    np.testing.assert_allclose(one_step.state, state.state, atol=1e-9)
    np.testing.assert_allclose(constraints.expand(state.free), state.state)
    with pytest.raises(ValueError, match="must increase and end at 1.0"):
        pressurize(model, constraints, pressure_steps=[0.5, 0.9])
    with pytest.raises(ValueError, match="pressure_steps=0"):
        pressurize(model, constraints, pressure_steps=0)


def test_pressurized_interior_inplane_p1():
    """The P1 in-plane option (measured level 4: max |σ - ½ I| = 4.8e-4, ε_rr - 0.35 = -6e-5)."""
    model = ShellModel(MeshTri.init_circle(4).scaled(CAP_RADIUS), tau=188.0, nu=NU, inplane="P1")
    m = interior_measures(model, pressurize(model, model.clamped_edge()).state)
    assert m["deviation"] < 6e-4
    assert abs(m["strain_rr"] - (1 - NU) / 2) < 2e-4
