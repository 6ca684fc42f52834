"""Linear plates through the model's own terms: convergence rates against exact solutions.

Clamped unit disk (``skfem.MeshTri.init_circle``: the boundary vertices lie on the circle, so the
polygonal domain limits the rates):

* bending only, ``τ^-2 Δ²W = 1``: exact ``W = τ² (a² - r²)² / 64``;
* pre-tensioned, ``τ^-2 Δ²W - T ΔW = 1`` with ``T = 1/2``: exact
  ``W = (1 - r²)/(4T) - [I0(k) - I0(kr)] / (2 T k I1(k))``, ``k = τ T^{1/2}``.

The tension term is the model's geometric stiffness of the pre-stress ``T I`` acting on ``ΠW``
(P1 vertex interpolant, modified Morley) or on the Argyris field.  Errors are relative L2 errors of
the Morley / Argyris field itself, integrated with an order-6 rule.

The rate windows and error bounds bracket the errors against these exact solutions on these
meshes (the table of measured errors is in docs/history/fem-and-post.md).  At tau = 100 the edge
layer (width 1/k = 0.014) is not resolved by uniform meshes: the Morley error there is tested as
"decreasing" only.
"""

import numpy as np
import pytest
from scipy.special import ive
from skfem import Basis, Functional, MeshTri

from femshell.fem.model import ShellModel, prestressed_plate


def clamped_plate_deflection(x, tau, a=1.0):
    """Exact ``τ^-2 Δ²W = 1`` on the clamped disk of radius ``a``."""
    r2 = x[0] ** 2 + x[1] ** 2
    return tau ** 2 * (a ** 2 - r2) ** 2 / 64.0


def pretensioned_plate_deflection(x, tau, tension=0.5):
    """Exact ``τ^-2 Δ²W - T ΔW = 1`` on the clamped unit disk (scaled Bessel: no overflow)."""
    r = np.sqrt(x[0] ** 2 + x[1] ** 2)
    k = tau * np.sqrt(tension)
    bessel = (ive(0, k) - ive(0, k * r) * np.exp(k * (r - 1.0))) / ive(1, k)
    return (1.0 - r ** 2) / (4.0 * tension) - bessel / (2.0 * tension * k)


@Functional
def _squared_difference(w):
    return (w.wh - w.exact) ** 2


@Functional
def _squared(w):
    return w.exact ** 2


def relative_l2_error(model, x, exact):
    """``‖W_h - W‖ / ‖W‖`` of the deflection element's field, order-6 quadrature."""
    basis = Basis(model.mesh, model.deflection_basis.elem, intorder=6)
    wh = basis.interpolate(x[model.deflection_dofs])
    ex = exact(np.asarray(basis.global_coordinates()))
    return np.sqrt(_squared_difference.assemble(basis, wh=wh, exact=ex)
                   / _squared.assemble(basis, exact=ex))


def plate_errors(element, levels, tau, tension):
    """Relative L2 errors and mesh sizes over ``init_circle(level)`` refinements."""
    if tension == 0.0:
        def exact(p):
            return clamped_plate_deflection(p, tau)
    else:
        def exact(p):
            return pretensioned_plate_deflection(p, tau, tension)
    errors, sizes = [], []
    for level in levels:
        mesh = MeshTri.init_circle(level)
        model = ShellModel(mesh, tau=tau, nu=0.3, element=element)
        x = prestressed_plate(model, model.clamped_edge(), tension=tension)
        errors.append(relative_l2_error(model, x, exact))
        sizes.append(mesh.param())
    return np.array(errors), np.array(sizes)


def fitted_rate(errors, sizes):
    """Least-squares slope of log(error) against log(h)."""
    return np.polyfit(np.log(sizes), np.log(errors), 1)[0]


# (element, levels, tau, T, rate window, finest-error bound); windows bracket the measured rates
CASES = [
    ("morley", [2, 3, 4, 5], 1.0, 0.0, (1.8, 2.3), 1e-2),
    ("argyris", [1, 2, 3], 1.0, 0.0, (1.8, 2.6), 1.5e-2),
    ("morley", [2, 3, 4, 5], 1.0, 0.5, (1.8, 2.3), 1e-2),
    ("argyris", [1, 2, 3], 1.0, 0.5, (1.8, 2.6), 1.5e-2),
    ("argyris", [1, 2, 3], 100.0, 0.5, (1.7, 2.5), 1e-2),
    ("morley", [2, 3, 4, 5], 1e4, 0.5, (1.3, 1.8), 5e-3),
]


@pytest.mark.parametrize("element, levels, tau, tension, window, finest", CASES)
def test_plate_convergence_rate(element, levels, tau, tension, window, finest):
    errors, sizes = plate_errors(element, levels, tau, tension)
    rate = fitted_rate(errors, sizes)
    print(f"{element} tau={tau:g} T={tension:g}: errors {errors}, rate {rate:.2f}")
    assert window[0] <= rate <= window[1]
    assert errors[-1] < finest


def test_morley_tension_dominated_error_decreases():
    """tau = 100: pre-asymptotic on uniform meshes (edge layer 1/k = 0.014), but the modified
    Morley error keeps falling (plain Morley stalls near 12% at tau = 200) and stays below 5%."""
    errors, _ = plate_errors("morley", [3, 4, 5], 100.0, 0.5)
    assert np.all(np.diff(errors) < 0)
    assert errors[-1] < 0.03


def test_argyris_tension_dominated_converges():
    """tau = 1e4, Argyris: L2 rate about 1.1 (the unresolved edge layer); 1.2% on level 4."""
    errors, sizes = plate_errors("argyris", [2, 3, 4], 1e4, 0.5)
    assert 0.8 <= fitted_rate(errors, sizes) <= 1.6
    assert errors[-1] < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("tau, finest", [(1.0, 6e-4), (100.0, 5e-3), (1e4, 8e-4)])
def test_morley_pretensioned_fine_meshes(tau, finest):
    """Levels 4-7 (up to 65k triangles): the error against the exact solution falls; the bounds
    sit above the finest measured errors (docs/history/fem-and-post.md)."""
    errors, sizes = plate_errors("morley", [4, 5, 6, 7], tau, 0.5)
    assert np.all(np.diff(errors) < 0)
    assert errors[-1] < finest
    if tau == 1.0:
        assert 1.9 <= fitted_rate(errors, sizes) <= 2.1


@pytest.mark.slow
@pytest.mark.parametrize("tau, window, finest", [(1.0, (2.0, 2.4), 8e-4),
                                                 (100.0, (1.8, 2.4), 6e-4),
                                                 (1e4, (0.9, 1.4), 7e-3)])
def test_fast_argyris_pretensioned_fine_meshes(tau, window, finest):
    """femshell's reference-mapped Argyris, levels 2-5: windows and bounds bracket the measured
    rates and finest errors against the exact solution (docs/history/fem-and-post.md)."""
    argyris = pytest.importorskip("femshell.fem.argyris")
    errors, sizes = plate_errors(argyris.ElementTriArgyrisAffine(), [2, 3, 4, 5], tau, 0.5)
    assert window[0] <= fitted_rate(errors, sizes) <= window[1]
    assert errors[-1] < finest
