"""Wrinkling onset on the 2D path and the branch switch (femshell.wrinkling).

Fast tests check the pieces (symmetry of the polar mesh, the axisymmetry measure, wave numbers,
reproducible imperfections, the per-step records) on small meshes.  The physics -- the 2D onset
against the 1D near-threshold (NT) analysis, and the switch to a wrinkled minimum -- needs meshes
that resolve the narrow hoop-compressive band radially and takes minutes: ``@pytest.mark.slow``.
"""

import dataclasses

import numpy as np
import pytest

from conftest import TINY_CAP as CAP, TINY_TAU as TAU, validation_script
from femshell.fem.mesh import polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.solve.path import indent, indenter_dofs, pressurize
from femshell.wrinkling import (STABILITY_COLUMNS, OnsetMonitor, OnsetNotFound,
                                axisymmetric_newton, axisymmetry_defect, find_onset, imperfection,
                                locate_onset, mesh_rotation, switch_branch, wave_number)
from femshell.wrinkling.onset import Bracketed


def _polar(mesh):
    return np.hypot(*mesh.p), np.arctan2(mesh.p[1], mesh.p[0])


@pytest.mark.parametrize("first_sectors", [8, 16])
def test_polar_mesh_is_invariant_under_one_first_ring_sector(first_sectors):
    mesh = polar_mesh(recipe_for(CAP, 16, delta_max=1.0, tau=TAU, level=-2,
                                 first_sectors=first_sectors))
    n, perm = mesh_rotation(mesh)
    assert n == first_sectors
    r, theta = _polar(mesh)
    assert np.allclose(r[perm], r)
    moved = r > 1e-12
    turn = np.mod(theta[perm] - theta + np.pi, 2 * np.pi) - np.pi
    assert np.allclose(turn[moved], 2 * np.pi / n)


def test_axisymmetry_defect_round_off_on_branch_and_amplitude_off_it(tiny):
    model, constraints, x_p = tiny
    # the discrete axisymmetric state is exactly mesh-symmetric up to round-off (measured 2e-15)
    assert axisymmetry_defect(model, x_p) < 1e-12
    r, theta = _polar(model.mesh)
    x = x_p.copy()
    bump = 1e-3 * np.cos(5 * theta) * r * np.exp(-r)
    x[model.vertex_deflection_dofs(np.arange(r.size))] += bump
    w = model.nodal_deflection(x)
    # cos(5 theta) is orthogonal to the C8-invariant fields: it is the whole defect
    assert axisymmetry_defect(model, x) == pytest.approx(np.abs(bump).max() / np.abs(w).max(),
                                                         rel=1e-6)


@pytest.mark.parametrize("m", [3, 7, 12])
def test_wave_number_of_a_ring_pattern(tiny, m):
    model, _, _ = tiny
    r, theta = _polar(model.mesh)
    x = np.zeros(model.n_dofs)
    # localized in the band rho ~ 1 like a near-threshold mode, with an m = 1 tilt elsewhere
    x[model.vertex_deflection_dofs(np.arange(r.size))] = (np.cos(m * theta) * np.exp(-(r - 1) ** 2)
                                                          + 0.3 * np.cos(theta) * r / CAP)
    assert wave_number(model, x) == m


def test_imperfection_is_reproducible_admissible_and_scaled(tiny):
    model, constraints, x_p = tiny
    dx, rec = imperfection(model, constraints, x_p, "random", amplitude=2e-3, seed=7)
    again, _ = imperfection(model, constraints, x_p, "random", amplitude=2e-3, seed=7)
    other, _ = imperfection(model, constraints, x_p, "random", amplitude=2e-3, seed=8)
    assert np.array_equal(dx, again) and not np.array_equal(dx, other)
    assert rec["kind"] == "random" and rec["seed"] == 7 and rec["amplitude"] == 2e-3
    assert np.abs(model.nodal_deflection(dx)).max() == pytest.approx(2e-3, rel=1e-12)
    fixed = np.flatnonzero(np.asarray(abs(constraints.Z).sum(axis=1)).ravel() == 0)
    assert fixed.size and np.all(dx[fixed] == 0)
    with pytest.raises(ValueError, match="'mode' or 'random'"):
        imperfection(model, constraints, x_p, "noise")
    with pytest.raises(ValueError, match="amplitude"):
        imperfection(model, constraints, x_p, "random", amplitude=0.0)


def test_monitor_adds_stability_columns_and_finds_no_onset_far_below_it(tiny):
    model, constraints, x_p = tiny
    seen = []
    with pytest.raises(OnsetNotFound, match="no instability up to delta_max = 0.5") as err:
        find_onset(model, constraints, x_p, 0.5, initial_step=0.25, k=3,
                   on_step=lambda record, x: seen.append(record))
    steps = err.value.steps
    assert [s["delta"] for s in steps] == [s["delta"] for s in seen] and len(steps) >= 2
    for s in steps:
        assert set(STABILITY_COLUMNS) <= set(s)
        assert s["negative_eigenvalues"] == 0 and s["lowest_eigenvalue"] > 0
        assert s["branch"] == "axisymmetric" and s["asymmetry"] < 1e-12


def test_monitor_stops_at_first_unstable_step(tiny):
    # asymmetry_tol < 0 makes every checked step (delta >= check_from) count as off the branch
    model, constraints, x_p = tiny
    monitor = OnsetMonitor(model, constraints, x_p, k=3, eigen=False, check_from=0.3,
                           asymmetry_tol=-1.0)
    with pytest.raises(Bracketed):
        indent(model, constraints, x_p, [1.0], initial_step=0.2, on_step=monitor)
    deltas = [r["delta"] for r in monitor.records]
    assert monitor.unstable[0] == deltas[-1] >= 0.3 > deltas[-2] == monitor.stable[0]
    assert monitor.previous_stable[0] == (deltas[-3] if len(deltas) > 2 else 0.0)
    assert monitor.records[-1]["branch"] == "left axisymmetric"
    assert "negative_eigenvalues" not in monitor.records[0]


def test_axisymmetric_newton_from_an_interpolated_predictor(tiny):
    # plain Newton from the midpoint of two converged states lands on the damped-Newton
    # equilibrium (same problem, unique solution there) in a few quadratic iterations
    model, constraints, x_p = tiny
    saved = indent(model, constraints, x_p, [0.3, 0.4, 0.5], initial_step=0.1, rtol=1e-11)
    (_, x3), (_, x4), (_, x5) = saved
    dofs, s = indenter_dofs(model)
    cons = constraints.with_prescribed(dofs, x_p[dofs] - 0.4 * s[dofs])
    x, iterations, residual = axisymmetric_newton(model, cons, 0.5 * (x3 + x5), rtol=1e-11)
    assert iterations <= 4 and residual <= 1e-11
    assert np.abs(x - x4).max() <= 1e-8 * np.abs(x4).max()
    assert axisymmetry_defect(model, x) < 1e-12


def test_locate_onset_rejects_a_reversed_bracket(tiny):
    model, constraints, x_p = tiny
    with pytest.raises(ValueError, match="must be below"):
        locate_onset(model, constraints, x_p, (1.0, x_p), (0.5, x_p))


# ---------------------------------------------------------------------------------------------
# Physics (slow)
# ---------------------------------------------------------------------------------------------

def _small_cap():
    """tau = 60 on a cap of radius 6 (1D NT: delta_c = 3.6358, m_c = 10), a mesh graded for the
    compressive band: h = 0.05 out to rho = 1.6."""
    tau, cap = 60.0, 6.0
    recipe = dataclasses.replace(recipe_for(cap, 10, delta_max=5.0, tau=tau, level=-1),
                                 h_fine=0.05, fine_radius=1.6)
    model = ShellModel(polar_mesh(recipe), tau, 0.3)
    constraints = model.clamped_edge()
    return model, constraints, pressurize(model, constraints, pressure_steps=1).state


@pytest.mark.slow
def test_small_cap_onset_and_branch_switch():
    # 1D NT (femshell.reference.near_threshold.near_threshold_onset(60, 0.3, cap_radius=6)):
    # delta_c = 3.6358, m_c = 10.  This 10k-triangle mesh lacks the near-threshold band and
    # lands ~2 % low (docs/history/wrinkling.md); the bisection stays axisymmetric.
    # Tolerances: 4 % and +-2.
    model, constraints, x_p = _small_cap()
    onset = find_onset(model, constraints, x_p, 5.0, tol=1e-3, check_from=3.0, initial_step=0.25,
                       max_step=0.6)
    assert onset.delta_c == pytest.approx(3.6358, rel=0.04)
    assert abs(onset.m_c - 10) <= 2
    assert all(s["asymmetry"] < 1e-10 for s in onset.steps if s["stage"] == "bisect")
    assert onset.negative == 2 and onset.mode_delta == onset.bracket[1]   # one cos/sin pair
    dofs, s = indenter_dofs(model)
    delta = onset.mode_delta
    cons = constraints.with_prescribed(dofs, x_p[dofs] - delta * s[dofs])
    # mode injection and a random seed.  So close to the onset the energy drop is at the
    # energy's round-off (1e3 eps |E|), so the drop is asserted not to be a rise beyond
    # round-off; that the state left the saddle, the inertia says.
    results = [switch_branch(model, cons, onset.state, how, amplitude=1e-2 * delta)[1]
               for how in (onset.mode, 1)]
    for info in results:
        round_off = 1e3 * np.finfo(float).eps * abs(info["energy"])
        assert info["wrinkled"] and info["energy_drop"] > -round_off
        assert abs(info["wave_number"] - onset.m_c) <= 1
        assert info["minimum"] == (info["negative_eigenvalues"] == 0)
    assert results[0]["minimum"] and results[1]["minimum"]
    # the same minimum from both starts, to 1e-12 of |E| (Newton stops on energy round-off,
    # 1e3 eps |E|)
    assert results[1]["energy"] == pytest.approx(results[0]["energy"], rel=1e-12)


# Onset within 1 % of the 1D NT analysis on the recipe's onset band (slow: a validation run)
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_onset_band_recipe_brackets_the_1d_onset_within_one_percent():
    # 1D NT for this cap
    # (femshell.reference.near_threshold.near_threshold_onset(60, 0.3, cap_radius=6)):
    # delta_c = 3.6358, m_c = 10; 1 % above it m = 9..12 are unstable (8 negative eigenvalues).
    # On recipe_for(..., onset_band=True) (h_band = 0.15 tau^(-1/3) = 0.038 on rho <= 1.5,
    # 256 sectors) the 2D branch must be stable 1 % below delta_c and unstable 1 % above, and
    # the bisection between the two (until one cos/sin pair is unstable) must give m_c within
    # +-1.  Measured (~70 s): 0 and 10 negative; delta_c = 3.60910 in [3.60853, 3.60967]
    # (-0.73 %), m_c = 11 (one pair, m = 10 next).  With h_band = 0.052: already 6 negative 1 %
    # below (validation/reports/onset_band_tau60/).
    tau, cap, delta_c, m_c = 60.0, 6.0, 3.6358, 10
    model = ShellModel(polar_mesh(recipe_for(cap, 32, delta_max=4.0, tau=tau,
                                             onset_band=True)), tau, 0.3)
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, pressure_steps=1).state
    depths = [0.99 * delta_c, 1.01 * delta_c]
    branch_inertia = validation_script("onset_band").branch_inertia
    records, states = branch_inertia(model, constraints, x_p, depths, "point", None)
    below, above = (r["negative_eigenvalues"] for r in records)
    assert below == 0 and above > 0, (below, above)
    onset = locate_onset(model, constraints, x_p, (depths[0], states[0]), (depths[1], states[1]),
                         tol=1e-3)
    assert onset.delta_c == pytest.approx(delta_c, rel=0.01), onset.delta_c
    assert abs(onset.m_c - m_c) <= 1, onset.m_c


# The default cap's onset against the 1D NT (slow)
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_default_cap_onset_on_argyris_matches_the_1d_near_threshold_analysis():
    # The acceptance on the default tau = 188 cap (flat 5 mm punch): m_c within +-1 and
    # delta_c within 1 % of the 1D NT analysis of the same cap (delta_c = 2.74124, m_c = 18).
    # Argyris + P2 on recipe_for(..., onset_band=True, level=-1) with max_radial_aspect = 4
    # (32.2k triangles, 128 / 256 sectors at rho = 0.5 / 1.0), validation/onset_elements.py:
    # measured delta_c = 2.74135 in [2.74124, 2.74145] (+0.004 %), m_c = 18, the next pairs
    # m = 19, 17, 20 -- the 1D neutral curve's order.  (Morley on the default scene's own mesh:
    # 2.72583, m_c = 20; with twice the sectors in the band 2.72346, m_c = 20 again: Morley's
    # softening, not the azimuthal resolution; on the tau = 60 cap Morley's m_c goes 12, 11, 10
    # over levels -1, 0, 1: validation/reports/work_precision_wrinkled/.)
    onset_elements = validation_script("onset_elements")
    result = onset_elements.onset_of("argyris-1-aspect4", (0.99, 1.0, 1.01))
    assert result["inertia"]["0.990"] == 0
    assert result["located"], result
    assert abs(result["m_c"] - onset_elements.M_C_1D) <= 1, result
    assert result["delta_c"] == pytest.approx(onset_elements.DELTA_C_1D, rel=0.01), result


@pytest.mark.parametrize("with_factor", [True, False])
@pytest.mark.parametrize("lowest, neutral", [(-3e-14, True), (-5e-9, False)])
def test_a_single_round_off_negative_eigenvalue_of_a_wrinkled_state_is_neutral(
        monkeypatch, lowest, neutral, with_factor):
    # The default scene at delta = 2.863: inertia 1 negative, lambda_1 = -3.2e-14 (the pattern's
    # rotation, m = 20), next 6.0e-7; a kick along it came back to the same energy.
    # A real saddle's eigenvalue (~1e-7 near the onset) must still be kicked.  Both ways: inverse
    # iteration with the stability check's factorization, and the Lanczos fallback without one.
    import femshell.wrinkling as wr

    follower, Cons, K = _neutral_fixture(monkeypatch, [lowest, 6e-7])
    x = np.zeros(8)
    follower._tangent = dict(K=K, factor=_DenseFactor(K), x=x) if with_factor else {}
    rec = dict(negative_eigenvalues=1, asymmetry=1e-2)
    assert bool(follower._neutral(Cons(), x, rec)) is neutral
    assert rec["lowest_eigenvalue"] == pytest.approx(lowest, rel=1e-2, abs=1e-15)
    # two negative (a cos / sin pair), or an axisymmetric state: never neutral
    assert not follower._neutral(Cons(), None, dict(negative_eigenvalues=2, asymmetry=1e-2))
    assert not follower._neutral(Cons(), None, dict(negative_eigenvalues=1, asymmetry=1e-12))
    assert wr.NEUTRAL_EIGENVALUE == 1e-10


def test_a_saddle_beside_a_positive_rotation_mode_is_not_neutral(monkeypatch):
    # The rotation's eigenvalue is round-off, of either sign.  With it +3e-14 and a real saddle
    # at -5e-3, the inertia still says one negative and the eigenvalue nearest zero is the
    # rotation's: the test must ask that this one be the negative one (rho + bound < 0).
    follower, Cons, K = _neutral_fixture(monkeypatch, [3e-14, -5e-3])
    x = np.zeros(8)
    follower._tangent = dict(K=K, factor=_DenseFactor(K), x=x)
    rec = dict(negative_eigenvalues=1, asymmetry=1e-2)
    assert not follower._neutral(Cons(), x, rec)
    assert rec["lowest_eigenvalue"] == pytest.approx(3e-14, rel=1e-2)


class _DenseFactor:
    """A dense LU 'factorization' (PARDISO calls these tiny 2x2-block matrices singular: a
    pivot 6e-14 is below its 1e-8 perturbation threshold; the default scene's tangent with
    lambda_1 = -1.4e-13 factorized without a perturbed pivot)."""

    def __init__(self, K):
        self.A = K.toarray()

    def solve(self, b):
        return np.linalg.solve(self.A, b)


def _neutral_fixture(monkeypatch, small):
    """A follower on an 8x8 'tangent' with unit diagonal (so the Jacobi-metric eigenvalues
    are K's own): 2x2 blocks [[1, 1 - e], [1 - e, 1]] with the eigenvalues e and 2 - e."""
    import scipy.sparse as sp

    import femshell.wrinkling as wr

    K = sp.block_diag([np.array([[1.0, 1.0 - e], [1.0 - e, 1.0]]) for e in small]
                      + [sp.identity(4)]).tocsr()

    class Model:
        def tangent(self, x):
            return K

        def reduce_tangent(self, K, cons):
            return K

    class Cons:
        Z = sp.identity(8, format="csr")

    monkeypatch.setattr(wr.follow, "wave_number", lambda model, mode, radii=None: 20)
    follower = wr.BranchFollower.__new__(wr.BranchFollower)
    follower.model, follower.radii, follower._tangent = Model(), None, {}
    return follower, Cons, K


def test_wrinkle_amplitude_is_the_amplitude_equations_minimizer(monkeypatch):
    # dE(a) = alpha a^2 + beta a^4 (+ gamma a^6) along the mode: the injected amplitude is
    # slaving * (-alpha / 2 beta)^(1/2), exact for gamma = 0 (hand-computed: alpha = -2e-3,
    # beta = 50 -> a* = 4.4721e-3), within the a^6 term's share at the fitting amplitude 2 a*.
    import scipy.sparse as sp

    import femshell.wrinkling as wr

    def case(alpha, beta, gamma=0.0):
        class Problem:
            def energy(self, y):
                a = y[0]
                return 7.0 + alpha * a ** 2 + beta * a ** 4 + gamma * a ** 6 + y[1:] @ y[1:]

        class Model:
            def tangent(self, x):
                return sp.diags([2 * alpha, 2.0, 2.0]).tocsr()

            def reduce_tangent(self, K, cons):
                return K

        class Cons:
            x_D = np.zeros(3)

            def restrict(self, x):
                return np.asarray(x, dtype=float)

        monkeypatch.setattr(wr.switch, "imperfection",
                            lambda *a, **k: (np.array([1.0, 0.0, 0.0]), {}))
        return wr.wrinkle_amplitude(Model(), Cons(), np.zeros(3), None, Problem())

    a_star = np.sqrt(2e-3 / (2 * 50.0))
    assert a_star == pytest.approx(4.4721e-3, rel=1e-4)
    assert case(-2e-3, 50.0) == pytest.approx(2 * a_star, rel=1e-9)
    # a sixth-order term worth 10 % of the quartic at 2 a*: the fit absorbs it there
    gamma = 0.1 * 50.0 / (2 * a_star) ** 2
    assert case(-2e-3, 50.0, gamma) == pytest.approx(2 * a_star / np.sqrt(1.1), rel=0.02)
    assert case(+2e-3, 50.0) is None                    # stable: no pitchfork to ride
    assert case(-2e-3, -50.0) is None                   # subcritical: no minimum


def test_normal_form_predictor_is_exact_on_a_square_root_branch():
    # x(delta) = x0 + delta v + (delta - delta_c)^(1/2) phi: the predictor from the switch state
    # reproduces it at any later depth (the tangent predictor would extrapolate the root linearly)
    import femshell.wrinkling as wr

    rng = np.random.default_rng(3)
    x0, v, phi = rng.standard_normal((3, 5))
    delta_c, delta_s, delta_0 = 2.7258, 2.72607, 2.0

    def branch(d):
        return x0 + d * v + np.sqrt(max(d - delta_c, 0.0)) * phi

    follower = wr.BranchFollower.__new__(wr.BranchFollower)
    follower._tangent, follower.carried, follower.axisymmetric = {}, None, False
    x_axi_s = x0 + delta_s * v
    follower._normal_form = dict(delta_c=delta_c, delta_s=delta_s, x_axi=x_axi_s,
                                 slope=(x_axi_s - (x0 + delta_0 * v)) / (delta_s - delta_0))
    for d in (2.7946, 3.0):
        assert np.allclose(follower.predict(d, delta_s, branch(delta_s)), branch(d), rtol=1e-12)
    assert follower.predict(2.0, delta_s, branch(delta_s)) is None      # not past delta_c
    assert follower.predict(2.9, 2.7946, branch(2.7946)) is None         # the path moved on
    assert follower._normal_form is None
