"""Axisymmetric FvK shallow shell (femshell.reference.axisym): physics checks and convergence."""

import numpy as np
import pytest

from femshell.reference import axisym
from femshell.reference.axisym import (delta_c_membrane, force_from_vertical_balance, indentation_path,
                             pressurized_deflection, solve_cap, solve_membrane, solve_unbounded,
                             stress_profiles)

# the paper's default ABAQUS cap: E = 7 GPa, R = 1 m, t = 0.05 mm, 2L = 1.6 m, p = 1 kPa
TAU, NU, L = 188.0, 0.3, 14.97


@pytest.fixture(scope="module")
def default_path():
    return indentation_path([0.0, 1.0, 2.0, 5.0], TAU, NU, L)


def test_pressurized_flat_state_is_laplace_tension():
    # exact: uniform W0 = (1-nu)/2, U = 0 gives sigma = I/2 (Laplace's law), to round-off
    s = solve_unbounded(TAU, NU, 0.0)
    assert np.allclose(s.W, pressurized_deflection(NU), atol=1e-14)
    assert np.allclose(s.sigma_rr, 0.5, atol=1e-14)
    assert np.allclose(s.sigma_tt, 0.5, atol=1e-14)


def test_pressurized_clamped_cap_interior(default_path):
    # away from the clamped edge: sigma = I/2 and W = (1-nu)/2 + c with U = -c rho, the same c
    # measured two independent ways (deflection offset and radial contraction).  The edge zone
    # decays over ~1.3 l_p (sigma_tt - 1/2 ~ 4e-4 at 5 l_p from the edge), hence L - 10.
    s = default_path[0]
    inner = (s.rho > 0.0) & (s.rho < L - 10.0)
    assert np.max(np.abs(s.sigma_rr[inner] - 0.5)) < 1e-6
    assert np.max(np.abs(s.sigma_tt[inner] - 0.5)) < 1e-6
    c_from_W = s.W[inner] - pressurized_deflection(NU)
    c_from_U = -s.U[inner] / s.rho[inner]
    assert np.ptp(c_from_W) < 1e-6 and np.ptp(c_from_U) < 1e-6
    assert abs(np.mean(c_from_W) - np.mean(c_from_U)) < 1e-6
    # the edge's nonlinear boundary layer contracts the cap: c > 0, a few percent of W0
    assert 0.005 < np.mean(c_from_U) < 0.1
    # the clamped edge itself
    assert abs(s.W[-1]) < 1e-14 and abs(s.dW[-1]) < 1e-14 and abs(s.U[-1]) < 1e-14


def test_force_is_energy_derivative(default_path):
    # F = dPi/d delta: Simpson's rule on F over [d - h, d + h] equals the energy difference
    h = 0.02
    path = indentation_path([1 - h, 1, 1 + h, 5 - h, 5, 5 + h], TAU, NU, L)
    for lo, mid, hi in (path[:3], path[3:]):
        work = h / 3 * (lo.force + 4 * mid.force + hi.force)
        assert abs((hi.energy - lo.energy) - work) < 1e-7 * abs(work)


def test_force_from_vertical_balance(default_path):
    # the first integral of the vertical balance (stress profiles only) gives the same force
    for s in default_path[1:]:
        for r1, r2 in ((0.5, 2.0), (2.0, 6.0)):
            assert abs(force_from_vertical_balance(s, r1, r2) - s.force) < 1e-8 * s.force
    # and positive, increasing forces (indentation stiffens the pressurized cap)
    forces = [s.force for s in default_path[1:]]
    assert 0 < forces[0] < forces[1] < forces[2]


def test_converged_to_1e8():
    # self-convergence: halving every mesh spacing changes W_p(0) and F by < 1e-8 (relative),
    # and the changes shrink at (at least) third order -- cubic Hermite elements
    runs = [indentation_path([0.0, 1.0], TAU, NU, L, refine=r) for r in (0.5, 1.0, 2.0)]
    pole = np.array([p.W[0] for p, _ in runs])
    force = np.array([f.force for _, f in runs])
    assert abs(pole[2] - pole[1]) < 1e-8 * abs(pole[2])
    assert abs(force[2] - force[1]) < 1e-8 * force[2]
    rate = np.log2(abs(force[1] - force[0]) / abs(force[2] - force[1]))
    assert rate > 2.5


def test_unbounded_truncation_radius_is_irrelevant():
    # the exterior is represented exactly for U (Lame) and W decays exponentially
    a = solve_unbounded(TAU, NU, 2.0, outer_radius=20.0)
    b = solve_unbounded(TAU, NU, 2.0, outer_radius=30.0)
    assert abs(a.force - b.force) < 1e-9 * b.force
    r = np.linspace(0.1, 5.0, 50)
    assert np.max(np.abs(a.hoop_stress(r) - b.hoop_stress(r))) < 1e-7
    # far field: W back to the pressurized state, stresses to 1/2
    assert abs(b.deflection(15.0) - pressurized_deflection(NU)) < 1e-6
    assert abs(b.radial_stress(15.0) - 0.5) < 2e-3 and abs(b.hoop_stress(15.0) - 0.5) < 2e-3


def test_delta_c_membrane():
    # paper sec. 2c: delta_c^inf ~ 2.5199 (independent shooting: 2.5196); 3 s.f.
    d = delta_c_membrane(0.3)
    assert round(d, 2) == 2.52
    # just below / above: hoop stress positive / negative somewhere
    assert solve_membrane(0.3, d - 0.05).sigma_tt.min() > 0
    assert solve_membrane(0.3, d + 0.05).sigma_tt.min() < 0


def test_compressive_band_at_delta_4():
    # paper fig. stressprofs: at delta = 4 the hoop stress is compressive for 0.5 <~ rho <~ 1.3,
    # and the stresses approach the membrane limit as tau grows
    rho, prof = stress_profiles(4.0, taus=(100.0, 1000.0, np.inf), n_points=301, refine=0.5)
    for tau, (s_rr, s_tt) in prof.items():
        neg = rho[s_tt < 0]
        assert 0.4 < neg.min() < 0.6 and 1.15 < neg.max() < 1.4, tau
        assert np.all(s_rr > 0)
    far = rho > 0.2
    gap = [np.max(np.abs(prof[t][1][far] - prof[np.inf][1][far])) for t in (100.0, 1000.0)]
    assert gap[1] < gap[0] < 0.05


def test_flat_punch():
    # a flat punch is a rigid shift of the pressurized state on rho <= a; F = dPi/d delta holds,
    # and a wider punch needs more force than a point at the same depth
    a = 0.1
    h = 0.02
    lo, mid, hi = indentation_path([2 - h, 2, 2 + h], TAU, NU, L, indenter="flat",
                                   punch_radius=a)
    work = h / 3 * (lo.force + 4 * mid.force + hi.force)
    assert abs((hi.energy - lo.energy) - work) < 1e-7 * work
    on = mid.rho <= a
    assert np.allclose(mid.W[on], mid.mesh.spline(mid.dofs, 0)(0.0), atol=1e-3)
    point = solve_cap(TAU, NU, L, 2.0)
    assert mid.force > point.force
    assert abs(force_from_vertical_balance(mid, 0.5, 2.0) - mid.force) < 1e-7 * mid.force


@pytest.mark.parametrize("tau, cap", [(944.0, 6.69), (1888.0, 4.73)])
def test_stiffer_pressures_solve_to_delta_5(tau, cap):
    # the paper's p = 5 and 10 kPa caps (same shell); the solver converges to delta = 5
    s = solve_cap(tau, NU, cap, 5.0)
    assert s.force > 0
    assert abs(force_from_vertical_balance(s, 0.5, 2.0) - s.force) < 1e-7 * s.force


@pytest.mark.slow
def test_tau_1e4_converged():
    # tau = 1e4: the bending layers are ~1e-4 wide; still converged to 1e-8 under refinement
    a = solve_unbounded(1e4, NU, 4.0, refine=1.0)
    b = solve_unbounded(1e4, NU, 4.0, refine=2.0)
    assert abs(a.force - b.force) < 1e-8 * b.force


def test_bad_input_messages():
    with pytest.raises(ValueError, match="punch_radius"):
        solve_cap(TAU, NU, L, 1.0, indenter="flat")
    with pytest.raises(ValueError, match="indenter"):
        solve_cap(TAU, NU, L, 1.0, indenter="ball")
    with pytest.raises(ValueError, match="nu"):
        solve_cap(TAU, 0.7, L, 1.0)
    with pytest.raises(ValueError, match="increasing"):
        indentation_path([2.0, 1.0], TAU, NU, L)
    with pytest.raises(ValueError, match="tau"):
        axisym.solve_unbounded(-1.0, NU, 1.0)
