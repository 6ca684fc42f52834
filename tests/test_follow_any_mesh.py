"""The follower on any mesh: the asymmetry measure sees every wave number, and the onset
bisection and the switch converge where the onset's wave number is a multiple of the mesh's
rotation order (femshell.wrinkling.diagnostics.locked_harmonic_excess) and on the graded layout.

Fast: the measure on a synthetic deflection.  Slow-ish (~30-50 s each at one thread): a
tau = 60 cap of radius 5 (level -1, P1 in-plane), point indenter and flat punch, followed
past the onset on a polar mesh whose rotation order divides the onset's wave number (the old
rotation average reads round-off on those wrinkles) and on the graded layout.
"""

import numpy as np
import pytest

from femshell.fem.mesh import polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.options import FollowOptions, StepControl
from femshell.solve.path import indent, pressurize
from femshell.wrinkling import BranchFollower, axisymmetry_defect, mesh_rotation
from femshell.wrinkling.diagnostics import locked_harmonic_excess

from conftest import vertex_deflection_dofs

TAU, CAP, PUNCH = 60.0, 5.0, 0.3

#: 1D NT onsets of these caps (femshell.reference.near_threshold.near_threshold_onset(60, 0.3,
#: cap_radius=5) and the same with indenter="flat", punch_radius=0.3): (delta_c, m_c)
NT_ONSET = {"point": (3.6081, 10), "flat": (3.2047, 12)}

#: (kind, layout, first_sectors, depths): rotation order 6 (12 first-ring sectors, alternating
#: diagonals) under the point indenter's m_c = 12, order 7 under the flat punch's m_c = 14;
#: the graded layout's order is the prime 29 > m_max
CASES = [("point", "polar", 12, (3.0, 3.8)), ("flat", "polar", 14, (2.5, 3.6)),
         ("point", "graded", 8, (2.5, 3.6)), ("flat", "graded", 8, (2.5, 3.6))]

#: [mesh] jitter of the "jittered" layout of the measure's test (a fraction of each ring's
#: sector) and its seed: the polar layout with every ring vertex turned, rotation order 1
JITTER, SEED = 0.2, 1


def _model(kind, layout, first_sectors, delta_max):
    jittered = layout == "jittered"
    recipe = recipe_for(CAP, 24, delta_max=delta_max, tau=TAU,
                        punch_radius=PUNCH if kind == "flat" else None,
                        elements_per_wavelength=6.0, level=-1, first_sectors=first_sectors,
                        onset_band=True, layout="polar" if jittered else layout,
                        jitter=JITTER if jittered else 0.0, seed=SEED)
    return ShellModel(polar_mesh(recipe), TAU, 0.3, inplane="P1")


def _profile_with_wrinkle(model, m, amplitude):
    """A global state whose deflection is an axisymmetric profile (max |W| = 3) plus
    ``amplitude`` times an ``m``-wrinkle in the band around rho = 1."""
    x, y = model.mesh.p
    r, theta = np.hypot(x, y), np.arctan2(y, x)
    out = np.zeros(model.n_dofs)
    out[vertex_deflection_dofs(model)] = (-3.0 * np.exp(-r ** 2 / 4) + amplitude
                                          * np.exp(-((r - 1.0) / 0.4) ** 2) * np.cos(m * theta))
    return out


def test_the_measure_sees_a_wrinkle_locked_to_the_mesh_rotation():
    # a deflection profile with the mesh's own m = 12 imprint (1e-4), and the same plus an
    # m = 12 wrinkle 20x the imprint: the rotation average (order 6) reads round-off on both,
    # the locked-harmonic excess over the imprinted state sees the wrinkle only
    model = _model("point", "polar", 12, 3.8)
    n, _ = mesh_rotation(model.mesh)
    assert n == 6
    x, y = model.mesh.p
    r, theta = np.hypot(x, y), np.arctan2(y, x)
    band = np.exp(-((r - 1.0) / 0.4) ** 2)
    profile = -3.0 * np.exp(-r ** 2 / 4)
    dofs = vertex_deflection_dofs(model)

    def state(amplitude):
        out = np.zeros(model.n_dofs)
        out[dofs] = profile + amplitude * band * np.cos(12 * theta)
        return out

    axi, wrinkled = state(1e-4), state(2e-3)
    assert axisymmetry_defect(model, wrinkled) < 1e-12
    assert locked_harmonic_excess(model, axi, axi) < 0
    assert locked_harmonic_excess(model, wrinkled, axi) == pytest.approx(
        (2e-3 - 8 * 1e-4) / 3.0 - 1e-6, rel=0.05)
    assert axisymmetry_defect(model, wrinkled, reference=axi) > 1e-4


@pytest.mark.parametrize("m", [1, 7, 11, 20])
def test_the_measure_sees_every_wave_number_on_a_mesh_of_order_one(m):
    # jittered rings: no rotation maps the mesh onto itself, so the rotation average is W
    # itself and reads 0 on any wrinkle; measured against the branch, the wrinkle of
    # amplitude 2e-3 (on max |W| = 3) counts at its size to 5 %, the branch itself not at all.
    # The amplitude is read of W minus its ring mean: on jittered rings the mean (3.0) would
    # leak into every m (0.54 into m = 7 without it)
    model = _model("flat", "jittered", 8, 3.6)
    assert mesh_rotation(model.mesh)[0] == 1
    axi, wrinkled = _profile_with_wrinkle(model, m, 0.0), _profile_with_wrinkle(model, m, 2e-3)
    assert axisymmetry_defect(model, wrinkled) == 0.0
    assert locked_harmonic_excess(model, axi, axi) < 0
    assert locked_harmonic_excess(model, wrinkled, axi) == pytest.approx(2e-3 / 3.0 - 1e-6,
                                                                          rel=0.05)


@pytest.fixture(scope="module", params=CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def followed(request):
    """The case followed past the onset: ``(case, model, onset, steps)``."""
    kind, layout, sectors, depths = request.param
    model = _model(kind, layout, sectors, depths[-1])
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, pressure_steps=2).state
    punch = PUNCH if kind == "flat" else None
    located, steps = [], []
    follower = BranchFollower(model, constraints, x_p, kind=kind, punch_radius=punch,
                              on_onset=located.append, options=FollowOptions(onset_tol=1e-2))
    indent(model, constraints, x_p, list(depths), kind=kind, punch_radius=punch,
           control=StepControl(initial_step=1.5, max_step=1.5), follower=follower,
           on_step=lambda rec, x: steps.append(dict(rec)), max_iter=10)
    return request.param, model, located[0], steps


def test_the_onset_agrees_with_1d_nt_on_any_mesh(followed):
    # 1D NT: NT_ONSET.  Tolerances: this coarse mesh (level -1) softens the onset by ~3 % on
    # every layout (measured 3.49 / 3.52 point, 3.11 / 3.12 flat, polar / graded; 3.50 on a
    # polar mesh of order 10, where m_c = 12 is not locked): 5 % and m_c +-2
    (kind, layout, sectors, _), model, onset, _ = followed
    delta_nt, m_nt = NT_ONSET[kind]
    assert onset.delta_c == pytest.approx(delta_nt, rel=0.05)
    assert abs(onset.m_c - m_nt) <= 2
    n, _ = mesh_rotation(model.mesh)
    if layout == "polar":
        assert onset.m_c % n == 0       # the case the rotation average is blind to
    else:
        assert n > 24


def _minimum_up_to_a_neutral_mode(row):
    # a minimum, or one negative eigenvalue at the neutral scale: on a mesh without the
    # pattern's rotation symmetry that rotation is near-neutral, its eigenvalue at round-off
    # of either sign (measured -1.3e-10 at delta = 3.6 on point/graded at one MKL thread,
    # positive at two, the kick finding no energy lower by 1e-11); 1e-9 is 10x neutral_eigenvalue
    return row["minimum"] or (row["negative_eigenvalues"] == 1
                              and row["lowest_eigenvalue"] > -1e-9)


def test_the_switch_leaves_the_branch_and_the_path_stays_on_minima(followed):
    (kind, layout, _, depths), _, onset, steps = followed
    assert steps[-1]["delta"] == pytest.approx(depths[-1])          # no path failure
    switched = [r for r in steps if r.get("perturbed")]
    assert switched and switched[0]["delta"] == pytest.approx(onset.bracket[1])
    after = [r for r in steps if r["delta"] >= onset.bracket[1]]
    assert all(r["branch"] == "left axisymmetric" and _minimum_up_to_a_neutral_mode(r)
               for r in after)
    assert all(r["negative_eigenvalues"] == 0 for r in steps if r["delta"] < onset.bracket[0])


def test_a_locked_onset_stops_at_tol_and_switches_from_the_departure(followed):
    # point indenter, order 6: the mesh's m = 12 imprint makes that bifurcation imperfect; the
    # bisection sees Newton leave the branch in m = 12 (not a saddle, 0 negative eigenvalues),
    # stops at onset_tol instead of narrowing to pair_tol, and the switch starts from that state
    (kind, layout, _, _), _, onset, steps = followed
    if (kind, layout) != ("point", "polar"):
        pytest.skip("the locked onset is the point indenter's on the order-6 polar mesh")
    assert onset.locked and onset.m_departure == 12
    assert onset.bracket[1] - onset.bracket[0] > 1e-3 * onset.bracket[1]
    switched = next(r for r in steps if r.get("perturbed"))
    assert switched["imperfection"] == "departure"
    assert switched["asymmetry"] > 1e-4          # measured against the branch at that depth


def test_plain_newton_chord_steps_reuse_the_given_factor_without_a_new_analysis():
    # axisymmetric_newton's chord steps (FollowOptions.chord_contraction): from the stability
    # check's factorization at delta = 1.0, the step to 1.1 reaches the same equilibrium as
    # Newton refactorizing at every iteration (to the tolerance, 1e-9 scaled residual: states
    # to 1e-7 of max |x|), with fewer factorizations, and the factor it is given is consumed
    # (freed, even while its caller still holds it): no third live factor, so no new symbolic
    # analysis (before that rule, 3 extra analyses on this cap's followed path)
    from femshell.solve.linalg import factorization_count, shared_solver
    from femshell.solve.path import tangent_predictor
    from femshell.wrinkling.onset import (axisymmetric_newton, equilibrium_stability,
                                          indenter_constraints)

    model = _model("flat", "polar", 14, 3.6)
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, pressure_steps=2).state
    at = indenter_constraints(model, constraints, x_p, "flat", PUNCH)
    x1, _, _ = axisymmetric_newton(model, at(1.0), tangent_predictor(model, at(1.0), x_p))
    solver = shared_solver(n=constraints.n_free)
    kept = {}
    equilibrium_stability(model, at(1.0), x1, 4, None, eigen=False, keep=kept)
    analyses, f0 = solver.analyses, factorization_count()
    given = kept.pop("factor")           # still referenced here, as a caller may
    chord, _, _ = axisymmetric_newton(model, at(1.1), x1, factor=given)
    chord_cost = factorization_count() - f0
    assert solver.analyses == analyses and given.freed
    f0 = factorization_count()
    plain, _, _ = axisymmetric_newton(model, at(1.1), x1,
                                      options=FollowOptions(chord_contraction=1e-300))
    assert chord_cost < factorization_count() - f0
    assert np.max(np.abs(chord - plain)) < 1e-7 * np.max(np.abs(plain))
