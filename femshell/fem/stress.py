r"""Principal, fiber and polar components of the in-plane stress.

Stresses are dimensionless, in units of ``p R`` (a stress resultant, force per length, divided by
``p R``); the curvature of ``W`` is per ``l_p`` squared.  Two layouts are accepted wherever a
tensor is passed as one argument:

* a full tensor of shape ``(2, 2, ...)``, as :func:`skfem.helpers.dd` and ``sym_grad`` return it;
* components of shape ``(3, ...)``, ordered ``(xx, yy, xy)``.

Fiber stresses
--------------
Kirchhoff kinematics put the strain at height ``z`` (along ``+W``, i.e. outward for the paper's
``W`` positive outward) at ``eps(z) = eps - z grad grad w``.  Multiplying the plane-stress law by
the thickness ``t`` and evaluating at ``z = ±t/2``, with ``grad grad w = (grad grad W) / R`` and
``E t^2 / (p R^2) = [12 (1 - nu^2)]^(1/2) / tau``, gives in units of ``p R``::

    sigma_outer = sigma - c [(1 - nu) grad grad W + nu lap W I]     (z = +t/2, "top")
    sigma_inner = sigma + c [(1 - nu) grad grad W + nu lap W I]     (z = -t/2, "bottom")
    c = 3^(1/2) / (tau (1 - nu^2)^(1/2))

that is ``t`` times the plate bending stress ``-E z / (1 - nu^2) [(1 - nu) kappa + nu tr kappa I]``.
"Top" is the outer surface of the upright cap (ABAQUS' SPOS side for an outward normal).  Note the
sign: with ``W`` positive outward, the fiber ``sigma + c [...]`` is the inner (bottom) one, not
the top (``docs/method.md``, section on the model, states the same convention).  A bowl ``W = x^2 / 2`` has its top fiber in compression.
"""

import numpy as np

__all__ = [
    "principal_stresses",
    "principal_angle",
    "minimum_principal_direction",
    "bending_stress",
    "fiber_stress",
    "minimum_principal_stress",
    "polar_components",
    "radial_stress",
    "hoop_stress",
]

_FIBERS = ("mid", "top", "bottom")


def _components(tensor, name):
    """Return ``(xx, yy, xy)`` of a ``(2, 2, ...)`` tensor or a ``(3, ...)`` component array."""
    tensor = np.asarray(tensor, dtype=float)
    if tensor.ndim >= 2 and tensor.shape[0] == 2 and tensor.shape[1] == 2:
        return tensor[0, 0], tensor[1, 1], 0.5 * (tensor[0, 1] + tensor[1, 0])
    if tensor.ndim >= 1 and tensor.shape[0] == 3:
        return tensor[0], tensor[1], tensor[2]
    raise ValueError(f"{name} must have shape (2, 2, ...) (tensor) or (3, ...) (xx, yy, xy "
                     f"components), got shape {tensor.shape}.")


def principal_stresses(sxx, syy, sxy):
    """Principal values of a symmetric 2x2 stress.

    ``sigma_max,min = (sxx + syy) / 2 ± hypot((sxx - syy) / 2, sxy)``; the radius is computed
    with :func:`numpy.hypot`, free of cancellation when ``sxx ≈ syy``.

    Parameters
    ----------
    sxx, syy, sxy : array_like
        Cartesian components, units of ``p R``, broadcasting shapes.

    Returns
    -------
    sigma_max, sigma_min : ndarray
        Principal values, broadcast shape, ``sigma_max >= sigma_min``.
    """
    sxx, syy, sxy = (np.asarray(a, dtype=float) for a in (sxx, syy, sxy))
    mean = 0.5 * (sxx + syy)
    radius = np.hypot(0.5 * (sxx - syy), sxy)
    return mean + radius, mean - radius


def principal_angle(sxx, syy, sxy):
    """Angle of the minimum principal direction, measured from the x axis.

    ``phi_min = atan2(2 sxy, sxx - syy) / 2 + pi / 2``, wrapped to ``(-pi/2, pi/2]``.  For an
    isotropic stress (``sxx = syy``, ``sxy = 0``) every direction is principal and the
    returned angle is ``pi/2`` (the y axis).

    Parameters
    ----------
    sxx, syy, sxy : array_like
        Cartesian components, broadcasting shapes.

    Returns
    -------
    ndarray
        Angle in radians, broadcast shape.
    """
    sxx, syy, sxy = (np.asarray(a, dtype=float) for a in (sxx, syy, sxy))
    phi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy) + 0.5 * np.pi  # in (0, pi]
    return np.where(phi > 0.5 * np.pi, phi - np.pi, phi)


def minimum_principal_direction(sxx, syy, sxy):
    """Unit vector along the minimum principal stress (sign arbitrary).

    Parameters
    ----------
    sxx, syy, sxy : array_like
        Cartesian components, broadcasting shapes.

    Returns
    -------
    ndarray
        Shape ``(2, ...)``: ``(cos phi_min, sin phi_min)`` of :func:`principal_angle`.
    """
    phi = principal_angle(sxx, syy, sxy)
    return np.array([np.cos(phi), np.sin(phi)])


def _fiber_factor(tau, nu):
    if tau is None or nu is None:
        raise ValueError("fiber stresses need tau and nu (bending stress scale "
                         "3^(1/2) / (tau (1 - nu^2)^(1/2))); pass tau=..., nu=... .")
    tau = float(tau)
    nu = float(nu)
    if not tau > 0:
        raise ValueError(f"tau must be > 0, got {tau!r}.")
    if not -1.0 < nu < 0.5 + 1e-12:
        raise ValueError(f"nu must satisfy -1 < nu <= 0.5, got {nu!r}.")
    return np.sqrt(3.0) / (tau * np.sqrt(1.0 - nu ** 2)), nu


def bending_stress(hess_w, tau, nu):
    """Bending stress on the outer (top) fiber, units of ``p R``.

    ``-3^(1/2) / (tau (1 - nu^2)^(1/2)) [(1 - nu) grad grad W + nu lap W I]``; the bottom fiber
    carries the opposite (module docstring for the derivation and sign convention).

    Parameters
    ----------
    hess_w : array_like
        Hessian of ``W``, shape ``(2, 2, ...)`` or components ``(3, ...)``.
    tau : float
        Dimensionless pressure.
    nu : float
        Poisson ratio.

    Returns
    -------
    ndarray
        Components ``(xx, yy, xy)``, shape ``(3, ...)``.
    """
    c, nu = _fiber_factor(tau, nu)
    wxx, wyy, wxy = _components(hess_w, "hess_w")
    lap = wxx + wyy
    return -c * np.array([(1.0 - nu) * wxx + nu * lap,
                          (1.0 - nu) * wyy + nu * lap,
                          (1.0 - nu) * wxy])


def fiber_stress(sigma, hess_w=None, fiber="mid", tau=None, nu=None):
    """In-plane stress on the mid-surface or on a face of the shell.

    Parameters
    ----------
    sigma : array_like
        Membrane (mid-surface) stress, shape ``(2, 2, ...)`` or ``(3, ...)``, units of ``p R``.
    hess_w : array_like, optional
        Hessian of ``W`` in the same layouts; required unless ``fiber="mid"``.
    fiber : {"mid", "top", "bottom"}
        ``"top"`` is the outer face (``z = +t/2`` along ``+W``), ``"bottom"`` the inner.
    tau, nu : float, optional
        Dimensionless pressure and Poisson ratio; required unless ``fiber="mid"``.

    Returns
    -------
    ndarray
        Components ``(xx, yy, xy)``, shape ``(3, ...)``.
    """
    if fiber not in _FIBERS:
        raise ValueError(f"fiber must be one of {_FIBERS}, got {fiber!r}.")
    s = np.array(_components(sigma, "sigma"))
    if fiber == "mid":
        return s
    if hess_w is None:
        raise ValueError(f"fiber={fiber!r} needs hess_w (the Hessian of W); pass hess_w=... "
                         "or use fiber='mid'.")
    b = bending_stress(hess_w, tau, nu)
    return s + b if fiber == "top" else s - b


def minimum_principal_stress(sigma, hess_w=None, fiber="mid", tau=None, nu=None):
    """Minimum principal stress (MPS) on a chosen fiber.

    Parameters
    ----------
    sigma : array_like
        Membrane stress, shape ``(2, 2, ...)`` or ``(3, ...)``, units of ``p R``.
    hess_w : array_like, optional
        Hessian of ``W``; required for ``fiber="top"`` or ``"bottom"``.
    fiber : {"mid", "top", "bottom"}
        See :func:`fiber_stress`.
    tau, nu : float, optional
        Required for the face fibers.

    Returns
    -------
    ndarray
        MPS, shape ``(...)``, units of ``p R``.
    """
    sxx, syy, sxy = fiber_stress(sigma, hess_w, fiber, tau, nu)
    return principal_stresses(sxx, syy, sxy)[1]


def polar_components(sxx, syy, sxy, x, y):
    """Polar components of a Cartesian stress at points ``(x, y)``.

    With ``theta = atan2(y, x)`` (``theta = 0`` at the origin)::

        s_rr = sxx cos^2 + syy sin^2 + 2 sxy sin cos
        s_tt = sxx sin^2 + syy cos^2 - 2 sxy sin cos
        s_rt = (syy - sxx) sin cos + sxy (cos^2 - sin^2)

    Parameters
    ----------
    sxx, syy, sxy : array_like
        Cartesian components, units of ``p R``.
    x, y : array_like
        Point coordinates, units of ``l_p``; all five broadcast together.

    Returns
    -------
    s_rr, s_tt, s_rt : ndarray
        Radial, hoop and shear stress, broadcast shape.
    """
    sxx, syy, sxy = (np.asarray(a, dtype=float) for a in (sxx, syy, sxy))
    theta = np.arctan2(y, x)
    c, s = np.cos(theta), np.sin(theta)
    s_rr = sxx * c ** 2 + syy * s ** 2 + 2.0 * sxy * s * c
    s_tt = sxx * s ** 2 + syy * c ** 2 - 2.0 * sxy * s * c
    s_rt = (syy - sxx) * s * c + sxy * (c ** 2 - s ** 2)
    return s_rr, s_tt, s_rt


def radial_stress(sigma, x, y):
    """Radial stress ``sigma_rr`` at points ``(x, y)``.

    Parameters
    ----------
    sigma : array_like
        Stress, shape ``(2, 2, ...)`` or ``(3, ...)``, units of ``p R``.
    x, y : array_like
        Coordinates, units of ``l_p``, broadcasting with ``sigma[0]``.

    Returns
    -------
    ndarray
        ``sigma_rr``.
    """
    return polar_components(*_components(sigma, "sigma"), x, y)[0]


def hoop_stress(sigma, x, y):
    """Hoop stress ``sigma_thetatheta`` at points ``(x, y)``.

    Parameters
    ----------
    sigma : array_like
        Stress, shape ``(2, 2, ...)`` or ``(3, ...)``, units of ``p R``.
    x, y : array_like
        Coordinates, units of ``l_p``, broadcasting with ``sigma[0]``.

    Returns
    -------
    ndarray
        ``sigma_thetatheta``.
    """
    return polar_components(*_components(sigma, "sigma"), x, y)[1]
