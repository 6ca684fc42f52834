"""The fast membrane assembly reproduces the model's skfem forms to round-off."""

import numpy as np
import pytest
import scipy.sparse as sp
from skfem import MeshTri

from femshell.fem.assembly import MembraneAssembler
from femshell.fem.model import Constraints, ShellModel

COMBINATIONS = [("morley", "P2"), ("morley", "P1"), ("argyris", "P2")]


@pytest.fixture(scope="module", params=COMBINATIONS, ids=lambda c: "+".join(c))
def pair(request):
    """Model and assembler on a cap of radius 2 (256 triangles), with a random state."""
    element, inplane = request.param
    model = ShellModel(MeshTri.init_circle(3).scaled(2.0), tau=3.0, nu=0.3, element=element,
                       inplane=inplane, assembly="forms")
    x = 0.3 * np.random.default_rng(7).standard_normal(model.n_dofs)
    return model, MembraneAssembler(model), x


def relative_matrix_error(A, B):
    return abs(A - B).max() / abs(A).max()


def test_residual_matches_model(pair):
    model, fast, x = pair
    expected = model.residual(x, load_factor=0.7)
    assert np.abs(fast.residual(x, 0.7) - expected).max() <= 1e-12 * np.abs(expected).max()


def test_tangent_matches_model(pair):
    model, fast, x = pair
    K = fast.tangent(x)
    assert isinstance(K, sp.csr_matrix) and K.shape == (model.n_dofs,) * 2
    assert relative_matrix_error(model.tangent(x), K) <= 1e-12
    assert abs(K - K.T).max() <= 1e-13 * abs(K).max()
    assert K.has_canonical_format


def test_energy_matches_model(pair):
    model, fast, x = pair
    assert fast.energy(x, 0.7) == pytest.approx(model.energy(x, 0.7), rel=1e-12)
    # its parts (bending, stretching, pressure work): the same in both, Π = b + s - w
    parts, fast_parts = model.energy_parts(x, 0.7), fast.energy_parts(x, 0.7)
    np.testing.assert_allclose(fast_parts, parts, rtol=1e-12)
    assert parts[0] + parts[1] - parts[2] == model.energy(x, 0.7)
    assert parts[2] == pytest.approx(0.7 * model.energy_parts(x, 1.0)[2], rel=1e-14)
    assert min(parts[:2]) > 0


def test_residual_and_tangent_share_state(pair):
    _, fast, x = pair
    r, K = fast.residual_and_tangent(x, 0.4)
    np.testing.assert_array_equal(r, fast.residual(x, 0.4))
    assert abs(K - fast.tangent(x)).max() == 0.0


def test_residual_is_energy_gradient(pair):
    """Central differences of the energy: O(h²) truncation, round-off ~1e-10 relative."""
    _, fast, x = pair
    rng = np.random.default_rng(3)
    r = fast.residual(x, 0.7)
    for _ in range(2):
        d = rng.standard_normal(x.size)
        h = 1e-6
        fd = (fast.energy(x + h * d, 0.7) - fast.energy(x - h * d, 0.7)) / (2 * h)
        assert fd == pytest.approx(r @ d, rel=1e-7)


def test_tangent_is_residual_jacobian(pair):
    _, fast, x = pair
    d = np.random.default_rng(4).standard_normal(x.size)
    h = 1e-6
    fd = (fast.residual(x + h * d) - fast.residual(x - h * d)) / (2 * h)
    Kd = fast.tangent(x) @ d
    assert np.abs(fd - Kd).max() <= 1e-7 * np.abs(Kd).max()


def test_fast_path_equals_general_kernel():
    """The P1 closed forms (constant ∇ΠW) against the per-quadrature-point kernel."""
    model = ShellModel(MeshTri.init_circle(3).scaled(2.0), tau=3.0, element="morley",
                       assembly="forms")
    x = 0.3 * np.random.default_rng(8).standard_normal(model.n_dofs)
    fast, general = MembraneAssembler(model), MembraneAssembler(model, kernel="general")
    assert fast.fast_path and not general.fast_path
    r = fast.residual(x)
    assert np.abs(r - general.residual(x)).max() <= 1e-13 * np.abs(r).max()
    assert relative_matrix_error(fast.tangent(x), general.tangent(x)) <= 1e-13


def test_pattern_is_shared_read_only_and_reduces():
    """Tangents share one read-only pattern; the constraint reduction still works."""
    model = ShellModel(MeshTri.init_circle(2).scaled(2.0), tau=3.0, element="morley",
                       assembly="forms")
    fast = MembraneAssembler(model)
    x = 0.1 * np.random.default_rng(9).standard_normal(model.n_dofs)
    K1, K2 = fast.tangent(x), fast.tangent(2 * x)
    assert np.shares_memory(K1.indices, K2.indices) and not K1.indices.flags.writeable
    assert K1.data is not K2.data
    constraints = model.clamped_edge()
    Kr = constraints.reduce_matrix(K1)
    assert abs(Kr - constraints.reduce_matrix(model.tangent(x))).max() <= 1e-12 * abs(Kr).max()


def test_rejects_unknown_kernel():
    model = ShellModel(MeshTri.init_circle(1), tau=3.0, assembly="forms")
    with pytest.raises(ValueError, match="kernel"):
        MembraneAssembler(model, kernel="numba")


def test_fast_path_follows_the_model_quadrature():
    """Any quadrature order: the precomputed integrals use the model's own points and weights."""
    model = ShellModel(MeshTri.init_circle(2).scaled(2.0), tau=3.0, element="morley", intorder=4,
                       assembly="forms")
    fast = MembraneAssembler(model)
    assert fast.fast_path and fast._dx.shape[0] == model.inplane_basis.X.shape[1]
    x = 0.3 * np.random.default_rng(10).standard_normal(model.n_dofs)
    r = model.residual(x)
    assert np.abs(fast.residual(x) - r).max() <= 1e-12 * np.abs(r).max()
    assert relative_matrix_error(model.tangent(x), fast.tangent(x)) <= 1e-12


@pytest.mark.parametrize("combination", COMBINATIONS[:2] + [("argyris", "P1")],
                         ids=lambda c: "+".join(c))
def test_reduce_matrix_matches_constraints(combination):
    """The gather-based ``Zᵀ K Z`` (selection Z) and the fallback (Argyris' Hessian columns),
    with and without a prescribed indenter dof."""
    element, inplane = combination
    model = ShellModel(MeshTri.init_circle(2).scaled(2.0), tau=3.0, element=element,
                       inplane=inplane, assembly="forms")
    fast = MembraneAssembler(model)
    x = 0.2 * np.random.default_rng(11).standard_normal(model.n_dofs)
    K = fast.tangent(x)
    clamped = model.clamped_edge()
    indented = clamped.with_prescribed(model.vertex_deflection_dofs([0]), -0.1)
    for constraints in (clamped, indented, clamped):
        expected = constraints.reduce_matrix(K)
        R = fast.reduce_matrix(K, constraints)
        assert R.shape == expected.shape
        assert R.has_canonical_format or element == "argyris"   # the fallback is scipy's product
        assert relative_matrix_error(expected, R) <= 1e-14
    assert (fast._reduction[1] is None) == (element == "argyris")


def test_reduce_matrix_unordered_and_scaled_selection():
    """A selection Z with free dofs out of order and non-unit entries."""
    model = ShellModel(MeshTri.init_circle(2).scaled(2.0), tau=3.0, assembly="forms")
    fast = MembraneAssembler(model)
    K = fast.tangent(0.2 * np.random.default_rng(12).standard_normal(model.n_dofs))
    rng = np.random.default_rng(13)
    rows = rng.permutation(model.n_dofs)[: model.n_dofs // 2]
    Z = sp.csc_matrix((rng.uniform(0.5, 2.0, rows.size), (rows, np.arange(rows.size))),
                      shape=(model.n_dofs, rows.size))
    constraints = Constraints(Z, np.zeros(model.n_dofs))
    for c in (constraints, Constraints(Z[:, np.argsort(rows)], np.zeros(model.n_dofs))):
        expected = c.reduce_matrix(K)
        assert relative_matrix_error(expected, fast.reduce_matrix(K, c)) <= 1e-14
