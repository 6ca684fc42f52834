"""Near-threshold stability analysis (femshell.reference.near_threshold)."""

import numpy as np
import pytest

from femshell.reference.axisym import W_FIELD, delta_c_membrane, indentation_path, solve_unbounded
from femshell.reference.near_threshold import (critical_depth, is_stable, mode_forms,
                                     near_threshold_onset)

TAU, NU, L = 188.0, 0.3, 14.97  # the paper's default cap (p = 1 kPa)
DELTA_C_INF = 2.5196  # membrane threshold, femshell.reference.axisym.delta_c_membrane (paper: 2.5199)


def _polar_energy(state, fields, m, s, n_theta):
    """2D planform energy of W0 + s W1 cos, U0 + s U1 cos, s V1 sin, by theta quadrature.

    Written directly from EQ:err, EQ:ett, EQ:ert and the polar Laplacian / Hessian determinant,
    independently of the Fourier reduction in near_threshold.
    """
    mesh = state.mesh
    r = mesh.rho_q[..., None]
    y0 = mesh.evaluate(state.dofs)
    w0, a0, b0 = (y0[..., W_FIELD, k][..., None] for k in range(3))
    u0, p0 = y0[..., 1, 0][..., None], y0[..., 1, 1][..., None]
    (w1, a1, b1), (u1, p1), (v1, q1) = fields
    th = 2 * np.pi * np.arange(n_theta) / n_theta
    c, sn = np.cos(m * th), np.sin(m * th)
    W, Wr, Wrr = w0 + s * w1 * c, a0 + s * a1 * c, b0 + s * b1 * c
    Wt, Wtt, Wrt = -s * m * w1 * sn, -s * m**2 * w1 * c, -s * m * a1 * sn
    Ur, Urr, Urt = u0 + s * u1 * c, p0 + s * p1 * c, -s * m * u1 * sn
    Ut, Utr, Utt = s * v1 * sn, s * q1 * sn, s * m * v1 * c
    lap = Wrr + Wr / r + Wtt / r**2
    det = Wrr * (Wr / r + Wtt / r**2) - (Wrt / r - Wt / r**2) ** 2
    e_rr = Urr + 0.5 * Wr**2 + W
    e_tt = Ur / r + Utt / r + 0.5 * Wt**2 / r**2 + W
    e_rt = 0.5 * (Urt / r + Utr - Ut / r + Wr * Wt / r)
    ss = ((1 - NU) * (e_rr**2 + e_tt**2 + 2 * e_rt**2) + NU * (e_rr + e_tt) ** 2) / (1 - NU**2)
    dens = 0.5 * state.tau**-2 * (lap**2 - 2 * (1 - NU) * det) + 0.5 * ss - W
    return np.sum(mesh.dx * mesh.rho_q * dens.mean(axis=-1)) * 2 * np.pi


def test_mode_forms_match_2d_energy():
    # Q_m = d^2 Pi / ds^2 of the 2D energy along the mode; the 5-point stencil is exact for the
    # quartic Pi(s), so agreement is to round-off
    state = solve_unbounded(TAU, NU, 2.5, outer_radius=12.0)
    forms = mode_forms(state)
    rho, R = forms.mesh.rho, forms.mesh.rho[-1]
    # smooth perturbations vanishing with their slope at the pole and at R
    bump = rho**2 * (R - rho) ** 2 * np.exp(-rho)
    dbump = (2 * rho * (R - rho) ** 2 - 2 * rho**2 * (R - rho) - rho**2 * (R - rho) ** 2) \
        * np.exp(-rho)
    x = np.zeros(forms.mesh.n_dofs)
    n = np.arange(rho.size)
    for field, amp in ((0, 1.0), (1, 0.3), (2, -0.2)):
        x[forms.mesh.dof(n, field, 0)] = amp * bump
        x[forms.mesh.dof(n, field, 1)] = amp * dbump
    y = forms.mesh.evaluate(x)
    fields = [[y[..., f, k][..., None] for k in range(3 if f == 0 else 2)] for f in range(3)]
    for m in (3, 12):
        h = 0.1
        f = [_polar_energy(state, fields, m, k * h, 8 * m) for k in (-2, -1, 0, 1, 2)]
        second = (-f[0] + 16 * f[1] - 30 * f[2] + 16 * f[3] - f[4]) / (12 * h**2)
        assert abs(forms.quadratic(m, x) - second) < 1e-8 * abs(second)


def test_pressurized_state_is_stable():
    # sigma = I/2 everywhere: no wave number can be unstable
    state = solve_unbounded(TAU, NU, 0.0)
    assert np.all(is_stable(state, np.arange(2, 80)))


def test_m_nt_188_unbounded():
    # paper sec. 3: m_NT(188) = 18 (unbounded shell); delta_c above the membrane bound
    onset = near_threshold_onset(TAU, NU, delta_start=2.5, tol=1e-5)
    assert abs(onset.m_c - 18) <= 1
    assert onset.delta_c > DELTA_C_INF
    # onset is where definiteness is lost: stable just below, mode m_c unstable just above
    below, above = indentation_path([onset.delta_c - 1e-3, onset.delta_c + 1e-3], TAU, NU)
    assert np.all(is_stable(below, np.arange(2, 60)))
    assert not is_stable(above, onset.m_c)


@pytest.fixture(scope="module")
def default_cap_onset():
    return near_threshold_onset(TAU, NU, cap_radius=L, delta_start=2.4, tol=1e-5)


def test_default_cap_onset(default_cap_onset):
    # finite clamped cap L = 14.97: the NT mode lives at rho ~ 1, so the cap behaves like the
    # unbounded shell (the two onsets agree to 1e-2; measured 2.9940 vs 2.9982)
    cap = default_cap_onset
    assert abs(cap.m_c - 18) <= 1
    assert DELTA_C_INF < cap.delta_c < 3.1


def test_flat_punch_onset_default_cap(default_cap_onset):
    # the paper's ABAQUS punch: radius 5 mm = 0.0935 l_p.  Under a point load at delta = 3 the
    # shell at rho = a sits W(a) - W(0) = 0.33 above the tip; the punch pushes all of rho <= a
    # down by delta, so it acts like a point load ~0.3 deeper and wrinkles earlier, with the
    # same wave number (measured: 2.7427, m = 18, against 2.9940 for the point indenter)
    a = 5e-3 / np.sqrt(1e3 / (7e9 * 5e-5))
    flat = near_threshold_onset(TAU, NU, cap_radius=L, indenter="flat", punch_radius=a,
                                delta_start=2.4, tol=1e-5)
    point = default_cap_onset
    assert abs(flat.m_c - point.m_c) <= 1
    assert 0.1 < point.delta_c - flat.delta_c < 0.4


def test_bad_input_messages():
    with pytest.raises(ValueError, match="finite tau"):
        near_threshold_onset(np.inf)
    with pytest.raises(ValueError, match="m = 2"):
        near_threshold_onset(TAU, m_range=(1, 30))
    with pytest.raises(ValueError, match="m_range"):
        near_threshold_onset(TAU, m_range=(2, 10), delta_start=2.5)


@pytest.mark.slow
def test_m_nt_1888_unbounded():
    # paper sec. 3: m_NT(1888) = 70 (+-1: delta_c(m) is very flat near its minimum)
    onset = near_threshold_onset(1888.0, NU, delta_start=2.52, tol=1e-6)
    assert abs(onset.m_c - 70) <= 1
    flat = critical_depth(1888.0, [onset.m_c - 2, onset.m_c, onset.m_c + 2], delta_start=2.55)
    assert flat[1] < flat[0] and flat[1] < flat[2]
    assert np.ptp(flat) < 2e-3  # flat minimum


@pytest.mark.slow
def test_nt_scalings():
    # paper eqn NTscalings: m ~ tau^(2/3), delta_c - delta_c^inf ~ tau^(-2/3) as tau -> inf;
    # least-squares fit over tau = 100 ... 5000 (unbounded shell, point indenter).  Measured
    # exponents 0.59 and -0.71 over the whole range, local ones 0.64 and -0.68 at the top:
    # the fit tends to 2/3 from the pre-asymptotic side, so a window of 0.1.
    d_inf = delta_c_membrane(NU)
    taus = np.array([100.0, 316.0, 1000.0, 3162.0, 5000.0])
    onsets = [near_threshold_onset(t, NU, delta_start=2.52, tol=1e-7) for t in taus]
    m = np.array([o.m_c for o in onsets])
    excess = np.array([o.delta_c for o in onsets]) - d_inf
    p_m = np.polyfit(np.log(taus), np.log(m), 1)[0]
    p_d = np.polyfit(np.log(taus), np.log(excess), 1)[0]
    assert abs(p_m - 2 / 3) < 0.1
    assert abs(p_d + 2 / 3) < 0.1
    local = np.log(excess[-1] / excess[-2]) / np.log(taus[-1] / taus[-2])
    assert abs(local + 2 / 3) < abs(p_d + 2 / 3) + 0.02  # approaching -2/3
