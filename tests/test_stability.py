"""Stability: inertia and lowest eigenpairs of the constrained tangent; wave number of a mode."""

import numpy as np
import pytest
import scipy.sparse as sp

from femshell.fem.mesh import polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.solve.path import pressurize
from femshell.solve.linalg import factorize
from femshell.solve.stability import (check_stability, dominant_wave_number, lowest_eigenpairs,
                                nearest_eigenpair, negative_eigenvalue_count,
                                without_neutral_mode)


def test_eigenpairs_and_inertia_of_a_known_matrix():
    # diag(-2, -2, 1, 3, ...) : a degenerate negative pair, like a cos/sin wrinkling mode
    d = np.concatenate([[-2.0, -2.0], np.arange(1.0, 30.0)])
    K = sp.diags(d).tocsr()
    assert negative_eigenvalue_count(K) == 2
    vals, vecs = lowest_eigenpairs(K, k=3)
    # Jacobi metric D = |diag K|: the generalized eigenvalues of a diagonal K are sign(d)
    assert np.allclose(vals, [-1.0, -1.0, 1.0])
    assert vecs.shape == (d.size, 3)


def test_nearest_eigenpair_by_inverse_iteration_with_its_bound():
    # a random symmetric pencil with a known spectrum: K = Q diag(lam) Q^T scaled by a
    # positive diagonal, so that D = |diag K| is not the identity
    rng = np.random.default_rng(1)
    n = 40
    lam = np.concatenate([[-2e-9, 3e-6, -1e-2], np.linspace(0.1, 4.0, n - 3)])
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    s = np.exp(rng.uniform(-3.0, 3.0, n))
    A = (Q * lam) @ Q.T
    K = sp.csr_matrix(s[:, None] * A * s[None, :])
    d = np.abs(K.diagonal())
    exact = np.linalg.eigvalsh(K.toarray() / np.sqrt(np.outer(d, d)))   # K x = lam D x
    target = exact[np.argmin(np.abs(exact))]
    rho, v, bound = nearest_eigenpair(K, factorize(K))
    assert bound < abs(rho) and abs(rho - target) <= bound          # the bound holds
    assert rho == pytest.approx(target, rel=1e-6)
    assert v @ (d * v) == pytest.approx(1.0)
    # one solve only: the bound is still a true bound (just looser)
    rho1, _, bound1 = nearest_eigenpair(K, factorize(K), iterations=1)
    assert np.min(np.abs(exact - rho1)) <= bound1


def test_without_neutral_mode_projects_only_a_nearly_neutral_mode():
    # unit diagonal: 2x2 blocks [[1, 1 - e], [1 - e, 1]] have eigenvalues e and 2 - e, the
    # e-mode (1, -1) / sqrt(2); the rest of the spectrum is 1
    def matrix(e):
        return sp.block_diag([np.array([[1.0, 1.0 - e], [1.0 - e, 1.0]]),
                              sp.identity(6)]).tocsr()

    class Dense:       # (PARDISO perturbs the 4e-10 pivot of this tiny matrix: singular)
        def __init__(self, K):
            self.A = K.toarray()

        def solve(self, b):
            return np.linalg.solve(self.A, b)

    p = np.arange(1.0, 9.0)
    K = matrix(4e-10)
    q, rho = without_neutral_mode(K, Dense(K), p)
    assert rho == pytest.approx(4e-10, rel=1e-3)
    assert q[0] - q[1] == pytest.approx(0.0, abs=1e-9)        # the (1, -1) part removed
    assert np.allclose(q[2:], p[2:]) and q[0] + q[1] == pytest.approx(p[0] + p[1])
    K = matrix(1e-6)                                           # soft, but not neutral
    q, rho = without_neutral_mode(K, Dense(K), p)
    assert q is None and rho == pytest.approx(1e-6, rel=1e-3)


def test_dominant_wave_number_of_a_ring_pattern():
    mesh = polar_mesh(recipe_for(3.0, 24, delta_max=1.0, tau=20.0, level=-1))
    x, y = mesh.p
    field = np.hypot(x, y) * np.cos(7 * np.arctan2(y, x))
    assert dominant_wave_number(mesh.p, field, np.linspace(0.5, 2.5, 10)) == 7


def test_pressurized_cap_is_stable():
    mesh = polar_mesh(recipe_for(5.0, 16, delta_max=1.0, tau=20.0, level=-2))
    model = ShellModel(mesh, 20.0, 0.3)
    constraints = model.clamped_edge()
    x = pressurize(model, constraints).state
    report = check_stability(model, constraints, x, k=3)
    assert report.stable and report.negative == 0
    assert np.all(report.eigenvalues > 0)
