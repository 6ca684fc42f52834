"""Sparse direct solvers: accuracy, inertia, analysis reuse, backend choice."""

import gc

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from femshell.solve import linalg
from femshell.solve.linalg import (
    BackendUnavailableError,
    FactorizationError,
    SingularMatrixError,
    SparseSolver,
    factorize,
    is_positive_definite,
)

HAVE_PARDISO = "pardiso" in linalg.available_backends()
needs_pardiso = pytest.mark.skipif(not HAVE_PARDISO, reason="pypardiso / MKL not importable")
BACKENDS = [pytest.param("pardiso", marks=needs_pardiso), "superlu"]


@pytest.fixture(autouse=True)
def no_env_override(monkeypatch):
    monkeypatch.delenv(linalg.ENV_VAR, raising=False)


def random_symmetric(n, density, shift, seed):
    """Sparse symmetric matrix with about ``shift``-dependent many negative eigenvalues."""
    M = sp.random(n, n, density=density, random_state=seed)
    return (M + M.T + sp.diags(np.linspace(-shift, 2.0, n))).tocsr()


def laplacian_2d(k):
    """Five-point Dirichlet Laplacian on a k x k grid, shape (k*k, k*k)."""
    T = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(k, k))
    return (sp.kron(T, sp.eye(k)) + sp.kron(sp.eye(k), T)).tocsr()


def periodic_ring(n, shift):
    """Periodic 1D Laplacian minus a shift: cos/sin pairs give double eigenvalues."""
    T = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(n, n)).tolil()
    T[0, n - 1] = T[n - 1, 0] = -1.0
    return (T.tocsr() - shift * sp.eye(n)).tocsr()


def saddle_point(n, m, seed):
    """KKT matrix [[K, C^T], [C, 0]]: zero diagonal block, inertia (n, m, 0)."""
    K = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(n, n))
    C = sp.random(m, n, density=0.05, random_state=seed) + sp.eye(m, n)
    return sp.bmat([[K, C.T], [C, None]]).tocsr()


def fe_shifted_laplacian(nrefs, shift):
    """P2 stiffness minus ``shift`` times mass on the unit disk, boundary clamped."""
    from skfem import Basis, BilinearForm, ElementTriP2, MeshTri
    from skfem.helpers import dot, grad

    basis = Basis(MeshTri.init_circle(nrefs), ElementTriP2())

    @BilinearForm
    def form(u, v, _):
        return dot(grad(u), grad(v)) - shift * u * v

    A = form.assemble(basis)
    interior = basis.complement_dofs(basis.get_dofs())
    return A[interior][:, interior].tocsr()


def eig_inertia(A, tol=1e-9):
    ev = np.linalg.eigvalsh(A.toarray())
    tol = tol * np.abs(ev).max()
    return (int(np.sum(ev > tol)), int(np.sum(ev < -tol)), int(np.sum(np.abs(ev) <= tol)))


def relative_error(x, y):
    return np.linalg.norm(x - y) / np.linalg.norm(y)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "A",
    [random_symmetric(400, 0.02, 3.0, 0), random_symmetric(300, 0.05, 1.0, 1), laplacian_2d(25)],
    ids=["random-400", "random-300", "laplacian-625"],
)
def test_solve_matches_spsolve(A, backend):
    rng = np.random.default_rng(0)
    b = rng.standard_normal((A.shape[0], 3))
    expected = spla.spsolve(A.tocsc(), b)
    F = factorize(A, backend=backend)
    assert F.backend == backend
    assert relative_error(F.solve(b), expected) < 1e-9
    assert relative_error(F.solve(b[:, 0]), expected[:, 0]) < 1e-9
    assert F.solve(b[:, 0]).shape == (A.shape[0],)


@pytest.mark.parametrize("backend", BACKENDS)
def test_inertia_matches_eigvalsh(backend):
    matrices = [
        random_symmetric(120, 0.05, 3.0, seed) for seed in range(4)
    ] + [
        periodic_ring(24, 0.5),  # double negative eigenvalue pairs (wrinkle-like cos/sin)
        periodic_ring(24, 2.5),
        sp.kron(periodic_ring(16, 1.3), sp.eye(3)).tocsr() + 0.01 * sp.eye(48),
        saddle_point(200, 30, 0),
        saddle_point(60, 8, 1),
        fe_shifted_laplacian(2, 30.0),
        laplacian_2d(12) - 1.0 * sp.eye(144),
    ]
    reported = 0
    for A in matrices:
        inertia = factorize(A, backend=backend).inertia
        if backend == "pardiso":
            assert inertia is not None
        if inertia is not None:
            assert inertia == eig_inertia(A)
            reported += 1
    # SuperLU reports it only when it kept every pivot on the diagonal; these do
    assert reported >= (len(matrices) if backend == "pardiso" else 5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_inertia_independent_of_dof_scaling(backend):
    # bending dofs carry tau^-2 ~ 1e-5 next to membrane dofs ~ 1: a congruence D A D keeps the
    # inertia, and SuperLU must not lose it to off-diagonal pivots
    A = fe_shifted_laplacian(2, 30.0)
    D = sp.diags(np.where(np.arange(A.shape[0]) % 3 == 0, 1e-3, 1.0))
    B = (D @ A @ D).tocsr()
    inertia = factorize(B, backend=backend).inertia
    assert inertia == eig_inertia(A) == eig_inertia(B)
    assert inertia[1] == 5  # Dirichlet eigenvalues of the unit disk below 30: 5.78, 14.7 (x2), ...


def test_double_negative_eigenvalue_pair_counted_twice():
    A = periodic_ring(30, 0.1)  # eigenvalues 2 - 2 cos(2 pi k / 30) - 0.1: k = 0 and k = +-1
    assert eig_inertia(A) == (27, 3, 0)
    for backend in linalg.available_backends():
        assert factorize(A, backend=backend).inertia == (27, 3, 0)


@needs_pardiso
def test_analysis_reused_when_only_values_change():
    rng = np.random.default_rng(2)
    A1 = random_symmetric(300, 0.03, 2.0, 3)
    A2 = A1.copy()
    A2.data *= rng.uniform(0.5, 2.0, A2.nnz)
    A2 = (A2 + A2.T).tocsr()
    A2.data[A2.indices == 0] = 0.0  # explicit zeros in row and column 0 keep the pattern
    A2.data[A2.indptr[0] : A2.indptr[1]] = 0.0
    A2.data[A2.indptr[0]] = 1.0  # the (0, 0) entry
    assert np.array_equal(A1.indptr, A2.indptr) and np.array_equal(A1.indices, A2.indices)
    b = rng.standard_normal(300)

    solver = SparseSolver("pardiso")
    x1 = solver.factorize(A1).solve(b)
    F2 = solver.factorize(A2)
    assert solver.analyses == 1
    assert F2.info["analysis_reused"]
    assert relative_error(F2.solve(b), spla.spsolve(A2.tocsc(), b)) < 1e-9
    assert F2.inertia == eig_inertia(A2)
    assert relative_error(x1, spla.spsolve(A1.tocsc(), b)) < 1e-9

    A3 = random_symmetric(300, 0.03, 2.0, 4)  # new pattern: new analysis
    x3 = solver.factorize(A3).solve(b)
    assert solver.analyses == 2
    assert relative_error(x3, spla.spsolve(A3.tocsc(), b)) < 1e-9


@needs_pardiso
@pytest.mark.parametrize("max_factors", [1, 2])
def test_live_factors_do_not_clobber_each_other(max_factors):
    rng = np.random.default_rng(3)
    A1 = random_symmetric(250, 0.03, 2.0, 5)
    A2 = A1.copy()
    A2.data = A2.data + rng.uniform(0.0, 1.0, A2.nnz)
    A2 = (A2 + A2.T).tocsr()
    b = rng.standard_normal(250)

    solver = SparseSolver("pardiso", max_factors=max_factors)
    factors = [solver.factorize(A) for A in (A1, A2, A1, 2.0 * A2)]
    for F, A in zip(factors, (A1, A2, A1, 2.0 * A2)):
        assert relative_error(F.solve(b), spla.spsolve(A.tocsc(), b)) < 1e-9
    # four live factors need ceil(4 / max_factors) analyses
    assert solver.analyses == -(-4 // max_factors)

    G1, G2 = factorize(A1), factorize(A2)  # independent convenience calls
    assert relative_error(G1.solve(b), spla.spsolve(A1.tocsc(), b)) < 1e-9
    assert relative_error(G2.solve(b), spla.spsolve(A2.tocsc(), b)) < 1e-9


@needs_pardiso
def test_newton_loop_reuses_one_analysis_and_frees_slots():
    A = laplacian_2d(20) - 0.3 * sp.eye(400)
    solver = SparseSolver("pardiso")
    F = None
    for k in range(5):
        F = solver.factorize(A * (1.0 + k))  # the previous F is still alive during the call
    assert solver.analyses == 1
    handle = solver._handle
    assert len(handle.free_slots) == 1
    del F
    gc.collect()
    assert len(handle.free_slots) == 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_freed_factor_refuses_to_solve(backend):
    F = factorize(laplacian_2d(10), backend=backend)
    F.free()
    F.free()  # idempotent
    assert F.freed
    with pytest.raises(FactorizationError, match="freed"):
        F.solve(np.ones(100))


@pytest.mark.parametrize("backend", BACKENDS)
def test_singular_matrix_raises(backend):
    # Neumann Laplacian of a ring: constants are in the kernel
    A = periodic_ring(40, 0.0)
    with pytest.raises(SingularMatrixError, match="singular") as error:
        factorize(A, backend=backend)
    assert isinstance(error.value, np.linalg.LinAlgError)


@pytest.mark.parametrize("backend", BACKENDS)
def test_general_matrix_with_symmetric_false(backend):
    rng = np.random.default_rng(4)
    A = (sp.random(200, 200, density=0.03, random_state=6) + 4.0 * sp.eye(200)).tocsr()
    b = rng.standard_normal(200)
    with pytest.raises(ValueError, match="not symmetric.*symmetric=False"):
        factorize(A, backend=backend)
    F = factorize(A, symmetric=False, backend=backend)
    assert F.inertia is None
    assert relative_error(F.solve(b), spla.spsolve(A.tocsc(), b)) < 1e-9


def test_fallback_when_pardiso_unavailable(monkeypatch):
    monkeypatch.setattr(linalg, "_pardiso_importable", lambda: False)
    assert linalg.available_backends() == ("superlu",)
    F = factorize(laplacian_2d(8))
    assert F.backend == "superlu"
    assert F.inertia == (64, 0, 0)
    assert is_positive_definite(laplacian_2d(8))
    with pytest.raises(BackendUnavailableError, match="'pardiso'.*pip install pypardiso"):
        factorize(laplacian_2d(8), backend="pardiso")


def test_environment_variable_overrides_backend(monkeypatch):
    monkeypatch.setenv(linalg.ENV_VAR, "superlu")
    assert factorize(laplacian_2d(8), backend="pardiso").backend == "superlu"
    monkeypatch.setenv(linalg.ENV_VAR, "cholmod")
    with pytest.raises(ValueError, match="'cholmod'.*FEMSHELL_SOLVER.*'superlu'"):
        factorize(laplacian_2d(8))


def test_bad_backend_name_is_a_clear_error():
    with pytest.raises(ValueError, match="Unknown linear solver backend 'umfpack'.*'pardiso'"):
        factorize(laplacian_2d(4), backend="umfpack")
    with pytest.raises(ValueError, match="max_factors"):
        SparseSolver("superlu", max_factors=0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_inputs_are_clear_errors(backend):
    A = laplacian_2d(5)
    with pytest.raises(TypeError, match="scipy.sparse"):
        factorize(A.toarray(), backend=backend)
    with pytest.raises(ValueError, match="square"):
        factorize(A[:10], backend=backend)
    with pytest.raises(ValueError, match=r"shape \(25,\) or \(25, k\)"):
        factorize(A, backend=backend).solve(np.ones(24))


@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_diagonal_entries_missing_from_pattern(backend):
    A = saddle_point(40, 6, 2)
    A.eliminate_zeros()  # the (2, 2) block's diagonal is not stored at all
    b = np.arange(46.0)
    x = factorize(A, backend=backend).solve(b)
    assert relative_error(x, spla.spsolve(A.tocsc(), b)) < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_is_positive_definite(backend):
    L = laplacian_2d(15)
    smallest = 4.0 - 4.0 * np.cos(np.pi / 16)  # smallest Dirichlet eigenvalue, 0.0384...
    assert is_positive_definite(L, backend=backend)
    assert is_positive_definite(L - 0.99 * smallest * sp.eye(225), backend=backend)
    assert not is_positive_definite(L - 1.01 * smallest * sp.eye(225), backend=backend)
    assert not is_positive_definite(periodic_ring(30, 0.0), backend=backend)  # singular
    assert not is_positive_definite(saddle_point(30, 3, 0), backend=backend)
    assert not is_positive_definite(-L, backend=backend)


@needs_pardiso
def test_analysis_reused_for_a_sub_pattern():
    # scipy drops exact zeros from sums and products, so an assembled tangent can lose entries
    rng = np.random.default_rng(5)
    A1 = random_symmetric(200, 0.04, 2.0, 7)
    C = sp.triu(A1, k=1).tocoo()
    keep = rng.random(C.nnz) > 0.3
    C = sp.coo_matrix((C.data[keep], (C.row[keep], C.col[keep])), shape=A1.shape)
    A2 = (C + C.T + sp.diags(A1.diagonal())).tocsr()  # a strict sub-pattern of A1
    A3 = (A1 + sp.diags(np.ones(199), 1) + sp.diags(np.ones(199), -1)).tocsr()  # more entries
    b = rng.standard_normal(200)

    solver = SparseSolver("pardiso")
    for A, analyses in ((A1, 1), (A2, 1), (A3, 2), (A1, 2), (A2, 2)):
        F = solver.factorize(A)
        assert solver.analyses == analyses
        assert relative_error(F.solve(b), spla.spsolve(A.tocsc(), b)) < 1e-9
        assert F.inertia == eig_inertia(A)


@needs_pardiso
def test_is_positive_definite_reuses_a_solvers_analysis():
    L = laplacian_2d(12)
    solver = SparseSolver("pardiso")
    answers = [is_positive_definite(L - s * sp.eye(144), solver=solver) for s in (0.0, 0.05, 1.0)]
    assert answers == [True, True, False]  # smallest eigenvalue 4 - 4 cos(pi / 13) = 0.116
    assert solver.analyses == 1


@needs_pardiso
def test_pardiso_memory_released_with_the_last_factor():
    import weakref

    solver = SparseSolver("pardiso")
    A, b = laplacian_2d(10), np.ones(100)
    F = solver.factorize(A)
    handle = weakref.ref(solver._handle)
    del solver
    gc.collect()
    assert handle() is not None  # the live factor keeps its analysis
    assert relative_error(F.solve(b), spla.spsolve(A.tocsc(), b)) < 1e-9
    del F
    gc.collect()
    assert handle() is None  # phase -1 ran in the handle's __del__


def test_backward_error_tells_an_accurate_solve_from_a_perturbed_one():
    A = random_symmetric(200, 0.03, 2.0, 8).tocsc()
    perturbed = (A + 1e-4 * sp.random(200, 200, density=0.05, random_state=9)).tocsc()
    assert linalg._backward_error(lambda r: spla.spsolve(A, r), A) < 1e-14
    assert linalg._backward_error(lambda r: spla.spsolve(perturbed, r), A) > 1e-7


def test_superlu_falls_back_to_partial_pivoting_when_unstable(monkeypatch):
    A = random_symmetric(300, 0.03, 2.0, 10)
    b = np.random.default_rng(7).standard_normal(300)
    F = factorize(A, backend="superlu")
    assert F.info["pivoting"] == "symmetric"
    monkeypatch.setattr(linalg, "BACKWARD_ERROR", -1.0)  # every symmetric-mode factor "unstable"
    F = factorize(A, backend="superlu")
    assert F.info["pivoting"] == "partial" and F.inertia is None
    assert relative_error(F.solve(b), spla.spsolve(A.tocsc(), b)) < 1e-9



def pardiso_input(F):
    """The upper triangle a PARDISO factor was handed, as CSR (its handle's pattern)."""
    F = getattr(F, "factor", F)                       # an EquilibratedFactor's own factor
    h = F._handle
    return sp.csr_matrix((F._data, h.indices, h.indptr), shape=F.shape)


def straightforward_upper(A, shift=0.0):
    """``triu(S ((A + A^T) / 2) S + shift I)``, ``S = |diag A|^-1/2`` (1 where 0), by scipy."""
    d = np.abs(A.diagonal())
    S = sp.diags(1.0 / np.sqrt(np.where(d == 0.0, 1.0, d)))
    B = S @ (0.5 * (A + A.T)) @ S + shift * sp.eye(A.shape[0])
    return sp.triu(B).tocsr()


def lopsided(A, seed):
    """``A`` plus entries stored on one side of the diagonal only, tiny enough to keep it
    symmetric to 1e-10 (a mirror missing: scipy dropped an exact zero on the other side)."""
    rng = np.random.default_rng(seed)
    n = A.shape[0]
    i, j = rng.integers(0, n, 20), rng.integers(0, n, 20)
    keep = i != j
    extra = sp.csr_matrix((1e-14 * rng.uniform(1, 2, keep.sum()), (i[keep], j[keep])), (n, n))
    return (A + extra).tocsr()


@needs_pardiso
@pytest.mark.parametrize("shift", [0.0, 0.3])
def test_fused_gather_is_the_straightforward_scaled_upper_triangle(shift):
    # the solver scales the pairs (A_ij, A_ji) as it gathers them; the result must be what
    # scipy gives for triu(S ((A + A^T) / 2) S) (+ shift I, Newton's shifted step)
    saddle = saddle_point(40, 6, 2)
    saddle.eliminate_zeros()                          # diagonal entries missing from A
    cases = [random_symmetric(300, 0.03, 2.0, 11), lopsided(random_symmetric(300, 0.03, 2.0, 12),
             13), saddle, fe_shifted_laplacian(2, 30.0)]
    for A in cases:
        for _ in range(2):                            # the pattern built, then reused
            F, s = SparseSolver("pardiso").factorize_equilibrated(A, shift=shift)
            U, ref = pardiso_input(F), straightforward_upper(A, shift)
            assert abs(U - ref).max() <= 1e-15 * abs(ref).max()
            assert F.inertia == eig_inertia((sp.diags(s) @ A @ sp.diags(s)
                                             + shift * sp.eye(A.shape[0])).tocsr())
        G = factorize(A)
        assert abs(pardiso_input(G) - straightforward_upper(A)).max() <= 1e-15 * abs(
            straightforward_upper(A)).max()
        B, s = linalg.equilibrated(A)                 # formed: on A's pattern, own arrays
        assert abs(B - sp.diags(s) @ A @ sp.diags(s)).max() <= 1e-15 * abs(B).max()
        assert B.indices is not A.indices and np.array_equal(B.indices, A.indices)


@pytest.mark.parametrize("backend", BACKENDS)
def test_nonsymmetric_values_on_a_cached_pattern_are_rejected(backend):
    # the symmetry check runs on every matrix, not once per pattern
    A = random_symmetric(200, 0.04, 2.0, 14)
    skew = sp.triu(A, k=1) * 1e-6
    B = (A + skew - skew.T).tocsr()                   # A's pattern, asymmetric by ~1e-6
    assert np.array_equal(A.indices, B.indices)
    assert np.allclose(B.diagonal(), A.diagonal())
    solver = SparseSolver(backend)
    solver.factorize(A)
    solver.factorize_equilibrated(A, shift=0.1)
    for call in (factorize, solver.factorize, solver.factorize_equilibrated):
        with pytest.raises(ValueError, match="not symmetric.*symmetric=False"):
            call(B)
    tiny = (A + 1e-3 * (skew - skew.T) * 1e-8).tocsr()   # asymmetric at 1e-17: rounding
    assert factorize(tiny, backend=backend).inertia == factorize(A, backend=backend).inertia
    F = factorize(B, symmetric=False, backend=backend)
    x = F.solve(np.ones(200))
    assert relative_error(B @ x, np.ones(200)) < 1e-9
