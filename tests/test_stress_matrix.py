"""Extreme cells of the stress-test matrix (validation/stress_matrix.py) and its instruments.

The slow tests run a handful of representative extreme cells through the library path
(pressurize, indent) with the matrix's instruments: each must converge, compute no NaN/Inf into a
state, never raise the energy over an accepted Newton step beyond the line search's round-off
band (1e3 eps, relative to max(1, |E|); NOISE_CEILING times that where Newton's quadratic model
predicted a change below it: evaluation noise), meet its Newton tolerance at every step (no round-off
stagnation exit), factorize without PARDISO perturbed pivots, and match the 1D axisymmetric
solver's force before the wrinkling threshold (delta <= 2 < delta_c) within a measured bound
(numbers in each test; validation/reports/stress_matrix/report.md has the full table).

The fast tests check the instruments themselves on synthetic Newton histories, a toy problem
whose gradient turns NaN, and one tiny cap.
"""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from conftest import validation_script



@pytest.fixture(scope="module")
def sm():
    return validation_script("stress_matrix")


def assert_healthy(row, sm, force_tol, pre_threshold=2.0):
    """Converged, finite, energy monotone, tolerance met, no perturbed pivots, and the force within
    ``force_tol`` of 1D at every saved depth <= ``pre_threshold``; returns those differences."""
    assert row["status"] == "converged", row["message"]
    assert row["finite"], row["nonfinite"]
    assert row["max_rel_energy_rise"] <= sm.NOISE_BAND, row["max_rel_energy_rise"]
    assert row["energy_monotone"]
    assert row["stagnation_exits"] == 0 and row["max_final_residual"] <= row["tol"]
    assert row["perturbed_factorizations"] == 0
    assert row["reference_error"] is None, row["reference_error"]
    assert math.isfinite(row["conditioning"]["cond1_equilibrated"])
    diffs = [s["force_rel_diff"] for s in row["saved"] if s["delta"] <= pre_threshold]
    assert diffs and all(abs(d) < force_tol for d in diffs), diffs
    return diffs


# -- fast: the instruments -----------------------------------------------------------------------


def test_energy_rises_and_finiteness_on_synthetic_histories(sm):
    falling = [dict(energy=e, residual=r, shift=0.0) for e, r in
               ((0.0, 1.0), (-2.0, 0.1), (-2.5, 1e-3), (-2.5, 1e-9))]
    rises = sm.energy_rises(falling)
    assert rises.max() <= 0.0 and rises[0] == pytest.approx(-2.0)
    rising = falling + [dict(energy=-2.4, residual=1e-10, shift=0.0)]
    assert sm.energy_rises(rising).max() == pytest.approx(0.1 / 2.5)
    assert sm.history_finite(falling)
    assert not sm.history_finite(falling + [dict(energy=float("nan"), residual=1.0, shift=0.0)])
    inst = sm.Instruments()
    inst._history(rising)
    assert inst.summary()["energy_monotone"] is False and inst.rise_steps == 1
    inst = sm.Instruments()
    inst._history(falling)
    assert inst.summary()["energy_monotone"] is True


class NanGradient:
    """A quadratic energy whose gradient turns NaN where ``y_0 > 1/2`` (the energy stays finite):
    one full Newton step lands there."""

    def energy(self, y):
        return 0.5 * np.sum((y - 1.0) ** 2)

    def gradient(self, y):
        g = y - 1.0
        return g * np.nan if y[0] > 0.5 else g

    def hessian(self, y):
        return sp.identity(y.size, format="csr")


def test_newton_never_returns_a_nonfinite_state():
    # the energy falls along the step but the gradient there is NaN: femshell.solve.newton rejects the
    # step (backtracks) and, out of steps, raises NewtonFailure; it must not return a NaN
    # residual as converged at max_iter (`res > rtol` is False for NaN)
    from femshell.solve.newton import NewtonFailure, newton

    for max_iter in (1, 5):
        with pytest.raises(NewtonFailure):
            newton(NanGradient(), np.zeros(3), max_iter=max_iter)


def test_tiny_cell_is_healthy(sm):
    # tau = 188, 2096 triangles, pressurize and indent to delta = 0.5: the bound is 1.5x the
    # force error of this coarse (level -2) mesh against the converged 1D solver, +2.04e-2
    row = sm.run_cell(sm.Cell("test", 188.0, depths=(0.5,)), wrinkles=False)
    assert row["newton_iterations"] > 0 and row["factorizations"] >= row["newton_iterations"]
    assert row["conditioning"]["inertia"][1] == 0       # a stable state
    assert_healthy(row, sm, force_tol=3e-2, pre_threshold=0.5)


# -- slow: representative extreme cells ----------------------------------------------------------


# Each slow cell below is, computation for computation, a cell of the matrix (same scene, mesh and
# path; only the group label differs): each force bound sits above that cell's error against the
# converged 1D solver in validation/reports/stress_matrix/report.json (costs and history:
# docs/history/fem-and-post.md).


@pytest.mark.slow
def test_tau_1e4_morley_point_to_delta_5(sm):
    # F_2D/F_1D - 1 = +3.1e-3, +2.0e-3 at delta = 1, 2; at delta = 5 (past the threshold, off
    # the axisymmetric branch) the 1D force is no reference, so it is not asserted
    row = sm.run_cell(sm.Cell("test", 1e4))
    assert_healthy(row, sm, force_tol=5e-3)


@pytest.mark.slow
def test_nu_049_tau_1e4(sm):
    # the most nearly incompressible and the stiffest: F_2D/F_1D - 1 = +3.2e-3, +2.0e-3
    row = sm.run_cell(sm.Cell("test", 1e4, nu=0.49))
    assert_healthy(row, sm, force_tol=5e-3)


@pytest.mark.slow
def test_flat_punch_tau_1888(sm):
    # Morley, the 5 mm punch, to delta = 3: F_2D/F_1D - 1 = -1.4e-3, -9.5e-4 at delta = 1, 2
    # (-6.8e-3 at 3, past the threshold)
    row = sm.run_cell(sm.Cell("test", 1888.0, indenter="flat", depths=(1.0, 2.0, 3.0)))
    assert_healthy(row, sm, force_tol=5e-3)


@pytest.mark.slow
def test_deep_tau_188_coarse_to_delta_15(sm):
    # Morley point, level -2 (mesh sized for delta = 60), steps up to 2: the deep cell's path
    # through delta = 15; +8.2e-3 at delta = 2; at 15 the wrinkled 2D force lies below the
    # axisymmetric 1D one, so only its growth is asserted
    row = sm.run_cell(sm.Cell("test", 188.0, depths=(2.0, 5.0, 15.0), mesh_delta=60.0,
                              max_step=2.0, budget_s=1e9))
    assert_healthy(row, sm, force_tol=1.5e-2)
    forces = [s["force"] for s in row["saved"]]
    assert np.all(np.diff(forces) > 0), forces


@pytest.mark.slow
@pytest.mark.xfail(strict=False, reason=(
    "past delta ~ 19 Newton meets a residual floor just above rtol 1e-9 in the wrinkled, "
    "indefinite state (docs/history/fem-and-post.md)"))
def test_deep_tau_188_coarse_to_delta_30(sm):
    row = sm.run_cell(sm.Cell("test", 188.0, depths=(2.0, 5.0, 15.0, 30.0), mesh_delta=60.0,
                              max_step=2.0, budget_s=900.0))
    assert_healthy(row, sm, force_tol=1.5e-2)
    assert row["saved"][-1]["delta"] == 30.0


@pytest.mark.slow
@pytest.mark.parametrize("index", [0, 1], ids=["point", "flat"])
def test_past_onset_cells_stop_at_the_onset_without_halvings(sm, index):
    # stability asked, no follower, indented to delta = 4: the step that crosses the onset is
    # recognized (at most one failed solve, never a crawl of halvings) and the onset bisected
    # inside the path's bracket, past the membrane-limit threshold delta_c_inf = 2.52 (paper,
    # section 3); the point cell measured delta_c = 3.409, m_c = 20 on this level -1 mesh
    row = sm.run_cell(sm.past_onset_cells()[index], reference=False, wrinkles=False)
    assert row["status"] == "onset", row["message"]
    assert row["failed_solves"] <= 1
    onset = row["onset"]
    assert onset["located"] and 2.52 < onset["delta_c"] < 4.0
    assert onset["m_c"] > 0
