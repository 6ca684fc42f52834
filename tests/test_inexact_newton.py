"""Inexact Newton on reused factors (``NewtonOptions.linear = "inexact"``): the same equilibria
as the direct solve with fewer factorizations; the options validated; the fallback to a shifted
refactorization where the tangent is indefinite."""

import dataclasses
import logging
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

from femshell.io.scene import SceneError, load_scene, packaged_scenes, parse_scene
from femshell.options import NewtonOptions, OptionsError
from femshell.solve.krylov import (
    forcing_term,
    krylov_count,
    preconditioned_cg,
    release_preconditioners,
)
from femshell.solve.linalg import factorization_count
from femshell.solve.newton import newton


@pytest.fixture(scope="module")
def small_cap():
    """The default scene's cap (tau = 188.8, the 5 mm flat punch) on a coarse mesh: level -2,
    m_max 40 (2768 triangles, 16.5k free dofs)."""
    from femshell.run import build_model

    scene = load_scene(packaged_scenes()["default"])
    scene = dataclasses.replace(scene, mesh=dataclasses.replace(scene.mesh, level=-2, m_max=40))
    _, model, constraints, _ = build_model(scene)
    return scene, model, constraints


def _path(scene, model, constraints, linear, **extra):
    """Pressurize in one step and indent to delta = 0.5, 1 (damped Newton only): the states,
    the saved steps' records, and the factorizations and CG iterations spent."""
    from femshell.solve.path import indent, pressurize

    release_preconditioners()
    options = dict(rtol=1e-9, max_iter=100, linear=linear, **extra)
    f0, k0 = factorization_count(), krylov_count()
    x_p = pressurize(model, constraints, pressure_steps=1, **options).state
    saved = indent(model, constraints, x_p, [0.5, 1.0], kind="flat",
                   punch_radius=scene.indenter.radius, initial_step=0.25, **options)
    release_preconditioners()
    return x_p, saved, factorization_count() - f0, krylov_count() - k0


@pytest.mark.parametrize("precision", ["double", "single"])
def test_inexact_path_reaches_the_direct_equilibria(small_cap, precision):
    """The same pressurized and indented states (to 1e-8 relative; both solves stop at the
    scaled residual 1e-9), forces to 1e-6 and energies to 1e-9 relative, with fewer
    factorizations: measured 16 direct against 4 inexact (and ~80 CG iterations), the kept
    factors in double or in single precision."""
    x_d, saved_d, fact_d, krylov_d = _path(*small_cap, "direct")
    x_i, saved_i, fact_i, krylov_i = _path(*small_cap, "inexact", factor_precision=precision)
    assert krylov_d == 0 and krylov_i > 0
    assert fact_i <= fact_d / 2
    assert np.linalg.norm(x_i - x_d) <= 1e-8 * np.linalg.norm(x_d)
    assert len(saved_i) == len(saved_d) == 2
    for (rec_d, state_d), (rec_i, state_i) in zip(saved_d, saved_i):
        assert rec_i["delta"] == rec_d["delta"]
        assert np.linalg.norm(state_i - state_d) <= 1e-8 * np.linalg.norm(state_d)
        assert rec_i["force"] == pytest.approx(rec_d["force"], rel=1e-6)
        assert rec_i["energy"] == pytest.approx(rec_d["energy"], rel=1e-9)


def tilted_wells(n, coupling=0.05, tilt=0.01):
    """``E(y) = Σ (y_i² - 1)² / 4 - tilt Σ y_i + coupling/2 |L y|²`` (``L`` the chain's
    differences): a negative-definite Hessian near ``y = 0``, minima near ``y_i = ±1``."""
    L = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n)).tocsr()
    C = coupling * (L.T @ L)
    return SimpleNamespace(
        energy=lambda y: np.sum((y ** 2 - 1) ** 2) / 4 - tilt * y.sum() + 0.5 * y @ (C @ y),
        gradient=lambda y: y ** 3 - y - tilt + C @ y,
        hessian=lambda y: (sp.diags(3 * y ** 2 - 1) + C).tocsr())


def test_negative_curvature_falls_back_to_a_shifted_refactorization(caplog):
    """A factor kept from a minimum (positive definite) preconditions the indefinite tangent at
    y = 0.1: CG meets negative curvature, the iteration refactorizes with a raised shift, and the
    solve reaches the direct solve's minimum (gradient 1e-10, positive-definite Hessian)."""
    problem = tilted_wells(21)              # a size of its own: its own kept factor
    release_preconditioners()
    newton(problem, np.full(21, 0.9), rtol=1e-10, linear="inexact")     # keeps a factor
    y0 = np.full(21, 0.1)
    direct = newton(problem, y0, rtol=1e-10)
    with caplog.at_level(logging.DEBUG, logger="femshell.solve.newton"):
        inexact = newton(problem, y0, rtol=1e-10, linear="inexact")
    release_preconditioners()
    assert any("negative-curvature" in r.getMessage() for r in caplog.records)
    assert max(h["shift"] for h in inexact.history) > 0
    assert np.linalg.norm(problem.gradient(inexact.state)) <= 1e-10
    assert np.linalg.eigvalsh(problem.hessian(inexact.state).toarray()).min() > 0
    np.testing.assert_allclose(inexact.state, direct.state, atol=1e-8)
    assert inexact.energy == pytest.approx(direct.energy, abs=1e-12)


def test_preconditioned_cg_reports_negative_curvature_and_the_cap():
    A = sp.diags([1.0, 2.0, -3.0]).tocsr()
    identity = lambda v: v.copy()
    _, _, status = preconditioned_cg(A.dot, np.ones(3), identity, 1e-12, 10)
    assert status == "negative-curvature"
    B = sp.diags(np.arange(1.0, 51.0)).tocsr()          # 50 distinct eigenvalues
    _, iterations, status = preconditioned_cg(B.dot, np.ones(50), identity, 1e-12, 5)
    assert (iterations, status) == (5, "cap")
    x, iterations, status = preconditioned_cg(B.dot, np.ones(50), lambda v: v / B.diagonal(),
                                              1e-12, 5)
    assert status == "converged" and iterations == 1    # the exact preconditioner: one step
    np.testing.assert_allclose(B @ x, np.ones(50), rtol=1e-12)


def test_forcing_term_follows_eisenstat_walker_choice_2():
    opts = NewtonOptions(linear="inexact", forcing_max=0.1, rtol=1e-9)
    assert forcing_term(1e-2, None, None, opts) == 0.1                   # the first system
    assert forcing_term(1e-4, 1e-2, None, opts) == pytest.approx(0.9e-4)  # 0.9 (1e-2)^2
    # a slow step: the ratio's 0.9 * 0.25 = 0.225, capped at forcing_max
    assert forcing_term(5e-3, 1e-2, 1e-3, opts) == 0.1
    # the carried safeguard: 0.9 * 0.5^2 = 0.225 > 0.1 keeps eta from dropping to 9e-5
    assert forcing_term(1e-4, 1e-2, 0.5, NewtonOptions(forcing_max=0.3)) == pytest.approx(0.225)
    # no solving past the Newton tolerance: eta >= rtol / (2 r)
    assert forcing_term(1e-8, 1e-3, None, opts) == pytest.approx(0.05)


@pytest.mark.parametrize("field, value, words", [
    ("linear", "cg", "linear = 'cg'"),
    ("forcing_max", 0.0, "forcing_max = 0.0"),
    ("forcing_max", 1.0, "forcing_max = 1.0"),
    ("forcing_gamma", 1.5, "forcing_gamma = 1.5"),
    ("forcing_alpha", 1.0, "forcing_alpha = 1.0"),
    ("forcing_alpha", 2.5, "forcing_alpha = 2.5"),
    ("krylov_max_iter", 0, "krylov_max_iter = 0"),
    ("krylov_max_iter", 2.5, "krylov_max_iter = 2.5"),
    ("factor_precision", "half", "factor_precision = 'half'"),
])
def test_inexact_options_are_validated(field, value, words):
    with pytest.raises(OptionsError, match=words):
        NewtonOptions(**{field: value})


def test_scene_keys_reach_the_inexact_options():
    from femshell.run import _newton_options

    raw = {"shell": {"tau": 188.0, "cap_radius": 14.97}, "indenter": {"depths": [1.0]}}
    assert "linear" not in _newton_options(parse_scene(raw))    # direct: the options as before
    raw["solver"] = dict(linear="inexact", forcing_max=0.05, krylov_max_iter=8,
                         factor_precision="single")
    options = NewtonOptions(**_newton_options(parse_scene(raw)))
    assert (options.linear, options.forcing_max, options.krylov_max_iter,
            options.factor_precision) == ("inexact", 0.05, 8, "single")
    raw["solver"] = dict(linear="cg")
    with pytest.raises(SceneError, match="linear"):
        parse_scene(raw)


def test_single_precision_factor_keeps_the_inertia(small_cap):
    """PARDISO in single precision (iparm(28)) on the equilibrated tangent of the pressurized
    cap, positive definite and shifted indefinite: the double factor's inertia, less factor
    memory (measured 2/3), solves to ~1e-4 that CG in double takes to 1e-12 in a few steps."""
    from femshell.fem.model import EquilibriumProblem
    from femshell.solve.linalg import SparseSolver, equilibrated
    from femshell.solve.path import pressurize

    if SparseSolver().backend != "pardiso":
        pytest.skip("single precision is PARDISO's (iparm 28)")
    _, model, constraints = small_cap
    x_p = pressurize(model, constraints, pressure_steps=1, rtol=1e-9).state
    A, _ = equilibrated(EquilibriumProblem(model, constraints).hessian(
        constraints.restrict(x_p)))
    b = np.random.default_rng(0).standard_normal(A.shape[0])
    for shift in (0.0, -1e-3):
        B = A.copy()
        B.setdiag(A.diagonal() + shift)
        double = SparseSolver(precision="double").factorize(B)
        single = SparseSolver(precision="single").factorize(B)
        assert single.inertia == double.inertia
        assert single.info["factorization_memory_kb"] < double.info["factorization_memory_kb"]
        residual = np.linalg.norm(B @ single.solve(b) - b) / np.linalg.norm(b)
        assert 1e-12 < residual < 1e-2
        if shift == 0.0:
            _, iterations, status = preconditioned_cg(B.dot, b, single.solve, 1e-12, 20)
            assert status == "converged" and iterations <= 8
    with pytest.raises(ValueError, match="precision"):
        SparseSolver(precision="half")
