"""From a converged state to what a user looks at: P1 point fields and wrinkle counts.

Post-processing reads states; it never drives a run.  The fields are the L2 projections onto P1 of
the membrane stress and of the Hessian of ``W`` (:meth:`femshell.model.ShellModel.nodal_membrane_stress`,
:meth:`~femshell.model.ShellModel.nodal_hessian`), combined into fiber stresses and principal
values by :mod:`femshell.stress`.
"""

from __future__ import annotations

import numpy as np

from .stress import (fiber_stress, minimum_principal_direction, minimum_principal_stress,
                     polar_components)
from .wrinkles import WrinkleCount, count_wrinkles, nearest_node_sampler

__all__ = ["point_fields", "mps_sampler", "wrinkle_radii", "wrinkles_of_state"]

FIBERS = ("mid", "top", "bottom")


def point_fields(model, x, fiber: str = "mid") -> dict[str, np.ndarray]:
    r"""P1 point data of the state ``x`` for VTK output and plots.

    Returns
    -------
    dict
        ``W`` (n,), ``U`` (n, 2), ``sigma`` (n, 3) membrane ``(xx, yy, xy)``, ``sigma_rr`` and
        ``sigma_tt`` (n,) polar components, ``mps_mid``, ``mps_top``, ``mps_bottom`` (n,) the
        minimum principal stress on the mid-surface and the two faces, ``mps`` (n,) the one of the
        chosen ``fiber``, and ``mps_direction`` (n, 2) its direction; all dimensionless (stresses
        in units of ``p R``).
    """
    if fiber not in FIBERS:
        raise ValueError(f"fiber={fiber!r} is not one of {FIBERS}")
    px, py = model.mesh.p
    sigma = model.nodal_membrane_stress(x)
    hess = model.nodal_hessian(x)
    out = {"W": model.nodal_deflection(x), "U": model.nodal_displacement(x).T, "sigma": sigma.T}
    srr, stt, _ = polar_components(sigma[0], sigma[1], sigma[2], px, py)
    out["sigma_rr"], out["sigma_tt"] = srr, stt
    for f in FIBERS:
        out[f"mps_{f}"] = minimum_principal_stress(sigma, hess, fiber=f, tau=model.tau,
                                                   nu=model.nu)
    out["mps"] = out[f"mps_{fiber}"]
    s = fiber_stress(sigma, hess, fiber=fiber, tau=model.tau, nu=model.nu)
    out["mps_direction"] = np.asarray(minimum_principal_direction(s[0], s[1], s[2])).T
    return out


def mps_sampler(model, x, fiber: str = "mid", sampling: str = "fe"):
    r"""A sampler ``f(x, y)`` of the minimum principal stress, for :func:`count_wrinkles`.

    ``sampling="fe"`` evaluates the P1-projected stress and Hessian at the points by linear
    interpolation in the containing triangle (the P1 finite element field); ``"nearest"`` takes the value of the
    nearest vertex, as the paper did with MATLAB's ``griddata(..., 'nearest')`` on ABAQUS nodes.
    """
    if sampling == "nearest":
        return nearest_node_sampler(model.mesh.p, point_fields(model, x, fiber)["mps"])
    if sampling != "fe":
        raise ValueError(f"sampling={sampling!r} is not 'fe' or 'nearest'")
    # P1 interpolation of the projected stress and Hessian inside the containing triangle
    # (matplotlib's trapezoid-map triangle finder is robust on the polar mesh's long elements)
    import matplotlib.tri as mtri

    tri = mtri.Triangulation(model.mesh.p[0], model.mesh.p[1], model.mesh.t.T)
    sigma, hess = model.nodal_membrane_stress(x), model.nodal_hessian(x)
    interpolators = [mtri.LinearTriInterpolator(tri, c) for c in (*sigma, *hess)]

    def sample(px, py):
        values = np.array([np.ma.filled(f(px, py), np.nan) for f in interpolators])
        return minimum_principal_stress(values[:3], values[3:], fiber=fiber, tau=model.tau,
                                        nu=model.nu)

    return sample


def wrinkle_radii(delta: float, cap_radius: float, n_rings: int = 80) -> np.ndarray:
    r"""Ring radii for counting: from just outside the indenter to 1.5x the far-from-threshold outer
    edge of the wrinkled zone ``1.19 δ^(1/2)`` (paper, section 5.2), at most 0.9 of the cap."""
    outer = min(1.5 * 1.19013 * np.sqrt(max(delta, 1.0)), 0.9 * cap_radius)
    return np.linspace(0.05 * outer, outer, n_rings)


def wrinkles_of_state(model, x, delta: float, fiber: str = "mid", sampling: str = "fe",
                      n_rings: int = 80, n_theta: int | None = None) -> WrinkleCount:
    """Count wrinkles ring by ring on the MPS of the state ``x`` at depth ``delta``."""
    cap = float(np.max(np.linalg.norm(model.mesh.p, axis=0)))
    radii = wrinkle_radii(delta, cap, n_rings)
    if n_theta is None:  # two samples per sector: >= 16 per wavelength of m_max
        n_theta = int(max(1024, 2 ** np.ceil(np.log2(2 * _max_sectors(model.mesh)))))
    from .mesh import sectors_at

    # at most a quarter of the sector count -- of the coarser side where a sector doubling lies
    # within 10 % inside the ring: the doubling's transition elements imprint a modulation of
    # the face stresses (measured: m = 64 on 3-4 rings just outside the 128 -> 256 doubling of
    # the default mesh, on the unwrinkled, stable axisymmetric state at delta = 3)
    resolvable = np.array([min(sectors_at(model.mesh, r), sectors_at(model.mesh, 0.9 * r))
                           for r in radii]) // 4
    return count_wrinkles(mps_sampler(model, x, fiber, sampling), radii, n_theta=n_theta,
                          max_wave_number=resolvable)


def _max_sectors(mesh) -> int:
    r = np.linalg.norm(mesh.p, axis=0)
    rounded = np.round(r, 9)
    _, counts = np.unique(rounded, return_counts=True)
    return int(counts.max())
