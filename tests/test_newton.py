"""Damped Newton: quadratic convergence, regularization of indefinite tangents, failures."""

import logging

import numpy as np
import pytest
import scipy.sparse as sp
from skfem import MeshTri

from femshell.fem.model import EquilibriumProblem, ShellModel
from femshell.solve.newton import NewtonFailure, NewtonResult, newton


@pytest.fixture(scope="module")
def cap_problem():
    """Pressurization of a small clamped cap (radius 3, 256 triangles, tau = 20) from rest."""
    model = ShellModel(MeshTri.init_circle(3).scaled(3.0), tau=20.0, nu=0.3)
    constraints = model.clamped_edge()
    return EquilibriumProblem(model, constraints), np.zeros(constraints.n_free)


class DoubleWell:
    """``E(y) = Σ (y_i² - 1)² / 4 + ε/2 Σ (y_{i+1} - y_i)²``: its Hessian is negative definite
    near ``y = 0`` and its minima sit near ``y_i = ±1``."""

    def __init__(self, n=20, coupling=0.05):
        self.coupling = coupling
        self.D = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n)).tocsr()

    def energy(self, y):
        return np.sum((y ** 2 - 1) ** 2) / 4 + 0.5 * self.coupling * np.sum((self.D @ y) ** 2)

    def gradient(self, y):
        return y * (y ** 2 - 1) + self.coupling * (self.D.T @ (self.D @ y))

    def hessian(self, y):
        return (sp.diags(3 * y ** 2 - 1) + self.coupling * (self.D.T @ self.D)).tocsr()


def test_newton_converges_quadratically(cap_problem, caplog):
    problem, y0 = cap_problem
    with caplog.at_level(logging.DEBUG, logger="femshell.solve.newton"):
        result = newton(problem, y0, rtol=1e-12, chord_contraction=0.0)   # Newton's own rate
    r = np.array([h["residual"] for h in result.history])
    assert result.residual <= 1e-12 and result.iterations <= 8
    assert result.stop_reason == "converged"
    # Quadratic convergence: r_{k+1} <= C r_k^2 once in the basin (measured C <= 2.6)
    basin = (r[:-1] < 1e-2) & (r[1:] > 1e-14)
    assert basin.sum() >= 2
    assert np.all(r[1:][basin] <= 10.0 * r[:-1][basin] ** 2)
    assert all(h["shift"] == 0.0 for h in result.history)       # convex start: no shift
    assert len([rec for rec in caplog.records if "residual" in rec.getMessage()]) == len(r)
    # the converged state is an equilibrium of the full model
    x = problem.state(result.state)
    reduced = problem.constraints.reduce_vector(problem.model.residual(x))
    assert np.linalg.norm(reduced) <= 1e-12 * problem.residual_scale


def test_chord_steps_reach_the_same_equilibrium_on_fewer_factorizations(cap_problem):
    # the chord steps (NewtonOptions.chord_contraction) replace fresh factorizations near
    # convergence; each one kept cuts the residual 4-fold, so the state is the same equilibrium
    # to rtol: the energies agree to round-off and the states to the solve's conditioning
    problem, y0 = cap_problem
    plain = newton(problem, y0, rtol=1e-12, chord_contraction=0.0)
    chord = newton(problem, y0, rtol=1e-12, chord_contraction=0.25)
    assert chord.residual <= 1e-12 and chord.stop_reason == "converged"
    assert chord.chord_steps >= 2 and plain.chord_steps == 0
    assert chord.factorizations < plain.factorizations
    flags = [h["chord"] for h in chord.history[1:]]
    assert chord.iterations == len(flags) and chord.chord_steps == flags.count(True)
    r = [h["residual"] for h in chord.history]
    assert all(r[k] <= 0.25 * r[k - 1] for k in range(1, len(r)) if chord.history[k]["chord"])
    assert abs(chord.energy - plain.energy) <= 1e-12 * abs(plain.energy)
    scale = np.abs(plain.state).max()
    np.testing.assert_allclose(chord.state, plain.state, rtol=0, atol=1e-8 * scale)


def test_newton_failure_carries_state(cap_problem):
    problem, y0 = cap_problem
    with pytest.raises(NewtonFailure) as info:
        newton(problem, y0, max_iter=1)
    failure = info.value
    assert failure.state.shape == y0.shape and np.any(failure.state != 0)
    assert len(failure.history) == 2 and failure.history[-1]["residual"] > 1e-9
    assert failure.reason == "max-iter"


def test_newton_regularizes_indefinite_tangent():
    """From y = 0.1 (Hessian ≈ -0.97 I, plain Newton heads for the maximum at 0) the shifted
    steps descend to a minimum: zero gradient, positive-definite Hessian."""
    problem = DoubleWell()
    y0 = np.full(20, 0.1)
    result = newton(problem, y0, rtol=1e-10)
    shifts = np.array([h["shift"] for h in result.history])
    residuals = np.array([h["residual"] for h in result.history])
    assert shifts.max() > 0
    assert np.all(np.diff(shifts[-5:]) < 0)               # shift lowered after success ...
    assert residuals[-1] < 1e-3 * residuals[-2]           # ... giving back fast convergence
    assert np.linalg.norm(problem.gradient(result.state)) <= 1e-10 * max(
        1.0, np.linalg.norm(problem.gradient(y0)))
    assert np.linalg.eigvalsh(problem.hessian(result.state).toarray()).min() > 0
    assert result.energy < problem.energy(y0)


def test_raised_shifts_reuse_one_symbolic_analysis():
    """Each raised shift is a rejected factorization; with the last iteration's factor also
    alive, three factors overflowed the shared analysis' two PARDISO slots and every such
    iteration paid a new symbolic analysis (seen sliding off a saddle: one per iteration)."""
    from femshell.solve.linalg import factorization_count, shared_solver

    n = 23                                  # a size no other test uses: a fresh shared solver
    solver = shared_solver(n=n)
    if solver.backend != "pardiso":
        pytest.skip("SuperLU has no separate symbolic analysis")
    before = factorization_count()
    result = newton(DoubleWell(n=n), np.full(n, 0.1), rtol=1e-10)
    rejected = factorization_count() - before - result.iterations
    assert rejected >= 2                    # shifts were raised (rejected factorizations) ...
    assert solver.analyses == 1             # ... all on the first analysis


def test_newton_rejects_bad_options(cap_problem):
    problem, y0 = cap_problem
    with pytest.raises(ValueError, match="max_iter = -1"):
        newton(problem, y0, max_iter=-1)
    with pytest.raises(ValueError, match="shift_rule = 'tenfold'"):
        newton(problem, y0, shift_rule="tenfold")


def test_newton_ser_shift_follows_the_residual(monkeypatch):
    """The SER rule (``shift_rule="ser"``): from the double well's indefinite start both rules
    reach the same minimum, and after the first iteration's raise (to 10, S K S ≈ -I) every
    shift is the previous one times the residual ratio ``r_k / r_{k-1}`` (to 0 below
    ``mu_min``) -- while the residual climbs out of the well the shift climbs with it (66
    iterations against the decade rule's 19, measured)."""
    problem, y0 = DoubleWell(), np.full(20, 0.1)
    decade = newton(problem, y0, rtol=1e-10)
    ser = newton(problem, y0, rtol=1e-10, max_iter=100, shift_rule="ser")
    for result in (decade, ser):
        assert np.linalg.norm(problem.gradient(result.state)) <= 1e-10
        assert np.linalg.eigvalsh(problem.hessian(result.state).toarray()).min() > 0
    np.testing.assert_allclose(ser.state, decade.state, atol=1e-9)
    assert ser.energy == pytest.approx(decade.energy, abs=1e-15)

    def shifts_and_prediction(result):
        s = np.array([h["shift"] for h in result.history])
        r = np.array([h["residual"] for h in result.history])
        predicted = s[2:-1] * np.minimum(10.0, r[2:-1] / r[1:-2])
        return s, np.where(predicted >= 1e-8, predicted, 0.0)

    s, predicted = shifts_and_prediction(ser)
    assert s[1] == 10.0 and s[2] == 10.0           # raised from mu0 = 1e-4, kept once
    np.testing.assert_allclose(s[3:], predicted, rtol=1e-12, atol=0.0)
    assert s[3:].max() > 30.0 and s[-1] < 1e-7      # up with the residual, then down to ~0
    s, predicted = shifts_and_prediction(decade)   # the default does not follow the residual
    assert not np.allclose(s[3:], predicted, rtol=1e-3)
    # the environment variable switches a whole run
    monkeypatch.setenv("FEMSHELL_SHIFT_RULE", "ser")
    from_env = newton(problem, y0, rtol=1e-10, max_iter=100)
    assert [h["shift"] for h in from_env.history] == [h["shift"] for h in ser.history]


class FlatOvershoot:
    """``E(y) = C + ε Σ sqrt(1 + y_i²)`` with ``C = 100``, ``ε = 1e-12``: convex, but the full
    Newton step from ``|y| > 1`` overshoots (``y -> -y³``) and every change of the energy is
    at its round-off ``1e3 eps |E| = 2.2e-11`` -- a nearly neutral mode, as a wrinkle pattern's
    slow drift on a wrinkled equilibrium."""

    residual_scale = 1.0

    def __init__(self, eps=1e-12, offset=100.0):
        self.eps, self.offset = eps, offset

    def energy(self, y):
        return self.offset + self.eps * np.sum(np.sqrt(1.0 + y ** 2))

    def gradient(self, y):
        return self.eps * y / np.sqrt(1.0 + y ** 2)

    def hessian(self, y):
        return sp.diags(self.eps * (1.0 + y ** 2) ** -1.5).tocsr()


class Rotated:
    """A stiff coordinate ``u`` and a nearly neutral one ``w`` (a wrinkle pattern's rotation),
    mixed into ``y = ((u + w) / √2, (u - w) / √2)`` so that ``diag K`` is the stiff part's:
    ``E = ½ (u - 1)² + e_w(w)``."""

    residual_scale = 1.0

    def __init__(self, e_w, de_w, d2e_w):
        self.e_w, self.de_w, self.d2e_w = e_w, de_w, d2e_w
        self.R = np.array([[1.0, 1.0], [1.0, -1.0]]) / np.sqrt(2.0)   # y = R (u, w), R = R^T

    def energy(self, y):
        u, w = self.R @ y
        return 0.5 * (u - 1.0) ** 2 + self.e_w(w)

    def gradient(self, y):
        u, w = self.R @ y
        return self.R @ np.array([u - 1.0, self.de_w(w)])

    def hessian(self, y):
        u, w = self.R @ y
        return sp.csr_matrix(self.R @ np.diag([1.0, self.d2e_w(w)]) @ self.R)


def test_newton_drops_a_nearly_neutral_mode_from_a_rejected_full_step(monkeypatch):
    """``e_w = A (1 - cos w)``, ``A = 5e-10``, from ``w = 1.2`` with ``u`` 5e-8 short of 1: the
    Jacobi-metric eigenvalue along ``w`` is 3.6e-10 (nearly neutral), the full Newton step
    rotates ``w`` by -2.57 and raises the energy by 1.6e-10 (rejected); without its ``w`` part
    the step lands ``u`` on 1 and the residual, 4.7e-10 now all along ``w``, meets rtol: one
    iteration, ``w`` unmoved (the old line search halved the step and rotated ``w`` to -0.09).
    SuperLU: PARDISO perturbs this 2x2 matrix's 3.6e-10 pivot (a large tangent spreads a
    global mode's small eigenvalue over many pivots: the default scene's factorized unperturbed)."""
    monkeypatch.setenv("FEMSHELL_SOLVER", "superlu")
    A = 5e-10
    problem = Rotated(lambda w: A * (1 - np.cos(w)), lambda w: A * np.sin(w),
                      lambda w: A * np.cos(w))
    y0 = problem.R @ np.array([1.0 - 5e-8, 1.2])
    result = newton(problem, y0, rtol=1e-9)
    u, w = problem.R @ result.state
    assert result.iterations == 1 and result.history[-1]["step"] == 1.0
    assert result.residual <= 1e-9
    assert u == pytest.approx(1.0, abs=1e-10) and w == pytest.approx(1.2, abs=1e-9)


def test_newton_falls_back_to_the_step_itself_when_dropping_the_mode_does_not_pay(monkeypatch):
    """The same ``w`` mode with ``u`` already at 1: all of the residual (4.7e-10) is along
    ``w``, so the step without it gains nothing (the residual must at least halve), and the line
    search goes on along the full step as before: accepted at 1/2, ``w`` from 1.2 to
    1.2 - tan(1.2) / 2 = -0.086."""
    monkeypatch.setenv("FEMSHELL_SOLVER", "superlu")     # (see the test above)
    A = 5e-10
    problem = Rotated(lambda w: A * (1 - np.cos(w)), lambda w: A * np.sin(w),
                      lambda w: A * np.cos(w))
    with pytest.raises(NewtonFailure) as failed:       # one iteration only: not converged
        newton(problem, problem.R @ np.array([1.0, 1.2]), rtol=1e-12, max_iter=1)
    last = failed.value.history[-1]
    u, w = problem.R @ failed.value.state
    assert last["iteration"] == 1 and last["step"] == 0.5 and last["shift"] == 0.0
    assert w == pytest.approx(1.2 - 0.5 * np.tan(1.2), rel=1e-4)   # (solve to cond ~ 3e9)


def test_newton_stops_at_energy_round_off_stagnation():
    """From ``y = 3`` the full step (to -27) raises the energy beyond round-off, the steps 1/2
    and 1/4 raise the residual; the step 1/8 (to -0.75) is accepted on the residual.  The Newton
    decrement at ``y = 3`` is 1.4e-11 < 2.2e-11 (no gain left above round-off), so Newton
    stops after that one iteration, the residual 6.0e-13 above ``rtol`` but below
    ``rtol_stagnation``, instead of crawling on (``max_iter = 1`` would otherwise fail)."""
    problem = FlatOvershoot()
    result = newton(problem, np.array([3.0]), rtol=1e-14, rtol_stagnation=1e-6, max_iter=1)
    assert result.iterations == 1 and result.stop_reason == "energy-decrement"
    assert result.history[-1]["step"] == 0.125
    assert result.residual == pytest.approx(1e-12 * 0.75 / np.sqrt(1.5625), rel=1e-6)
    assert 1e-14 < result.residual <= 1e-6
    # the energy is within its round-off of the minimum C + ε (at y = 0)
    assert abs(result.energy - problem.energy(np.zeros(1))) < 2.2e-11
    # a residual above rtol_stagnation is never accepted this way
    with pytest.raises(NewtonFailure):
        newton(problem, np.array([3.0]), rtol=1e-14, rtol_stagnation=1e-13, max_iter=1)


@pytest.mark.parametrize("residuals, settled", [
    ([1e-2, 8.9e-8, 4.7e-7, 2.2e-7, 2.0e-7], 1),     # the tau = 944 steps: settled after one
    ([1e-2, 5e-7, 2e-6, 3e-7, 2.5e-7], 3),           # back above it once: from the last entry
    ([1e-2, 1e-4, 1e-8, 2e-6], 3),                   # ended above it: all the iterations
    ([5e-7, 4e-7], 0),
])
def test_settled_counts_the_iterations_until_the_residual_stayed_below(residuals, settled):
    history = [dict(iteration=k, residual=r, energy=0.0) for k, r in enumerate(residuals)]
    result = NewtonResult(state=np.zeros(1), iterations=len(residuals) - 1,
                          residual=residuals[-1], energy=0.0, history=history)
    assert result.settled(1e-6) == settled
    assert NewtonResult(state=np.zeros(1), iterations=4, residual=0.0, energy=0.0).settled(1e-6) == 4


@pytest.mark.parametrize("A, after, stops", [(1e-9, 3, True), (1e-9, 20, False),
                                             (1e-6, 3, False)])
def test_newton_stops_when_only_a_nearly_neutral_mode_is_left_to_move(monkeypatch, A, after,
                                                                       stops):
    """``e_w = A w⁴ / 4`` from ``w = 1``, ``u = 1`` (converged): every full step lowers the energy
    and Newton converges only linearly along ``w`` (``w -> 2w/3``, the residual ``A w³`` x 0.296
    per iteration), as the tau = 944 glide crawled along the pattern's rotation.  With
    ``A = 1e-9`` the ``w`` mode is nearly neutral (Jacobi-metric eigenvalue ``6 A w²``, 5.3e-10
    after three iterations) and the step without it gains nothing (``u`` sits at 1): past
    ``neutral_stop_after = 3`` iterations Newton takes that step and stops (residual 2.6e-11 <=
    rtol_stagnation) instead of running out of ``max_iter = 5``; with the rule only after 20, or with
    ``A = 1e-6`` (eigenvalue 2.1e-7: not neutral), it does not.  (Past five iterations the 2x2
    tangent's conditioning, 1e11, makes the unshifted solve unreliable: the test stops there.)"""
    monkeypatch.setenv("FEMSHELL_SOLVER", "superlu")     # (see the tests above)
    problem = Rotated(lambda w: A * w ** 4 / 4, lambda w: A * w ** 3, lambda w: 3 * A * w ** 2)
    y0 = problem.R @ np.array([1.0, 1.0])
    if not stops:
        with pytest.raises(NewtonFailure, match="no convergence in 5"):
            newton(problem, y0, rtol=1e-16, max_iter=5, neutral_stop_after=after)
        return
    result = newton(problem, y0, rtol=1e-16, max_iter=5, neutral_stop_after=after)
    u, w = problem.R @ result.state
    # three Newton iterations, then the step without the w mode (u stays at 1, w unmoved)
    assert result.iterations == 4 and result.stop_reason == "neutral-mode"
    assert all(h["step"] == 1.0 and h["shift"] == 0.0 for h in result.history[1:])
    assert w == pytest.approx((2 / 3) ** 3, rel=1e-6) and u == pytest.approx(1.0, abs=1e-12)
    assert result.residual == pytest.approx(A * w ** 3, rel=1e-6)


def test_newton_takes_the_step_without_the_neutral_mode_where_it_lands_on_an_equilibrium(
        monkeypatch):
    """A stiff ``u`` (``E_u = ½ 1e3 (u - 1)²``) 5e-9 short of 1 and ``e_w = A w⁴ / 4``,
    ``A = 1e-6``, at ``w = 0.9``: the residual 5.05e-6 is above rtol_stagnation, mostly ``u``'s,
    whose step gains only 1.25e-14 (below round-off); the ``w`` mode is nearly neutral
    (eigenvalue 4.9e-9).  Checked from the first iteration (``neutral_stop_after = 0``), Newton
    takes the step without the ``w`` mode -- ``u`` to 1, ``w`` unmoved -- which lands at the
    residual 7.3e-7 = ``A w³`` <= rtol_stagnation, and stops there; the full step would have
    moved ``w`` to 0.6 (tau = 944 at delta = 4.7: the residual hovered at 1-6e-6 after the full
    steps' rotations)."""
    monkeypatch.setenv("FEMSHELL_SOLVER", "superlu")     # (see the tests above)
    A, k = 1e-6, 1e3

    class Stiff(Rotated):
        def energy(self, y):
            u, w = self.R @ y
            return 0.5 * k * (u - 1.0) ** 2 + A * w ** 4 / 4

        def gradient(self, y):
            u, w = self.R @ y
            return self.R @ np.array([k * (u - 1.0), A * w ** 3])

        def hessian(self, y):
            u, w = self.R @ y
            return sp.csr_matrix(self.R @ np.diag([k, 3 * A * w ** 2]) @ self.R)

    problem = Stiff(None, None, None)
    y0 = problem.R @ np.array([1.0 - 5e-9, 0.9])
    result = newton(problem, y0, rtol=1e-16, max_iter=5, neutral_stop_after=0)
    u, w = problem.R @ result.state
    assert result.iterations == 1 and result.stop_reason == "neutral-mode"
    assert u == pytest.approx(1.0, abs=1e-14) and w == pytest.approx(0.9, rel=1e-9)
    assert result.residual == pytest.approx(A * 0.9 ** 3, rel=1e-6)
    with pytest.raises(NewtonFailure):           # without the rule: w crawls (2/3 per step)
        newton(problem, y0, rtol=1e-16, max_iter=5, neutral_stop_after=10)


class NoisyBowl:
    """``E = C + |y - 1|² / 2`` with ``C = 3000`` and round-off-like noise: the energy evaluates
    ``5e-9`` higher within ``5e-6`` of the minimum (8x the ``1e3 eps |E|`` = 6.7e-10 that Newton
    takes for the energy's round-off, as measured on a tau = 3000 cap at delta = 39, E = 2950);
    gradient and Hessian exact."""

    residual_scale = 1.0

    def energy(self, y):
        noise = 5e-9 if np.linalg.norm(y - 1.0) < 5e-6 else 0.0
        return 3000.0 + 0.5 * float(np.sum((y - 1.0) ** 2)) + noise

    def gradient(self, y):
        return y - 1.0

    def hessian(self, y):
        return sp.identity(y.size, format="csr")


def test_newton_goes_by_the_residual_where_the_energy_change_is_round_off_noise():
    # From a scaled residual of 1e-5 the full Newton step lands on the minimum; the quadratic
    # model's decrease (5e-11) is below the energy's round-off, but the energy evaluates 5e-9
    # higher there.  With NewtonOptions.noise_ceiling (100) the step counts as flat and is taken on
    # the residual (one iteration); taking the noise for a real increase, the line search
    # halves the step (to a residual of 5e-6, just outside the noise), crawls, and finds no step
    # it can take above rtol_stagnation: a failure (measured: a 40-iteration crawl).
    y0 = 1.0 + np.array([6e-6, -8e-6])            # |R| = 1e-5
    result = newton(NoisyBowl(), y0, rtol=1e-9)
    assert result.iterations == 1 and result.residual <= 1e-15
    with pytest.raises(NewtonFailure, match="line search failed") as info:
        newton(NoisyBowl(), y0, rtol=1e-9, max_iter=40, noise_ceiling=1.0)
    assert info.value.reason == "line-search"
