r"""The paper's predictions for the wrinkle number, one function per equation.

Taffetani & Vella, "Regimes of wrinkling in pressurized elastic shells" (2017), sections 3, 5 and 6.
Equation labels in comments (``eqn:radialM``, ``TAB:m_FFT_scaling``, ...) are the LaTeX labels of
``reference/taffetani-vella-regimes-of-wrinkling.tex``.

Everything is dimensionless (paper units): radius ``rho = r / l_p`` with
``l_p = (p R^3 / E t)^(1/2)``, deflection ``W = R w / l_p^2``, stress in units of ``p R``,
pressure ``tau = p R^2 / (E t B)^(1/2)``, indentation ``delta = delta_dim R / l_p^2``, universal
radius ``xi = rho / delta^(1/2) = r / (delta_dim R)^(1/2)``.  The only exception is
:func:`normalized_wave_number`, which is the paper's EQ:FFT_normalization written with the physical
ratio ``t / delta_dim``; :func:`thickness_to_depth_ratio` converts.

Two families of results:

* Near threshold (NT, section 3): the onset of wrinkling, ``m_NT ~ tau^(2/3)`` and
  ``delta_c - delta_c^inf ~ tau^(-2/3)``; the paper gives the exponents, not the prefactors, so
  the functions take the prefactor as an argument.  Published reference points are constants.
* Far from threshold (FT, sections 5-6): the local law ``m = tau^(1/2) rho (K_curv + K_tens)^(1/4)``
  in general (given the stiffnesses) and in the large-indentation limit ``delta >> 1`` where the
  tension-field base state is universal.

Internal consistency of the paper's numbers (checked in ``tests/test_theory.py``):

* ``K_curv = (1 - W0'')^2`` of the tension-field profile is *exactly* ``(6 c3)^2 rho^2 / delta``
  (the ``xi^2 / 2`` term of eqn:TFTprof cancels the natural curvature); with ``c3 = 0.507`` that is
  ``9.2538 rho^2 / delta``, 0.13 % above the paper's 9.242 (= ``(6 x 0.50668)^2``: the paper's
  cubic coefficient is rounded).
* ``K_tens`` of eqn:Ktens with the tension-field radial stress ``sigma_rr0 = 1 / (1 - W0'')``
  (EQ:srr0) and the wrinkle shape ``W1 ~ rho (1.416 delta - rho^2)`` reproduces the paper's
  large-delta form, with ``0.329 = 1 / 9.242^(1/2)`` (to 0.02 %; ``1 / (6 x 0.507) = 0.3287``,
  0.08 % low, with the rounded cubic coefficient); that shape vanishes at
  ``rho = 1.416^(1/2) delta^(1/2) = 1.18996 delta^(1/2)``, the outer edge 1.19013 delta^(1/2).
* ``rho_bar = (0.329 / 9.242)^(1/5) delta^(3/10) = 0.5132 delta^(3/10)``;
  table prefactors ``0.329^(1/4) = 0.757`` (table: 0.75), ``9.242^(1/4) = 1.7436`` (table: 1.73,
  EQ:FFT_normalization: 1.743), ``(2 x 9.242)^(1/4) 0.513^(3/2) = 0.762`` (table: 0.76),
  ``9.242^(1/4) 1.19^(3/2) = 2.263`` (``m_edge``: 2.26).
"""

import numpy as np

__all__ = [
    "DELTA_C_INF",
    "M_NT_188",
    "M_NT_1888",
    "local_wave_number",
    "curvature_stiffness",
    "tension_stiffness",
    "tension_field_radial_stress",
    "tension_field_profile",
    "tension_field_wrinkle_shape",
    "curvature_stiffness_approx",
    "tension_stiffness_large_depth",
    "tension_stiffness_approx",
    "radial_wave_number",
    "crossover_radius",
    "wrinkled_zone",
    "edge_wave_number",
    "tensional_wave_number",
    "crossover_wave_number",
    "curvature_wave_number",
    "universal_wave_number",
    "normalized_wave_number",
    "thickness_to_depth_ratio",
    "normalize_wave_number",
    "near_threshold_wave_number",
    "near_threshold_critical_depth",
]

# --- published constants -------------------------------------------------------------------

#: Membrane-limit (tau -> inf) indentation at which the hoop stress first becomes compressive
#: (section 2.3, from Vella et al. 2011).  Dimensionless, ``delta = delta_dim R / l_p^2``.
DELTA_C_INF = 2.5199

#: Published near-threshold wave numbers at onset, ``m_NT(tau)``: m_NT(188) = 18 (FIG:MinPrincipal,
#: dash-dotted line) and m_NT(1888) = 70 (section 4).  Reference values read from the paper, not
#: computed here; between them the local exponent is ln(70/18)/ln(1888/188) = 0.589, still short of
#: the asymptotic 2/3 of eqn:NTscalings.
M_NT_188 = 18
M_NT_1888 = 70

# Coefficients of the large-delta tension-field solution (section 5.3, from Vella et al. 2015).
TFT_LINEAR = 0.963        # eqn:TFTprof, coefficient of xi
TFT_CUBIC = 0.507         # eqn:TFTprof, coefficient of xi^3
K_CURV_COEFFICIENT = 9.242  # K_curv ~ 9.242 rho^2 / delta
K_TENS_COEFFICIENT = 0.329  # K_tens ~ 0.329 delta^(1/2) rho^-3
K_TENS_EDGE = 1.416       # K_tens edge factor: (1.416 delta - 3 rho^2) / (1.416 delta - rho^2)
CROSSOVER_COEFFICIENT = 0.513  # rho_bar = 0.513 delta^(3/10)
ZONE_INNER = 1.17         # wrinkled zone: 1.17 delta^(-1/2) <= rho
ZONE_OUTER = 1.19013      # wrinkled zone: rho <= 1.19013 delta^(1/2)

# TAB:m_FFT_scaling prefactors, as printed, and EQ:FFT_normalization's.
TABLE_TENSIONAL = 0.75
TABLE_CROSSOVER = 0.76
TABLE_CURVATURE = 1.73
TABLE_EDGE = 2.26
FFT_NORMALIZATION = 1.743


# --- argument checks -----------------------------------------------------------------------

def _positive(name, value):
    value = np.asarray(value, dtype=float)
    if not np.all(value > 0):
        raise ValueError(f"{name} must be > 0, got {value!r}; pass a positive dimensionless "
                         f"{name} (paper units).")
    return value


def _nonnegative(name, value):
    value = np.asarray(value, dtype=float)
    if not np.all(value >= 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}; radii are distances from the pole.")
    return value


def _poisson(nu):
    nu = np.asarray(nu, dtype=float)
    if not np.all((nu > -1.0) & (nu <= 0.5)):
        raise ValueError(f"Poisson ratio nu must satisfy -1 < nu <= 0.5, got {nu!r}.")
    return nu


# --- general far-from-threshold law --------------------------------------------------------

def local_wave_number(rho, tau, k_curv, k_tens):
    """Local wave number from the two wrinkle stiffnesses.

    ``m = tau^(1/2) rho (K_curv + K_tens)^(1/4)``  -- eqn:localMlaw.

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``; any shape broadcasting with ``k_curv``, ``k_tens``.
    tau : float
        Dimensionless pressure ``p R^2 / (E t B)^(1/2)``.
    k_curv, k_tens : array_like
        Curvature and tension stiffnesses (eqn:Kcurv, eqn:Ktens), dimensionless, >= 0.

    Returns
    -------
    ndarray
        Wave number ``m`` (real, not rounded), broadcast shape.
    """
    rho = _nonnegative("rho", rho)
    tau = _positive("tau", tau)
    k = np.asarray(k_curv, dtype=float) + np.asarray(k_tens, dtype=float)
    if np.any(k < 0):
        raise ValueError("K_curv + K_tens must be >= 0; stiffnesses are squares times a tension.")
    return np.sqrt(tau) * rho * k ** 0.25  # eqn:localMlaw


def curvature_stiffness(w0_rr):
    """Curvature-induced stiffness from the base-state curvature.

    ``K_curv = (1 - d^2 W0 / d rho^2)^2``  -- eqn:Kcurv.  The ``1`` is the natural curvature
    of the sphere (``1/R`` in paper units).

    Parameters
    ----------
    w0_rr : array_like
        Second radial derivative of the axisymmetric base state ``W0``, any shape.

    Returns
    -------
    ndarray
        ``K_curv``, same shape.
    """
    return (1.0 - np.asarray(w0_rr, dtype=float)) ** 2  # eqn:Kcurv


def tension_stiffness(sigma_rr0, w1, w1_r):
    """Stiffness from the tension along the wrinkles.

    ``K_tens = sigma_rr0 (W1' / W1)^2``  -- eqn:Ktens.

    Parameters
    ----------
    sigma_rr0 : array_like
        Base-state radial stress, units of ``p R``.
    w1, w1_r : array_like
        Wrinkle amplitude ``W1(rho)`` (any normalization) and its radial derivative; nonzero
        ``w1``.  All three broadcast together.

    Returns
    -------
    ndarray
        ``K_tens``, broadcast shape.
    """
    w1 = np.asarray(w1, dtype=float)
    if np.any(w1 == 0):
        raise ValueError("W1 must be nonzero where K_tens is evaluated; K_tens diverges where the "
                         "wrinkle amplitude vanishes (edge of the wrinkled zone).")
    return np.asarray(sigma_rr0, dtype=float) * (np.asarray(w1_r, dtype=float) / w1) ** 2


def tension_field_radial_stress(w0_rr):
    """Radial stress of the wrinkled (tension-field) base state.

    ``sigma_rr0 (1 - W0'') = 1``  -- EQ:srr0.

    Parameters
    ----------
    w0_rr : array_like
        ``d^2 W0 / d rho^2``, any shape, ``!= 1``.

    Returns
    -------
    ndarray
        ``sigma_rr0`` in units of ``p R``, same shape.
    """
    return 1.0 / (1.0 - np.asarray(w0_rr, dtype=float))  # EQ:srr0


# --- large-indentation (delta >> 1) tension-field solution ---------------------------------

def tension_field_profile(rho, delta, derivative=0):
    """Universal base state of the wrinkled shell for ``delta >> 1``.

    ``W0 = delta [-1 + 0.963 xi + xi^2 / 2 - 0.507 xi^3]``, ``xi = rho / delta^(1/2)``
    -- eqn:TFTprof, valid in the wrinkled zone.

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``, any shape.
    delta : float
        Dimensionless indentation depth.
    derivative : {0, 1, 2, 3}
        Order of the derivative with respect to ``rho``.

    Returns
    -------
    ndarray
        ``d^k W0 / d rho^k``, same shape as ``rho``.
    """
    rho = _nonnegative("rho", rho)
    delta = _positive("delta", delta)
    xi = rho / np.sqrt(delta)
    a, c = TFT_LINEAR, TFT_CUBIC
    if derivative == 0:
        return delta * (-1.0 + a * xi + 0.5 * xi ** 2 - c * xi ** 3)  # eqn:TFTprof
    if derivative == 1:
        return np.sqrt(delta) * (a + xi - 3.0 * c * xi ** 2)
    if derivative == 2:
        return 1.0 - 6.0 * c * xi
    if derivative == 3:
        return np.full_like(xi, -6.0 * c / np.sqrt(delta))
    raise ValueError(f"derivative must be 0, 1, 2 or 3, got {derivative!r}.")


def tension_field_wrinkle_shape(rho, delta):
    """Wrinkle amplitude shape consistent with the paper's large-delta ``K_tens``.

    ``W1 ∝ rho (1.416 delta - rho^2)``, normalized to 1 at its maximum
    ``rho = (1.416 delta / 3)^(1/2)``.  Not printed in the paper (it quotes Vella et al. 2015):
    this is the shape for which eqn:Ktens, with ``sigma_rr0`` of EQ:srr0, gives the paper's
    ``0.329 delta^(1/2) rho^-3 ((1.416 delta - 3 rho^2) / (1.416 delta - rho^2))^2``.

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``, any shape.
    delta : float
        Dimensionless indentation depth.

    Returns
    -------
    w1, w1_r : ndarray
        Shape and its radial derivative, same shape as ``rho``.
    """
    rho = _nonnegative("rho", rho)
    delta = _positive("delta", delta)
    a = K_TENS_EDGE * delta
    peak = np.sqrt(a / 3.0)
    scale = 1.0 / (peak * (a - peak ** 2))
    return scale * rho * (a - rho ** 2), scale * (a - 3.0 * rho ** 2)


def curvature_stiffness_approx(rho, delta):
    """Large-delta curvature stiffness ``K_curv ≈ 9.242 rho^2 / delta`` (section 5.3).

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``.
    delta : float
        Dimensionless indentation depth.

    Returns
    -------
    ndarray
        ``K_curv``, shape of ``rho``.
    """
    rho = _nonnegative("rho", rho)
    return K_CURV_COEFFICIENT * rho ** 2 / _positive("delta", delta)


def tension_stiffness_large_depth(rho, delta):
    """Large-delta tension stiffness including its divergence at the zone's edge.

    ``K_tens ≈ 0.329 delta^(1/2) rho^-3 ((1.416 delta - 3 rho^2) / (1.416 delta - rho^2))^2``
    (section 5.3, unlabelled; diverges at ``rho -> 0`` and ``rho -> 1.19 delta^(1/2)``).

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``, ``> 0``.
    delta : float
        Dimensionless indentation depth.

    Returns
    -------
    ndarray
        ``K_tens``, shape of ``rho``.
    """
    rho = _positive("rho", rho)
    delta = _positive("delta", delta)
    a = K_TENS_EDGE * delta
    edge = ((a - 3.0 * rho ** 2) / (a - rho ** 2)) ** 2
    return K_TENS_COEFFICIENT * np.sqrt(delta) / rho ** 3 * edge


def tension_stiffness_approx(rho, delta):
    """Large-delta tension stiffness without the edge factor: ``0.329 delta^(1/2) rho^-3``.

    The approximation the paper carries into eqn:radialM.

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``, ``> 0``.
    delta : float
        Dimensionless indentation depth.

    Returns
    -------
    ndarray
        ``K_tens``, shape of ``rho``.
    """
    rho = _positive("rho", rho)
    return K_TENS_COEFFICIENT * np.sqrt(_positive("delta", delta)) / rho ** 3


def radial_wave_number(rho, tau, delta):
    """Radial variation of the wave number for ``delta >> 1``.

    ``m = tau^(1/2) rho (9.242 rho^2 / delta + 0.329 delta^(1/2) / rho^3)^(1/4)``
    -- eqn:radialM.

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``, ``> 0``; meaningful in :func:`wrinkled_zone`.
    tau, delta : float
        Dimensionless pressure and indentation depth.

    Returns
    -------
    ndarray
        ``m`` (real), shape of ``rho``.
    """
    return local_wave_number(rho, tau, curvature_stiffness_approx(rho, delta),
                             tension_stiffness_approx(rho, delta))  # eqn:radialM


def crossover_radius(delta):
    """Radius where tension and curvature stiffnesses balance: ``rho_bar = 0.513 delta^(3/10)``.

    Section 6; follows from ``9.242 rho^2 / delta = 0.329 delta^(1/2) rho^-3``.

    Parameters
    ----------
    delta : float or array_like
        Dimensionless indentation depth.

    Returns
    -------
    ndarray
        ``rho_bar``, units of ``l_p``.
    """
    return CROSSOVER_COEFFICIENT * _positive("delta", delta) ** 0.3


def wrinkled_zone(delta):
    """Bounds of the wrinkled annulus for ``delta >> 1``.

    ``1.17 delta^(-1/2) <= rho <= 1.19013 delta^(1/2)``, section 5.3 (from Vella et al. 2015).

    Parameters
    ----------
    delta : float or array_like
        Dimensionless indentation depth.

    Returns
    -------
    inner, outer : ndarray
        Radii in units of ``l_p``.
    """
    delta = _positive("delta", delta)
    return ZONE_INNER / np.sqrt(delta), ZONE_OUTER * np.sqrt(delta)


# --- TAB:m_FFT_scaling and EQ:FFT_normalization --------------------------------------------

def tensional_wave_number(rho, tau, delta):
    """Tension-dominated wrinkles, ``rho ≲ rho_bar``: ``m ≈ 0.75 tau^1/2 delta^1/8 rho^1/4``.

    TAB:m_FFT_scaling, row 1 (0.75 ≈ 0.329^(1/4) = 0.757).

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``.
    tau, delta : float
        Dimensionless pressure and indentation depth.

    Returns
    -------
    ndarray
        ``m`` (real), shape of ``rho``.
    """
    rho = _nonnegative("rho", rho)
    return (TABLE_TENSIONAL * np.sqrt(_positive("tau", tau))
            * _positive("delta", delta) ** 0.125 * rho ** 0.25)


def crossover_wave_number(tau, delta):
    """Wave number where ``K_tens ≈ K_curv`` (``rho ≈ rho_bar``).

    ``m ≈ 0.76 tau^(1/2) delta^(1/5)``, TAB:m_FFT_scaling, row 2.

    Parameters
    ----------
    tau, delta : float or array_like
        Dimensionless pressure and indentation depth.

    Returns
    -------
    ndarray
        ``m`` (real).
    """
    return TABLE_CROSSOVER * np.sqrt(_positive("tau", tau)) * _positive("delta", delta) ** 0.2


def curvature_wave_number(rho, tau, delta):
    """Curvature-dominated wrinkles, ``rho ≳ rho_bar``: ``m ≈ 1.73 tau^1/2 delta^-1/4 rho^3/2``.

    TAB:m_FFT_scaling, row 3 (the paper's 1.73; ``9.242^(1/4) = 1.7436``, cf. 1.743 in
    EQ:FFT_normalization -- use :func:`universal_wave_number` for the latter).

    Parameters
    ----------
    rho : array_like
        Radius, units of ``l_p``.
    tau, delta : float
        Dimensionless pressure and indentation depth.

    Returns
    -------
    ndarray
        ``m`` (real), shape of ``rho``.
    """
    rho = _nonnegative("rho", rho)
    return (TABLE_CURVATURE * np.sqrt(_positive("tau", tau))
            * _positive("delta", delta) ** -0.25 * rho ** 1.5)


def edge_wave_number(tau, delta):
    """Wave number at the outer edge of the wrinkled zone: ``m_edge ≈ 2.26 tau^1/2 delta^1/2``.

    Section 6 and TAB:m_FFT_scaling, row 4 (EQ:FFT_normalization at ``xi = 1.19``).

    Parameters
    ----------
    tau, delta : float or array_like
        Dimensionless pressure and indentation depth.

    Returns
    -------
    ndarray
        ``m_edge`` (real).
    """
    return TABLE_EDGE * np.sqrt(_positive("tau", tau) * _positive("delta", delta))


def universal_wave_number(xi, tau, delta):
    """EQ:FFT_normalization in paper units: ``m ≈ 1.743 tau^1/2 delta^1/2 xi^3/2``.

    Equivalent to :func:`normalized_wave_number` through
    ``tau delta = [12 (1 - nu^2)]^(1/2) delta_dim / t`` (see :func:`thickness_to_depth_ratio`).

    Parameters
    ----------
    xi : array_like
        Universal radius ``rho / delta^(1/2)``.
    tau, delta : float
        Dimensionless pressure and indentation depth.

    Returns
    -------
    ndarray
        ``m`` (real), shape of ``xi``.
    """
    xi = _nonnegative("xi", xi)
    return (FFT_NORMALIZATION * np.sqrt(_positive("tau", tau) * _positive("delta", delta))
            * xi ** 1.5)


def normalized_wave_number(xi, nu):
    """EQ:FFT_normalization as printed, in the physical ratio ``t / delta_dim``.

    ``m (t / delta_dim)^(1/2) ≈ 1.743 [12 (1 - nu^2)]^(1/4) xi^(3/2)``.
    Independent of modulus and pressure: only the shell's thickness ``t`` and the physical
    indentation depth ``delta_dim`` enter, through the left-hand side.

    Parameters
    ----------
    xi : array_like
        Universal radius ``r / (delta_dim R)^(1/2) = rho / delta^(1/2)``.
    nu : float
        Poisson ratio.

    Returns
    -------
    ndarray
        ``m (t / delta_dim)^(1/2)``, shape of ``xi``.
    """
    xi = _nonnegative("xi", xi)
    return FFT_NORMALIZATION * (12.0 * (1.0 - _poisson(nu) ** 2)) ** 0.25 * xi ** 1.5


def thickness_to_depth_ratio(tau, delta, nu):
    """Physical ratio ``t / delta_dim`` from the dimensionless groups.

    With ``delta_dim = delta l_p^2 / R``, ``l_p^2 = p R^3 / (E t)`` and
    ``tau = p R^2 [12 (1 - nu^2)]^(1/2) / (E t^2)``::

        t / delta_dim = t R / (delta l_p^2) = E t^2 / (delta p R^2)
                      = [12 (1 - nu^2)]^(1/2) / (tau delta)

    Parameters
    ----------
    tau, delta : float or array_like
        Dimensionless pressure and indentation depth.
    nu : float
        Poisson ratio.

    Returns
    -------
    ndarray
        ``t / delta_dim`` (dimensionless).
    """
    return (np.sqrt(12.0 * (1.0 - _poisson(nu) ** 2))
            / (_positive("tau", tau) * _positive("delta", delta)))


def normalize_wave_number(m, tau, delta, nu):
    """Wave number in the paper's normalization ``m (t / delta_dim)^(1/2)`` (FIG:normalization).

    Parameters
    ----------
    m : array_like
        Wave numbers (e.g. counted on rings), any shape.
    tau, delta : float
        Dimensionless pressure and indentation depth of the run.
    nu : float
        Poisson ratio.

    Returns
    -------
    ndarray
        ``m (t / delta_dim)^(1/2)``, shape of ``m``; compare with :func:`normalized_wave_number`.
    """
    return np.asarray(m, dtype=float) * np.sqrt(thickness_to_depth_ratio(tau, delta, nu))


# --- near threshold (section 3) -------------------------------------------------------------

def near_threshold_wave_number(tau, prefactor):
    """Onset wave number for ``tau >> 1``: ``m_NT = prefactor tau^(2/3)`` -- eqn:NTscalings.

    The paper gives the exponent only.  Calibrate ``prefactor`` on a known point, e.g.
    ``M_NT_1888 / 1888 ** (2 / 3) = 0.458``; the published pair (18 at 188, 70 at 1888) is not yet
    on the asymptote (local exponent 0.589).

    Parameters
    ----------
    tau : float or array_like
        Dimensionless pressure.
    prefactor : float
        ``m_NT / tau^(2/3)``.

    Returns
    -------
    ndarray
        ``m_NT`` (real).
    """
    return _positive("prefactor", prefactor) * _positive("tau", tau) ** (2.0 / 3.0)


def near_threshold_critical_depth(tau, prefactor):
    """Onset indentation for ``tau >> 1``: ``delta_c = delta_c^inf + prefactor tau^(-2/3)``.

    eqn:NTscalings, with ``delta_c^inf = 2.5199`` (:data:`DELTA_C_INF`); the prefactor is not
    published.

    Parameters
    ----------
    tau : float or array_like
        Dimensionless pressure.
    prefactor : float
        ``(delta_c - delta_c^inf) tau^(2/3)``.

    Returns
    -------
    ndarray
        ``delta_c`` (dimensionless).
    """
    return DELTA_C_INF + _positive("prefactor", prefactor) * _positive("tau", tau) ** (-2.0 / 3.0)
