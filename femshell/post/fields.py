"""From a converged state to what a user looks at: P1 point fields and wrinkle counts.

Post-processing reads states; it never drives a run.  The fields are the L2 projections onto P1 of
the membrane stress and of the Hessian of ``W``
(:meth:`femshell.fem.model.ShellModel.nodal_membrane_stress`,
:meth:`~femshell.fem.model.ShellModel.nodal_hessian`), combined into fiber stresses and principal
values by :mod:`femshell.fem.stress`.
"""

from __future__ import annotations

import numpy as np

from femshell.fem.stress import (fiber_stress, minimum_principal_direction,
                                 minimum_principal_stress, polar_components)
from femshell.post.wrinkle_count import WrinkleCount, count_wrinkles, nearest_node_sampler
from femshell.reference.theory import ZONE_OUTER

__all__ = ["point_fields", "mps_rings", "mps_sampler", "ring_samples", "wrinkle_radii",
           "wrinkles_of_state", "base_state"]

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
    interpolation in the containing triangle (the P1 finite element field); ``"nearest"`` takes
    the value of the nearest vertex, as the paper did with MATLAB's ``griddata(..., 'nearest')``
    on ABAQUS nodes.
    """
    if sampling == "nearest":
        return nearest_node_sampler(model.mesh.p, point_fields(model, x, fiber)["mps"])
    if sampling != "fe":
        raise ValueError(f"sampling={sampling!r} is not 'fe' or 'nearest'")
    interpolate = _p1_interpolator(model, (*model.nodal_membrane_stress(x),
                                           *model.nodal_hessian(x)))

    def sample(px, py):
        values = interpolate(px, py)
        return minimum_principal_stress(values[:3], values[3:], fiber=fiber, tau=model.tau,
                                        nu=model.nu)

    return sample


def _p1_interpolator(model, nodal):
    """``f(px, py) -> (k, n)``: the P1 interpolants of ``k`` nodal fields (each shape
    ``(n_vertices,)``) at points, NaN outside the mesh.  matplotlib's trapezoid-map triangle
    finder is robust on the polar mesh's long elements (scikit-fem's probes search all
    triangles per point: 66 GB for 80 rings of 1024 points on the default mesh).  The
    triangulation is cached on the model: its triangle finder is the costly part, and every
    saved depth samples the same mesh."""
    import matplotlib.tri as mtri

    tri = getattr(model, "_p1_triangulation", None)
    if tri is None:
        tri = model._p1_triangulation = mtri.Triangulation(model.mesh.p[0], model.mesh.p[1],
                                                           model.mesh.t.T)
    interpolators = [mtri.LinearTriInterpolator(tri, c) for c in nodal]

    def interpolate(px, py):
        return np.array([np.ma.filled(f(px, py), np.nan) for f in interpolators])

    return interpolate


def base_state(model, x, radii, n_theta: int = 1024, window: int = 5) -> dict[str, np.ndarray]:
    r"""The axisymmetric base state and the wrinkle amplitude of a (wrinkled) state, on rings.

    On each ring ``rho_k`` (``n_theta`` equally spaced angles) the P1 fields give the azimuthal
    means ``W0 = <W>``, ``sigma_rr0 = <sigma_rr>``, ``sigma_tt0 = <sigma_tt>`` (membrane stress)
    and the wrinkle amplitude ``W1 = 2^(1/2) rms(W - W0)`` (the amplitude of a pure
    ``W1 cos(m theta)``); ``d^2 W0 / d rho^2`` and ``d W1 / d rho`` are the derivatives of local
    quadratic least-squares fits over ``window`` rings (Savitzky-Golay; exact for quadratics --
    the rings should be no coarser than the mesh, the window at least two radial elements
    wide).  ``W`` is the P1 interpolant of the vertex values: on an axisymmetric state the polar
    mesh imprints a small ``W1``, so ``W1' / W1`` means something only where wrinkles are.

    These are the functions the paper's FT analysis writes its stiffnesses with
    (``K_curv = (1 - W0'')^2``, eqn:Kcurv; ``K_tens = sigma_rr0 (W1'/W1)^2``, eqn:Ktens), so
    that :func:`femshell.reference.theory.local_wave_number` of them is eqn:localMlaw evaluated on
    femshell's own state -- the finite-``delta`` prediction the paper draws dashed in
    FIG:normalization, against which a counted ``m(rho)`` can be read at depths where the
    large-``delta`` constants of eqn:radialM are not yet reached.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    x : ndarray, shape (n_dofs,)
    radii : array_like, shape (n_rings,)
        Equally spaced ring radii, units of ``l_p`` (>= 3 rings), inside the mesh.
    n_theta : int
        Samples per ring.
    window : int
        Rings per local fit (odd, >= 3, at most ``len(radii)``).

    Returns
    -------
    dict
        ``rho, W0, W0_rr, W1, W1_r, sigma_rr0, sigma_tt0``, each shape ``(n_rings,)``;
        dimensionless (``W`` in the paper's units, stresses in units of ``p R``).
    """
    from scipy.signal import savgol_filter

    radii = np.asarray(radii, dtype=float)
    if window % 2 != 1 or window < 3 or window > radii.size:
        raise ValueError(f"window={window} must be odd, >= 3 and <= the number of rings")
    if radii.ndim != 1 or radii.size < 3:
        raise ValueError(f"radii must be a 1D array of >= 3 radii, got shape {radii.shape}")
    spacing = np.diff(radii)
    if not np.allclose(spacing, spacing[0], rtol=1e-9, atol=0.0) or spacing[0] <= 0:
        raise ValueError("radii must be increasing and equally spaced (the derivative fits)")
    interpolate = _p1_interpolator(model, (model.nodal_deflection(x),
                                           *model.nodal_membrane_stress(x)))
    fields = {}
    theta = np.arange(n_theta) * 2.0 * np.pi / n_theta
    px = (radii[:, None] * np.cos(theta)[None, :]).ravel()
    py = (radii[:, None] * np.sin(theta)[None, :]).ravel()
    values = interpolate(px, py).reshape(4, radii.size, n_theta)
    w, sxx, syy, sxy = values
    srr, stt, _ = polar_components(sxx, syy, sxy, px.reshape(w.shape), py.reshape(w.shape))
    h = spacing[0]
    fields["rho"] = radii
    fields["W0"] = w.mean(axis=1)
    fields["W1"] = np.sqrt(2.0 * np.mean((w - fields["W0"][:, None]) ** 2, axis=1))
    # local quadratic least squares over `window` rings (Savitzky-Golay): exact for quadratics,
    # and it smooths the kinks of the P1 interpolant at the mesh rings
    fit = dict(window_length=window, polyorder=2, delta=h, mode="interp")
    fields["W0_rr"] = savgol_filter(fields["W0"], deriv=2, **fit)
    fields["W1_r"] = savgol_filter(fields["W1"], deriv=1, **fit)
    fields["sigma_rr0"] = srr.mean(axis=1)
    fields["sigma_tt0"] = stt.mean(axis=1)
    return fields


def wrinkle_radii(delta: float, cap_radius: float, n_rings: int = 80) -> np.ndarray:
    r"""Ring radii for counting: from just outside the indenter to 1.5x the far-from-threshold outer
    edge of the wrinkled zone ``ZONE_OUTER δ^(1/2)`` (1.19; paper, section 5.2), at most 0.9 of
    the cap."""
    outer = min(1.5 * ZONE_OUTER * np.sqrt(max(delta, 1.0)), 0.9 * cap_radius)
    return np.linspace(0.05 * outer, outer, n_rings)


def mps_rings(model, x, delta: float, fiber: str = "mid", sampling: str = "fe",
              n_rings: int = 80, n_theta: int | None = None):
    """The MPS of the state ``x`` sampled on the counting rings of depth ``delta``:
    ``(radii, values)``, shapes ``(n_rings,)`` (l_p, :func:`wrinkle_radii`) and
    ``(n_rings, n_theta)`` (default :func:`ring_samples`), as the count and the spectra read it."""
    from femshell.post.wrinkle_count import sample_rings

    cap = float(np.max(np.linalg.norm(model.mesh.p, axis=0)))
    radii = wrinkle_radii(delta, cap, n_rings)
    if n_theta is None:
        n_theta = ring_samples(model.mesh)
    return radii, sample_rings(mps_sampler(model, x, fiber, sampling), radii, n_theta)


def wrinkles_of_state(model, x, delta: float, fiber: str = "mid", sampling: str = "fe",
                      n_rings: int = 80, n_theta: int | None = None,
                      rings=None) -> WrinkleCount:
    """Count wrinkles ring by ring on the MPS of the state ``x`` at depth ``delta``; ``rings``:
    its :func:`mps_rings` when the caller has sampled them already."""
    radii, values = rings if rings is not None else mps_rings(model, x, delta, fiber, sampling,
                                                              n_rings, n_theta)
    from femshell.fem.mesh import sectors_at

    # at most a quarter of the sector count -- of the coarser side where a sector doubling lies
    # within 10 % inside the ring: the doubling's transition elements imprint a modulation of
    # the face stresses at a quarter of the finer count, even on an unwrinkled state
    resolvable = np.array([min(sectors_at(model.mesh, r), sectors_at(model.mesh, 0.9 * r))
                           for r in radii]) // 4
    return count_wrinkles(values, radii, max_wave_number=resolvable)


def ring_samples(mesh) -> int:
    """Samples per counting ring: two per sector of the mesh's finest ring (>= 16 per
    wavelength of m_max), a power of two, at least 1024."""
    return int(max(1024, 2 ** np.ceil(np.log2(2 * _max_sectors(mesh)))))


def _max_sectors(mesh) -> int:
    r = np.linalg.norm(mesh.p, axis=0)
    rounded = np.round(r, 9)
    _, counts = np.unique(rounded, return_counts=True)
    return int(counts.max())
