"""femshell.post.fields.base_state: azimuthal means and wrinkle amplitude on rings, the inputs of
the paper's local law (eqn:localMlaw) evaluated on femshell's own state."""

import numpy as np
import pytest

from femshell.fem.mesh import polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.post.fields import base_state

from conftest import vertex_deflection_dofs


def test_base_state_of_a_known_wrinkled_field():
    """W = 0.3 rho^2 + 0.01 rho cos(4 theta) set at the vertices of a 10k-triangle cap (128
    sectors, radial spacing 0.1 on rho <= 1.5), rings 0.5 ... 1.5 at the mesh spacing: W0 =
    0.3 rho^2, W0'' = 0.6, W1 = 0.01 rho, W1' = 0.01.  Measured errors (the P1 interpolant of
    the vertex values): 0.37 %, 0.0027, 0.30 %, 0.51 %; the bounds are ~2-4x those.  (Rings at
    half the mesh spacing need a wider window: 0.054 in W0'' with 5 rings, 0.021 with 7.)"""
    model = ShellModel(polar_mesh(recipe_for(5.0, 32, delta_max=1.0, tau=20.0)), 20.0, 0.3)
    x = np.zeros(model.n_dofs)
    px, py = model.mesh.p
    rho_v, theta_v = np.hypot(px, py), np.arctan2(py, px)
    x[vertex_deflection_dofs(model)] = 0.3 * rho_v ** 2 + 0.01 * rho_v * np.cos(4 * theta_v)
    rho = np.linspace(0.5, 1.5, 11)
    b = base_state(model, x, rho)
    assert np.allclose(b["rho"], rho)
    assert np.abs(b["W0"] / (0.3 * rho ** 2) - 1).max() < 1e-2
    assert np.abs(b["W0_rr"] - 0.6).max() < 1e-2
    assert np.abs(b["W1"] / (0.01 * rho) - 1).max() < 1e-2
    assert np.abs(b["W1_r"] / 0.01 - 1).max() < 2e-2


def test_base_state_stresses_of_the_pressurized_cap(tiny):
    """The pressurized cap's interior is the membrane sphere, sigma_rr = sigma_tt = p R / 2 = 0.5
    (units p R): within 1 % on rho <= 1.5 of the tiny cap (radius 5, tau = 20; measured
    0.499-0.498), no wrinkle amplitude to speak of (W1 < 1e-4 there; measured <= 5e-5)."""
    model, _, x_p = tiny
    b = base_state(model, x_p, np.linspace(0.5, 1.5, 11))
    assert np.abs(b["sigma_rr0"] / 0.5 - 1).max() < 1e-2
    assert np.abs(b["sigma_tt0"] / 0.5 - 1).max() < 1e-2
    assert b["W1"].max() < 1e-4


def test_base_state_rejects_unequal_ring_spacing(tiny):
    model, _, x_p = tiny
    with pytest.raises(ValueError, match="equally spaced"):
        base_state(model, x_p, [0.5, 0.6, 0.8, 0.9, 1.0])
    with pytest.raises(ValueError, match="window"):
        base_state(model, x_p, [0.5, 0.6, 0.7], window=5)
