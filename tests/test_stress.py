"""Principal, fiber and polar stresses (femshell.fem.stress)."""

import numpy as np
import pytest

from femshell.fem import stress


def _random_tensors(shape, seed=0):
    rng = np.random.default_rng(seed)
    sxx, syy, sxy = rng.standard_normal((3,) + shape)
    return sxx, syy, sxy


def test_principal_stresses_match_eigvalsh():
    # exact reference: numpy.linalg.eigvalsh of the 2x2 tensors (ascending)
    sxx, syy, sxy = _random_tensors((6, 7, 5))
    s_max, s_min = stress.principal_stresses(sxx, syy, sxy)
    tensors = np.stack([np.stack([sxx, sxy], -1), np.stack([sxy, syy], -1)], -2)
    eig = np.linalg.eigvalsh(tensors)
    assert s_min.shape == (6, 7, 5)
    assert np.allclose(s_min, eig[..., 0], rtol=0, atol=1e-13)
    assert np.allclose(s_max, eig[..., 1], rtol=0, atol=1e-13)


def test_principal_stresses_near_isotropic():
    # sxx = 1, syy = 1 + 2e, sxy = e: exact eigenvalues 1 + e (1 ± 2^(1/2)), by hand;
    # the spread 2 e 2^(1/2) is recovered to round-off of the mean (1e-16), down to e = 1e-12
    for eps in (1e-4, 1e-8, 1e-12):
        s_max, s_min = stress.principal_stresses(1.0, 1.0 + 2 * eps, eps)
        assert s_max - s_min == pytest.approx(2 * np.sqrt(2) * eps, rel=1e-3)
        assert s_min == pytest.approx(1 + eps * (1 - np.sqrt(2)), abs=4e-16)
    # exactly isotropic: equal eigenvalues, direction along y by convention
    assert stress.principal_stresses(0.5, 0.5, 0.0) == (0.5, 0.5)
    assert stress.principal_angle(0.5, 0.5, 0.0) == pytest.approx(np.pi / 2)


def test_minimum_principal_direction_is_eigenvector():
    # sigma n = sigma_min n, |n| = 1, angle in (-pi/2, pi/2]
    sxx, syy, sxy = _random_tensors((200,), seed=1)
    n = stress.minimum_principal_direction(sxx, syy, sxy)
    s_min = stress.principal_stresses(sxx, syy, sxy)[1]
    residual = np.array([sxx * n[0] + sxy * n[1], sxy * n[0] + syy * n[1]]) - s_min * n
    assert n.shape == (2, 200)
    assert np.allclose(np.hypot(*n), 1.0, atol=1e-15)
    assert np.max(np.abs(residual)) < 1e-13
    phi = stress.principal_angle(sxx, syy, sxy)
    assert np.all((phi > -np.pi / 2) & (phi <= np.pi / 2))
    # uniaxial compression along x: sigma_min along x (angle 0); along y: angle pi/2
    assert stress.principal_angle(-1.0, 0.0, 0.0) == pytest.approx(0.0)
    assert stress.principal_angle(0.0, -1.0, 0.0) == pytest.approx(np.pi / 2)


def test_bending_stress_matches_plate_theory_in_si_units():
    # Kirchhoff plate: sigma(z) = -E z/(1-nu^2) [(1-nu) kappa + nu tr(kappa) I],
    # kappa = grad grad w, z along +w; on the top face z = +t/2, as a resultant (times t) in units of p R.
    # The paper's shell (section 4): E = 7 GPa, nu = 0.3, R = 1 m, t = 0.05 mm, p = 1 kPa.
    E, nu, R, t, p = 7e9, 0.3, 1.0, 5e-5, 1e3
    B = E * t ** 3 / (12 * (1 - nu ** 2))
    tau = p * R ** 2 / np.sqrt(E * t * B)
    l_p = np.sqrt(p * R ** 3 / (E * t))
    rng = np.random.default_rng(2)
    kappa = rng.standard_normal((3, 10)) * 1e-2          # (w_xx, w_yy, w_xy) in 1/m
    tr = kappa[0] + kappa[1]
    z = t / 2
    sigma_si = -E * z / (1 - nu ** 2) * np.array([(1 - nu) * kappa[0] + nu * tr,
                                                   (1 - nu) * kappa[1] + nu * tr,
                                                   (1 - nu) * kappa[2]])
    expected = t * sigma_si / (p * R)
    hess_W = kappa * R                     # W = R w / l_p^2, rho = r / l_p  ->  W_rr = R w_rr
    got = stress.bending_stress(hess_W, tau, nu)
    assert np.allclose(got, expected, rtol=1e-12, atol=0)
    # a bowl w = x^2/2 (kappa_xx > 0) has its top (outer) face in compression
    bowl = stress.fiber_stress(np.zeros(3), np.array([1.0, 0.0, 0.0]), "top", tau, nu)
    assert bowl[0] < 0 and bowl[1] < 0


def test_fiber_stresses_average_to_membrane():
    # top = sigma + b, bottom = sigma - b (b: top bending stress), mean = mid-surface stress
    sigma = np.array(_random_tensors((4, 3), seed=3))
    hess = np.array(_random_tensors((4, 3), seed=4))
    tau, nu = 188.0, 0.3
    top = stress.fiber_stress(sigma, hess, "top", tau, nu)
    bottom = stress.fiber_stress(sigma, hess, "bottom", tau, nu)
    mid = stress.fiber_stress(sigma, fiber="mid")
    assert np.allclose(0.5 * (top + bottom), mid, atol=1e-15)
    assert np.allclose(0.5 * (top - bottom), stress.bending_stress(hess, tau, nu), atol=1e-15)
    # scale sqrt(3)/(tau sqrt(1-nu^2)) by hand for nu = 0, W = x^2/2: b_xx = -sqrt(3)/tau
    b = stress.bending_stress(np.array([1.0, 0.0, 0.0]), 100.0, 0.0)
    assert b == pytest.approx([-np.sqrt(3) / 100, 0.0, 0.0], abs=1e-16)


def test_tensor_and_component_layouts_agree():
    # (2, 2, ...) as skfem's dd()/sym_grad() give it, or (3, ...) components
    sxx, syy, sxy = _random_tensors((5, 4), seed=5)
    wxx, wyy, wxy = _random_tensors((5, 4), seed=6)
    tensor = np.array([[sxx, sxy], [sxy, syy]])
    hess = np.array([[wxx, wxy], [wxy, wyy]])
    for fiber in ("mid", "top", "bottom"):
        a = stress.minimum_principal_stress(tensor, hess, fiber, 188.0, 0.3)
        b = stress.minimum_principal_stress(np.array([sxx, syy, sxy]),
                                            np.array([wxx, wyy, wxy]), fiber, 188.0, 0.3)
        assert a.shape == (5, 4)
        assert np.array_equal(a, b)
    assert np.array_equal(stress.minimum_principal_stress(tensor),
                          stress.principal_stresses(sxx, syy, sxy)[1])


def test_polar_components():
    rng = np.random.default_rng(7)
    x, y = rng.standard_normal((2, 50))
    theta = np.arctan2(y, x)
    # a field given in polar components, rotated to Cartesian by hand, comes back exactly
    s_rr, s_tt, s_rt = rng.standard_normal((3, 50))
    c, s = np.cos(theta), np.sin(theta)
    sxx = s_rr * c ** 2 + s_tt * s ** 2 - 2 * s_rt * s * c
    syy = s_rr * s ** 2 + s_tt * c ** 2 + 2 * s_rt * s * c
    sxy = (s_rr - s_tt) * s * c + s_rt * (c ** 2 - s ** 2)
    got = stress.polar_components(sxx, syy, sxy, x, y)
    assert np.allclose(got, (s_rr, s_tt, s_rt), atol=1e-13)
    sigma = np.array([sxx, syy, sxy])
    assert np.allclose(stress.hoop_stress(sigma, x, y), s_tt, atol=1e-13)
    assert np.allclose(stress.radial_stress(sigma, x, y), s_rr, atol=1e-13)
    # uniaxial sigma_xx = 1: radial on the x axis, hoop on the y axis
    assert stress.radial_stress(np.array([1.0, 0.0, 0.0]), 2.0, 0.0) == pytest.approx(1.0)
    assert stress.hoop_stress(np.array([1.0, 0.0, 0.0]), 0.0, 2.0) == pytest.approx(1.0)


@pytest.mark.parametrize("call, match", [
    (lambda: stress.minimum_principal_stress(np.zeros(3), fiber="top", tau=1.0, nu=0.3),
     "needs hess_w"),
    (lambda: stress.minimum_principal_stress(np.zeros(3), np.zeros(3), "top"), "need tau and nu"),
    (lambda: stress.minimum_principal_stress(np.zeros(3), fiber="middle"), "fiber must be"),
    (lambda: stress.minimum_principal_stress(np.zeros((4, 5))), "must have shape"),
    (lambda: stress.bending_stress(np.zeros(3), -1.0, 0.3), "tau must be > 0"),
    (lambda: stress.bending_stress(np.zeros(3), 1.0, 0.7), "nu must satisfy"),
])
def test_bad_arguments_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()
