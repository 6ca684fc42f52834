"""The FvK model: derivatives, constraints, the flat-state identity, post-processing."""

import numpy as np
import pytest
import scipy.sparse as sp
from skfem import MeshTri

from femshell.fem.model import (Constraints, EquilibriumProblem, ShellModel, membrane_strain,
                            membrane_stress)
from femshell.solve.newton import newton
from femshell.solve.path import pressurize


@pytest.fixture(scope="module", params=["morley", "argyris"])
def small_model(request):
    """Cap of radius 2 on 64 triangles (skfem's Argyris is slow to build: keep it small)."""
    return ShellModel(MeshTri.init_circle(2).scaled(2.0), tau=3.0, nu=0.3,
                      element=request.param)


def random_admissible_state(model, scale=0.1, seed=0):
    constraints = model.clamped_edge()
    rng = np.random.default_rng(seed)
    return constraints.expand(scale * rng.standard_normal(constraints.n_free)), rng


def test_laplace_law_flat_state():
    """Uniform W0 = (1-nu)/2 with U = 0 is isotropic strain (1-nu)/2, stress 1/2 (Laplace's law
    sigma = p R / 2, the exact pressurized flat state), to round-off."""
    nu = 0.3
    w0 = np.full((4, 3), (1 - nu) / 2)
    sigma = membrane_stress(membrane_strain(np.zeros((2, 2, 4, 3)), np.zeros((2, 4, 3)), w0), nu)
    np.testing.assert_allclose(sigma[0, 0], 0.5, rtol=1e-14)
    np.testing.assert_allclose(sigma[1, 1], 0.5, rtol=1e-14)
    np.testing.assert_allclose(sigma[0, 1], 0.0, atol=1e-15)


def test_residual_is_energy_gradient(small_model):
    """Central differences of the energy along random directions; O(h²) truncation with h = 1e-6
    leaves ~1e-9 relative (round-off of energies O(10))."""
    model = small_model
    x, rng = random_admissible_state(model)
    r = model.residual(x, load_factor=0.7)
    for _ in range(3):
        d = rng.standard_normal(model.n_dofs)
        h = 1e-6
        fd = (model.energy(x + h * d, 0.7) - model.energy(x - h * d, 0.7)) / (2 * h)
        assert abs(fd - r @ d) <= 1e-7 * abs(r @ d)


def test_tangent_is_residual_jacobian(small_model):
    """Central differences of the residual: exact up to O(h²) for a quartic energy."""
    model = small_model
    x, rng = random_admissible_state(model)
    K = model.tangent(x)
    assert sp.isspmatrix_csr(K) or isinstance(K, sp.csr_array)
    assert abs(K - K.T).max() <= 1e-12 * abs(K).max()
    d = rng.standard_normal(model.n_dofs)
    h = 1e-6
    fd = (model.residual(x + h * d) - model.residual(x - h * d)) / (2 * h)
    assert np.linalg.norm(fd - K @ d) <= 1e-6 * np.linalg.norm(K @ d)


def test_energy_is_invariant_under_rigid_rotation_of_inplane_field():
    """Sanity of the strain: an in-plane infinitesimal rotation U = omega (-y, x) has no strain,
    so adding it to the flat W = 0 state costs no stretching energy (exact for P2)."""
    model = ShellModel(MeshTri.init_circle(2), tau=1.0)
    x = np.zeros(model.n_dofs)
    xy = model.inplane_basis.doflocs
    u = np.zeros(model.n_inplane)
    u[model.inplane_basis.nodal_dofs[0]] = -xy[1, model.inplane_basis.nodal_dofs[0]]
    u[model.inplane_basis.nodal_dofs[1]] = xy[0, model.inplane_basis.nodal_dofs[1]]
    u[model.inplane_basis.facet_dofs[0]] = -xy[1, model.inplane_basis.facet_dofs[0]]
    u[model.inplane_basis.facet_dofs[1]] = xy[0, model.inplane_basis.facet_dofs[1]]
    x[model.inplane_dofs] = 1e-3 * u
    assert abs(model.energy(x)) < 1e-20


def test_clamped_edge_morley():
    model = ShellModel(MeshTri.init_circle(2), tau=1.0, element="morley")
    C = model.clamped_edge()
    x, _ = random_admissible_state(model)
    facets = model.mesh.boundary_facets()
    nodes = model.mesh.boundary_nodes()
    U, W = model.split(x)
    assert not U[model.inplane_basis.get_dofs(facets).all()].any()
    assert not W[model.deflection_basis.nodal_dofs[0, nodes]].any()
    assert not W[model.deflection_basis.facet_dofs[0, facets]].any()
    # everything else is free: one column per remaining dof
    n_fixed = (model.inplane_basis.get_dofs(facets).all().size + nodes.size + facets.size)
    assert C.n_free == model.n_dofs - n_fixed
    np.testing.assert_allclose(C.expand(C.restrict(x)), x)


def test_clamped_edge_argyris_hessian_is_normal_normal():
    """At boundary vertices the Hessian dofs are W_nn n⊗n, n = x/|x|: W_tt = W_nt = 0."""
    model = ShellModel(MeshTri.init_circle(1), tau=1.0, element="argyris")
    x, _ = random_admissible_state(model)
    W = model.split(x)[1]
    nodes = model.mesh.boundary_nodes()
    dofs = model.deflection_basis.nodal_dofs
    assert not W[dofs[0:3, nodes]].any()
    assert not W[model.deflection_basis.facet_dofs[0, model.mesh.boundary_facets()]].any()
    wxx, wxy, wyy = W[dofs[3:6, nodes]]
    n = model.mesh.p[:, nodes] / np.linalg.norm(model.mesh.p[:, nodes], axis=0)
    t = np.array([-n[1], n[0]])
    w_tt = t[0] ** 2 * wxx + 2 * t[0] * t[1] * wxy + t[1] ** 2 * wyy
    w_nt = n[0] * t[0] * wxx + (n[0] * t[1] + n[1] * t[0]) * wxy + n[1] * t[1] * wyy
    w_nn = n[0] ** 2 * wxx + 2 * n[0] * n[1] * wxy + n[1] ** 2 * wyy
    np.testing.assert_allclose(w_tt, 0.0, atol=1e-14)
    np.testing.assert_allclose(w_nt, 0.0, atol=1e-14)
    assert np.abs(w_nn).min() > 0


def test_with_prescribed_and_errors():
    model = ShellModel(MeshTri.init_circle(2), tau=1.0)
    C = model.clamped_edge()
    pole = model.vertex_deflection_dofs([np.argmin(np.linalg.norm(model.mesh.p, axis=0))])
    Cp = C.with_prescribed(pole, -0.25)
    assert Cp.n_free == C.n_free - 1
    x = Cp.expand(np.ones(Cp.n_free))
    assert x[pole[0]] == -0.25
    with pytest.raises(ValueError, match="already constrained"):
        Cp.with_prescribed(pole, 0.0)
    moved = Cp.with_values(pole, -0.5)
    assert moved.n_free == Cp.n_free and moved.expand(np.ones(Cp.n_free))[pole[0]] == -0.5
    with pytest.raises(ValueError, match="are free"):
        C.with_values(pole, 0.0)
    with pytest.raises(ValueError, match="x_D has shape"):
        Constraints(C.Z, np.zeros(3))
    with pytest.raises(ValueError, match="element='dkt'"):
        ShellModel(model.mesh, tau=1.0, element="dkt")
    with pytest.raises(ValueError, match="tau="):
        ShellModel(model.mesh, tau=-1.0)
    with pytest.raises(ValueError, match="state has shape"):
        model.energy(np.zeros(5))


def test_argyris_hessian_constraint_cannot_be_prescribed():
    model = ShellModel(MeshTri.init_circle(1), tau=1.0, element="argyris")
    C = model.clamped_edge()
    node = model.mesh.boundary_nodes()[0]
    with pytest.raises(ValueError, match="shares its free direction"):
        C.with_prescribed(model.n_inplane + model.deflection_basis.nodal_dofs[3, node], 1.0)


def test_injected_fast_argyris_matches_skfem():
    """femshell's reference-mapped Argyris (same dof layout) gives the same residual and tangent."""
    argyris = pytest.importorskip("femshell.fem.argyris")
    mesh = MeshTri.init_circle(1)
    a = ShellModel(mesh, tau=2.0, element="argyris")
    b = ShellModel(mesh, tau=2.0, element=argyris.ElementTriArgyrisAffine())
    x, _ = random_admissible_state(a)
    np.testing.assert_allclose(b.residual(x), a.residual(x), rtol=1e-8, atol=1e-9)
    assert abs(b.tangent(x) - a.tangent(x)).max() <= 1e-8 * abs(a.tangent(x)).max()


def test_element_without_plate_layout_is_rejected():
    from skfem import ElementTriP2
    with pytest.raises(ValueError, match="expected the Morley layout"):
        ShellModel(MeshTri.init_circle(1), tau=1.0, element=ElementTriP2())


def test_injected_element_matches_builtin():
    """An Element instance with the Argyris layout (here skfem's own) is accepted as is.

    The built-in "argyris" is femshell's affine Argyris; skfem's global-Vandermonde basis agrees
    with it to ~1e-11 (its own round-off, tests/test_argyris.py), hence rtol 1e-9."""
    from skfem import ElementTriArgyris
    mesh = MeshTri.init_circle(1)
    a = ShellModel(mesh, tau=2.0, element="argyris")
    b = ShellModel(mesh, tau=2.0, element=ElementTriArgyris())
    x, _ = random_admissible_state(a)
    assert b.element_name == "argyris"
    np.testing.assert_allclose(a.residual(x), b.residual(x), rtol=1e-9, atol=1e-12)


def test_reaction_force_is_energy_derivative():
    """F = dPi/d(delta) = -s·R at equilibrium (envelope theorem): compare with central
    differences of the equilibrium energy of a pole indentation delta of the pressurized cap."""
    mesh = MeshTri.init_circle(3).scaled(3.0)
    model = ShellModel(mesh, tau=20.0)
    C = model.clamped_edge()
    state = pressurize(model, C, pressure_steps=1)
    pole = model.vertex_deflection_dofs([np.argmin(np.linalg.norm(mesh.p, axis=0))])
    s = np.zeros(model.n_dofs)
    s[pole] = 1.0
    w_pole = state.state[pole]

    def equilibrium(delta):
        Cd = C.with_prescribed(pole, w_pole - delta)
        problem = EquilibriumProblem(model, Cd)
        res = newton(problem, Cd.restrict(state.state))
        return problem.state(res.state), res.energy

    delta, h = 0.3, 1e-3
    x, _ = equilibrium(delta)
    force = model.reaction_force(x, s)
    fd = (equilibrium(delta + h)[1] - equilibrium(delta - h)[1]) / (2 * h)
    assert force > 0  # the indenter pushes into the cap
    assert abs(force - fd) < 1e-5 * abs(force)


def test_nodal_fields_and_probe_agree():
    mesh = MeshTri.init_circle(3).scaled(2.0)
    model = ShellModel(mesh, tau=10.0)
    x = pressurize(model, model.clamped_edge(), pressure_steps=1).state
    W = model.nodal_deflection(x)
    U = model.nodal_displacement(x)
    S = model.nodal_membrane_stress(x)
    H = model.nodal_hessian(x)
    assert W.shape == (mesh.nvertices,) and U.shape == (2, mesh.nvertices)
    assert S.shape == H.shape == (3, mesh.nvertices)
    pts = mesh.p[:, :7] * 0.999
    probe = model.probe(x, mesh.p[:, :7])
    np.testing.assert_allclose(probe["W"], W[:7], atol=1e-12)
    np.testing.assert_allclose(probe["U"], U[:, :7], atol=1e-12)
    np.testing.assert_allclose(probe["stress"], S[:, :7], atol=1e-12)
    assert model.probe(x, pts)["hessian"].shape == (3, 7)
    with pytest.raises(ValueError, match="points has shape"):
        model.probe(x, np.zeros(3))
