"""Internal consistency of the paper's far- and near-threshold predictions (femshell.reference.theory).

Reference numbers are from reference/taffetani-vella-regimes-of-wrinkling.tex, sections 3, 5
and 6, and TAB:m_FFT_scaling; the "by hand" values are worked out in the module docstring of
femshell.reference.theory.
"""

import numpy as np
import pytest
from scipy.optimize import brentq

from femshell.reference import theory

DELTAS = np.array([5.0, 15.0, 33.0, 60.0, 1.0e4])  # the paper's FE depths, and a large one
TAUS = np.array([188.0, 944.0, 1888.0])            # the paper's FE pressures


def test_profile_derivatives_match_finite_differences():
    # exact polynomial derivatives of eqn:TFTprof vs central differences (error ~ h^2 W''')
    delta = 15.0
    rho = np.linspace(0.3, 4.0, 2001)
    h = rho[1] - rho[0]
    for k in (1, 2, 3):
        exact = theory.tension_field_profile(rho, delta, derivative=k)
        numeric = np.gradient(theory.tension_field_profile(rho, delta, derivative=k - 1), h)
        assert np.allclose(exact[1:-1], numeric[1:-1], rtol=0, atol=1e-6)


def test_profile_returns_flat_at_outer_edge():
    # eqn:TFTprof at xi = 1.19013 (edge of the wrinkled zone): by hand W0/delta = -3.6e-4,
    # W0'/delta^(1/2) = -1.2e-3, i.e. the base state meets the undisturbed shell, W0 = W0' = 0,
    # to the precision of the printed coefficients.
    for delta in DELTAS:
        edge = theory.wrinkled_zone(delta)[1]
        assert abs(theory.tension_field_profile(edge, delta) / delta) < 5e-4
        assert abs(theory.tension_field_profile(edge, delta, 1) / np.sqrt(delta)) < 2e-3
    # and W0(0) = -delta: the imposed indentation
    assert theory.tension_field_profile(0.0, 33.0) == pytest.approx(-33.0, rel=1e-15)


def test_curvature_stiffness_from_profile():
    # eqn:Kcurv with W0'' of eqn:TFTprof: (1 - W0'')^2 = (6 x 0.507)^2 rho^2/delta
    # = 9.2538 rho^2/delta
    # exactly, for every delta (the xi^2/2 term cancels the natural curvature); the paper's
    # 9.242 is 0.13 % lower (its cubic coefficient 0.507 is rounded from 0.50668).
    for delta in DELTAS:
        rho = np.linspace(0.1, 1.19 * np.sqrt(delta), 50)
        k_curv = theory.curvature_stiffness(theory.tension_field_profile(rho, delta, 2))
        ratio = k_curv / theory.curvature_stiffness_approx(rho, delta)
        assert np.allclose(ratio, (6 * 0.507) ** 2 / 9.242, rtol=1e-12)
        assert np.allclose(ratio, 1.0, rtol=1.5e-3)


def test_tension_stiffness_from_slaved_wrinkle_shape():
    # eqn:Ktens with sigma_rr0 = 1/(1 - W0'') (EQ:srr0) and W1 ~ rho (1.416 delta - rho^2)
    # gives 0.32873 delta^(1/2) rho^-3 (...)^2 (0.32873 = 1/(6 x 0.507)); paper: 0.329 (0.08 %).
    for delta in DELTAS:
        inner, outer = theory.wrinkled_zone(delta)
        rho = np.linspace(inner, 0.95 * outer, 40)
        sigma_rr0 = theory.tension_field_radial_stress(theory.tension_field_profile(rho, delta, 2))
        w1, w1_r = theory.tension_field_wrinkle_shape(rho, delta)
        general = theory.tension_stiffness(sigma_rr0, w1, w1_r)
        large = theory.tension_stiffness_large_depth(rho, delta)
        assert np.allclose(general / large, 1.0 / (6 * 0.507) / 0.329, rtol=1e-12)
        assert np.allclose(general / large, 1.0, rtol=1e-3)


def test_wrinkle_shape_vanishes_at_zone_edge():
    # W1 = 0 at rho = (1.416 delta)^(1/2) = 1.18996 delta^(1/2); paper's edge 1.19013 (1.4e-4)
    for delta in DELTAS:
        edge = np.sqrt(1.416 * delta)
        assert theory.tension_field_wrinkle_shape(edge, delta)[0] == pytest.approx(0, abs=1e-12)
        assert edge == pytest.approx(theory.wrinkled_zone(delta)[1], rel=2e-4)
    # normalized to a maximum of 1 where W1' = 0
    w1, w1_r = theory.tension_field_wrinkle_shape(np.sqrt(1.416 * 33.0 / 3), 33.0)
    assert w1 == pytest.approx(1.0, rel=1e-14) and w1_r == pytest.approx(0.0, abs=1e-14)


def test_tension_stiffness_edge_factor_limits():
    # the edge factor ((1.416d - 3r^2)/(1.416d - r^2))^2 = 1 - 4 r^2/(1.416 d) + O(r^4): the
    # approximation 0.329 d^(1/2) r^-3 is its rho -> 0 limit; it vanishes at r^2 = 1.416 d / 3
    delta = 60.0
    rho = 1e-3 * np.sqrt(delta)
    ratio = (theory.tension_stiffness_large_depth(rho, delta)
             / theory.tension_stiffness_approx(rho, delta))
    assert ratio == pytest.approx(1 - 4e-6 / 1.416, rel=1e-9)
    assert theory.tension_stiffness_large_depth(np.sqrt(1.416 * delta / 3), delta) == \
        pytest.approx(0.0, abs=1e-14)


def test_crossover_radius_balances_stiffnesses():
    # 9.242 r^2/d = 0.329 d^(1/2) r^-3  ->  r = (0.329/9.242)^(1/5) d^(3/10) = 0.51320 d^(3/10)
    for delta in DELTAS:
        root = brentq(lambda r: theory.curvature_stiffness_approx(r, delta)
                      - theory.tension_stiffness_approx(r, delta), 1e-3, 100.0, xtol=1e-14)
        assert theory.crossover_radius(delta) == pytest.approx(root, rel=5e-4)


def test_table_crossover_row_from_radial_law():
    # eqn:radialM at rho_bar = 0.513 d^(3/10): (2 x 9.242)^(1/4) 0.513^(3/2) = 0.7620 tau^1/2 d^1/5;
    # TAB:m_FFT_scaling row 2 prints 0.76 (0.3 %)
    for tau in TAUS:
        for delta in DELTAS:
            m = theory.radial_wave_number(theory.crossover_radius(delta), tau, delta)
            assert m == pytest.approx(theory.crossover_wave_number(tau, delta), rel=4e-3)


def test_table_tensional_and_curvature_rows_are_limits_of_radial_law():
    # rho << rho_bar: m -> 0.329^(1/4) = 0.7574 tau^1/2 d^1/8 rho^1/4 (table: 0.75, 1.0 %)
    # rho >> rho_bar: m -> 9.242^(1/4) = 1.7436 tau^1/2 d^-1/4 rho^3/2 (table: 1.73, 0.8 %)
    tau, delta = 188.0, 1.0e4
    rho_bar = theory.crossover_radius(delta)
    small, large = 1e-3 * rho_bar, 1e3 * rho_bar
    r_small = (theory.radial_wave_number(small, tau, delta)
               / theory.tensional_wave_number(small, tau, delta))
    r_large = (theory.radial_wave_number(large, tau, delta)
               / theory.curvature_wave_number(large, tau, delta))
    assert r_small == pytest.approx(0.329 ** 0.25 / 0.75, rel=1e-6)
    assert r_large == pytest.approx(9.242 ** 0.25 / 1.73, rel=1e-6)
    assert r_small == pytest.approx(1.0, abs=0.011)
    assert r_large == pytest.approx(1.0, abs=0.009)


def test_edge_wave_number_from_curvature_term():
    # curvature term alone at xi = 1.19: 9.242^(1/4) 1.19^(3/2) = 2.2634 tau^1/2 d^1/2 (paper 2.26);
    # EQ:FFT_normalization at xi = 1.19: 1.743 x 1.19^1.5 = 2.2627
    for tau in TAUS:
        for delta in DELTAS:
            rho = 1.19 * np.sqrt(delta)
            m = theory.local_wave_number(rho, tau, theory.curvature_stiffness_approx(rho, delta), 0)
            assert m == pytest.approx(theory.edge_wave_number(tau, delta), rel=2e-3)
            assert theory.universal_wave_number(1.19, tau, delta) == \
                pytest.approx(theory.edge_wave_number(tau, delta), rel=2e-3)


def test_fft_normalization_prefactor():
    # EQ:FFT_normalization's 1.743 is 9.242^(1/4) = 1.74358 (3e-4); the table's 1.73 is 0.8 % lower
    assert theory.FFT_NORMALIZATION == pytest.approx(9.242 ** 0.25, rel=5e-4)
    # universal_wave_number is the curvature row of eqn:radialM written in xi
    xi = np.linspace(0.2, 1.19, 11)
    for delta in DELTAS:
        m = theory.universal_wave_number(xi, 188.0, delta)
        rho = xi * np.sqrt(delta)
        ref = theory.local_wave_number(rho, 188.0, theory.curvature_stiffness_approx(rho, delta), 0)
        assert np.allclose(m, ref, rtol=5e-4)


def test_fft_normalization_physical_and_dimensionless_agree():
    # EQ:FFT_normalization in physical t/delta_dim equals the dimensionless form once
    # t/delta_dim = [12(1-nu^2)]^(1/2)/(tau delta): identity, to round-off
    xi = np.linspace(0.1, 1.19, 7)
    for nu in (0.0, 0.3, 0.5):
        for tau in TAUS:
            for delta in DELTAS:
                m = theory.universal_wave_number(xi, tau, delta)
                assert np.allclose(theory.normalize_wave_number(m, tau, delta, nu),
                                   theory.normalized_wave_number(xi, nu), rtol=1e-12)


def test_thickness_to_depth_ratio_from_si_units():
    # the paper's ABAQUS shell (section 4): E = 7 GPa, nu = 0.3, R = 1 m, t = 0.05 mm, p = 1 kPa;
    # tau = p R^2/(E t B)^(1/2) = 188.8 (paper: 188); delta = 5 -> delta_dim = 5 l_p^2/R = 14.29 mm;
    # t/delta_dim = 3.50e-3, computed here from the definitions, not from the helper's formula
    E, nu, R, t, p = 7e9, 0.3, 1.0, 5e-5, 1e3
    B = E * t ** 3 / (12 * (1 - nu ** 2))
    tau = p * R ** 2 / np.sqrt(E * t * B)
    l_p2 = p * R ** 3 / (E * t)
    delta = 5.0
    delta_dim = delta * l_p2 / R
    assert tau == pytest.approx(188.8, abs=0.05)
    assert theory.thickness_to_depth_ratio(tau, delta, nu) == pytest.approx(t / delta_dim,
                                                                            rel=1e-12)
    assert t / delta_dim == pytest.approx(3.50e-3, rel=1e-3)


def test_wrinkled_zone_orders_the_regions():
    # section 6: for delta >> 1 the crossover rho_bar lies inside 1.17 d^-1/2 <= rho <= 1.19 d^1/2
    for delta in DELTAS:
        inner, outer = theory.wrinkled_zone(delta)
        assert inner < theory.crossover_radius(delta) < outer
    inner, outer = theory.wrinkled_zone(4.0)
    assert (inner, outer) == pytest.approx((0.585, 2.38026), rel=1e-12)  # 1.17/2, 1.19013 x 2


def test_near_threshold_scalings():
    # eqn:NTscalings: log-slopes 2/3 and -2/3 (delta_c - delta_c^inf), prefactor calibrated on
    # the published m_NT(1888) = 70 reproduces it
    prefactor = theory.M_NT_1888 / 1888.0 ** (2 / 3)
    assert theory.near_threshold_wave_number(1888.0, prefactor) == pytest.approx(70.0, rel=1e-12)
    tau = np.array([1e3, 1e4])
    m = theory.near_threshold_wave_number(tau, prefactor)
    assert np.log(m[1] / m[0]) / np.log(10.0) == pytest.approx(2 / 3, rel=1e-12)
    excess = theory.near_threshold_critical_depth(tau, 1.0) - theory.DELTA_C_INF
    assert np.log(excess[1] / excess[0]) / np.log(10.0) == pytest.approx(-2 / 3, rel=1e-9)
    assert theory.near_threshold_critical_depth(1e12, 1.0) == pytest.approx(2.5199, abs=1e-7)
    # the published pair is pre-asymptotic: local exponent ln(70/18)/ln(1888/188) = 0.589 < 2/3,
    # so the tau^(2/3) law calibrated at 1888 under-predicts m_NT(188) = 18 (gives 15.0)
    assert theory.near_threshold_wave_number(188.0, prefactor) == pytest.approx(15.04, abs=0.01)


def test_local_law_with_given_stiffnesses():
    # eqn:localMlaw by hand: tau = 16, rho = 2, K = 81 -> m = 4 x 2 x 3 = 24
    assert theory.local_wave_number(2.0, 16.0, 60.0, 21.0) == pytest.approx(24.0, rel=1e-14)
    assert theory.curvature_stiffness(-2.0) == 9.0            # (1 - (-2))^2
    assert theory.tension_stiffness(2.0, 0.5, 1.5) == 18.0    # 2 x (1.5/0.5)^2
    assert theory.tension_field_radial_stress(-1.0) == 0.5    # 1/(1 - (-1))


@pytest.mark.parametrize("call, match", [
    (lambda: theory.radial_wave_number(1.0, -188.0, 5.0), "tau must be > 0"),
    (lambda: theory.radial_wave_number(1.0, 188.0, 0.0), "delta must be > 0"),
    (lambda: theory.tension_field_profile(-1.0, 5.0), "rho must be >= 0"),
    (lambda: theory.tension_field_profile(1.0, 5.0, derivative=4), "derivative must be"),
    (lambda: theory.normalized_wave_number(0.5, 0.7), "Poisson ratio"),
    (lambda: theory.tension_stiffness(1.0, 0.0, 1.0), "W1 must be nonzero"),
    (lambda: theory.local_wave_number(1.0, 188.0, -1.0, 0.0), "K_curv \\+ K_tens"),
])
def test_bad_arguments_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()
