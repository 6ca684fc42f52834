r"""Near-threshold (NT) analysis: linear stability of the axisymmetric state to ``cos(m theta)``.

Paper section 3 (EQ:linear perturbation_dimension).  The axisymmetric equilibrium
(:mod:`femshell.reference.axisym`) is perturbed by

    W = W0 + W1(rho) cos(m theta),  U_r = U0 + U1(rho) cos(m theta),  U_theta = V1(rho) sin(m theta)

(displacement form).  The second variation of the planform energy restricted to that Fourier
mode is the quadratic form (the theta-integral gives the factor pi, m >= 2)

.. math::

    Q_m = \pi \int \Big\{ \tau^{-2} \big[ (\Delta w)^2
          - 2(1-\nu) \det\nabla\nabla w \big] + \sigma^{(0)} : \nabla w \otimes \nabla w
          + \varepsilon^{(1)} : C : \varepsilon^{(1)} \Big\} \rho\, d\rho

with the linearized strains of EQ:err, EQ:ett, EQ:ert about ``W0``.  The state is stable to mode
``m`` while ``Q_m`` is positive definite; ``delta_c(m)`` is the smallest depth where it stops
being so, ``delta_c(tau) = min_m delta_c(m)`` and ``m_c`` the minimizer (the paper's ``m_NT``).
``Q_m`` is a polynomial of degree 4 in ``m``: its five coefficient matrices are assembled once
per state, and definiteness is decided by a banded Cholesky factorization (inertia test).

Units: depths dimensionless (``delta R / l_p^2``), ``m`` the azimuthal wave number.
"""

import dataclasses

import numpy as np
import scipy.linalg as sla

from femshell.reference.axisym import UNBOUNDED_RADIUS, Indentation, RadialMesh, W_FIELD

__all__ = ["ModeForms", "NTOnset", "mode_forms", "is_stable", "near_threshold_onset",
           "critical_depth"]

W1, U1, V1 = 0, 1, 2  # perturbation fields


def _add_square(A, coef, L1, L2=None):
    """``A += coef * sym(L1 (x) L2)`` for linear functionals polynomial in m.

    A functional is a list of ``(coef, power of m, field, derivative)``; ``A`` has shape
    (5, n_elements, n_quad, 9, 9), indexed by the power of m and (field, derivative) pairs.
    """
    for c1, p1, f1, d1 in L1:
        for c2, p2, f2, d2 in (L1 if L2 is None else L2):
            term = 0.5 * coef * c1 * c2
            A[p1 + p2, :, :, 3 * f1 + d1, 3 * f2 + d2] += term
            A[p1 + p2, :, :, 3 * f2 + d2, 3 * f1 + d1] += term


@dataclasses.dataclass
class ModeForms:
    """Second variation ``Q_m = sum_k m^k K[k]`` about one axisymmetric state.

    Attributes
    ----------
    banded : ndarray, shape (5, bandwidth + 1, n_free)
        Upper banded storage (LAPACK) of the coefficient matrices on the free dofs.
    delta : float
        Depth of the base state.
    """

    banded: np.ndarray
    delta: float
    mesh: RadialMesh = dataclasses.field(repr=False, default=None)
    free: np.ndarray = dataclasses.field(repr=False, default=None)

    def matrix(self, m):
        """Banded ``Q_m`` for wave number ``m``, shape (bandwidth + 1, n_free)."""
        return sum(m**k * self.banded[k] for k in range(5))

    def quadratic(self, m, x):
        """``Q_m`` of the perturbation dofs ``x`` (shape (mesh.n_dofs,), fields W1, U1, V1).

        ``x`` must vanish on the constrained dofs; ``Q_m = x^T K(m) x``.
        """
        ab, z = self.matrix(m), x[self.free]
        u = ab.shape[0] - 1
        Kz = ab[u] * z
        for k in range(1, u + 1):  # upper diagonal k and its mirror
            Kz[:-k] += ab[u - k, k:] * z[k:]
            Kz[k:] += ab[u - k, k:] * z[:-k]
        return float(z @ Kz)

    def stable(self, m):
        """True where ``Q_m`` is positive definite (Cholesky succeeds)."""
        try:
            sla.cholesky_banded(self.matrix(m), lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            return False
        return True


def _to_banded(K, free):
    K = K[free][:, free].tocoo()
    u = int(np.max(K.col - K.row))
    ab = np.zeros((u + 1, K.shape[0]))
    upper = K.col >= K.row
    np.add.at(ab, (u + K.row[upper] - K.col[upper], K.col[upper]), K.data[upper])
    return ab


def mode_forms(state):
    """Coefficient matrices of the second variation about the axisymmetric ``state``.

    Parameters
    ----------
    state : femshell.reference.axisym.AxisymState
        Equilibrium (mesh, tau, nu, indenter and dofs are read from it).

    Returns
    -------
    ModeForms
    """
    return _mode_forms(state, state.dofs, state.delta)


def _mode_forms(setting, x, delta):
    """Second variation about the dofs ``x`` of ``setting`` (an Indentation or AxisymState).

    Boundary conditions of the perturbation: ``W1 = W1' = U1 = V1 = 0`` at the pole (m >= 2
    regularity) and at the outer edge (clamped cap; for the unbounded shell the truncation
    radius, far outside the mode), ``W1 = W1' = 0`` under a flat punch.
    """
    base = setting.mesh
    nu, tau = setting.nu, setting.tau
    D = 0.0 if not np.isfinite(tau) else tau**-2.0
    mesh = RadialMesh(base.rho, 3)
    r = mesh.rho_q
    ne, nq = r.shape
    y0 = base.evaluate(x)
    e_rr0 = y0[..., 1, 1] + 0.5 * y0[..., W_FIELD, 1] ** 2 + y0[..., W_FIELD, 0]  # EQ:err
    e_tt0 = y0[..., 1, 0] / r + y0[..., W_FIELD, 0]  # EQ:ett
    s_rr = (e_rr0 + nu * e_tt0) / (1 - nu**2)
    s_tt = (e_tt0 + nu * e_rr0) / (1 - nu**2)
    slope0 = y0[..., W_FIELD, 1]
    one = np.ones_like(r)

    def functional(*terms):
        """sum of coef * m^power * (field, derivative)."""
        return list(terms)

    # bending: (Lap w)^2 - 2(1-nu) det(grad grad w), theta-averaged  (EQ:Vertical_nondim.)
    lap = functional((one, 0, W1, 2), (1 / r, 0, W1, 1), (-1 / r**2, 2, W1, 0))
    curv_tt = functional((1 / r, 0, W1, 1), (-1 / r**2, 2, W1, 0))
    curv_rr = functional((one, 0, W1, 2))
    twist_m = functional((1 / r, 1, W1, 1), (-1 / r**2, 1, W1, 0))  # m (W1/rho)'
    A = np.zeros((5, ne, nq, 9, 9))
    _add_square(A, D * one, lap)
    _add_square(A, -2 * (1 - nu) * D * one, curv_rr, curv_tt)
    _add_square(A, 2 * (1 - nu) * D * one, twist_m)
    # prestress: sigma0 : grad w grad w
    _add_square(A, s_rr, functional((one, 0, W1, 1)))
    _add_square(A, s_tt, functional((1 / r, 1, W1, 0)))
    # linearized strains (EQ:err, EQ:ett, EQ:ert), Hooke's law
    e_rr = functional((one, 0, U1, 1), (slope0, 0, W1, 1), (one, 0, W1, 0))
    e_tt = functional((1 / r, 0, U1, 0), (1 / r, 1, V1, 0), (one, 0, W1, 0))
    shear = functional((-1 / r, 1, U1, 0), (one, 0, V1, 1), (-1 / r, 0, V1, 0),
                       (-slope0 / r, 1, W1, 0))  # 2 eps_rt
    _add_square(A, one / (1 - nu**2), e_rr)
    _add_square(A, one / (1 - nu**2), e_tt)
    _add_square(A, 2 * nu * one / (1 - nu**2), e_rr, e_tt)
    _add_square(A, one / (2 * (1 + nu)), shear)
    A *= (np.pi * r)[None, ..., None, None]

    last = mesh.rho.size - 1
    fixed = [mesh.dof(n, f, c) for n in (0, last) for f in (W1, U1, V1) for c in (0,)]
    fixed += [mesh.dof(0, W1, 1), mesh.dof(last, W1, 1)]
    if setting.indenter == "flat":
        on = np.nonzero(mesh.rho <= setting.punch_radius * (1 + 1e-12))[0]
        fixed += list(mesh.dof(on, W1, 0)) + list(mesh.dof(on, W1, 1))
    free = np.setdiff1d(np.arange(mesh.n_dofs), np.array(fixed))
    banded = np.array([_to_banded(mesh.assemble_matrix(A[k].reshape(ne, nq, 3, 3, 3, 3)), free)
                       for k in range(5)])
    width = max(b.shape[0] for b in banded)
    if any(b.shape[0] != width for b in banded):  # pad to a common bandwidth
        banded = np.array([np.vstack([np.zeros((width - b.shape[0], b.shape[1])), b])
                           for b in banded])
    return ModeForms(banded=banded, delta=float(delta), mesh=mesh, free=free)


def is_stable(state, m):
    """Whether the axisymmetric ``state`` (from :func:`femshell.reference.axisym.indentation_path`) is
    stable to the wave number ``m`` (an int >= 2, or an iterable of them)."""
    forms = mode_forms(state)
    ms = np.atleast_1d(m)
    out = np.array([forms.stable(int(k)) for k in ms])
    return bool(out[0]) if np.ndim(m) == 0 else out


@dataclasses.dataclass
class NTOnset:
    """Onset of wrinkling from the NT analysis.

    Attributes
    ----------
    delta_c : float
        Critical depth (first loss of definiteness over all ``m``).
    m_c : int
        Critical wave number (the paper's ``m_NT``).
    tau, nu, cap_radius : float
        Parameters (``cap_radius`` None: unbounded shell of truncation radius ``outer_radius``).
    outer_radius : float
        Outer radius of the computational domain (l_p).
    indenter : str
        "point" or "flat".
    m_range : tuple of int
        Wave numbers tested (inclusive).
    """

    delta_c: float
    m_c: int
    tau: float
    nu: float
    cap_radius: float
    outer_radius: float
    indenter: str
    m_range: tuple


class _DepthScan:
    """Axisymmetric states and their mode forms on demand, continued from the closest depth."""

    def __init__(self, setting):
        self.setting = setting
        self.known = {0.0: setting.pressurized.dofs.copy()}
        self.forms = {}

    def at(self, delta):
        if delta not in self.forms:
            start = max(d for d in self.known if d <= delta)
            x, _ = self.setting.advance(self.known[start].copy(), start, delta)
            self.known[delta] = x
            self.forms[delta] = _mode_forms(self.setting, x, delta)
        return self.forms[delta]


def _default_m_range(tau):
    top = 40 if not np.isfinite(tau) else int(2.5 * tau ** (2.0 / 3.0)) + 20
    return 2, top


def near_threshold_onset(tau, nu=0.3, cap_radius=None, indenter="point", punch_radius=None,
                         m_range=None, delta_start=2.0, delta_step=0.1, tol=1e-6, refine=1.0,
                         outer_radius=UNBOUNDED_RADIUS):
    """Critical depth ``delta_c`` and wave number ``m_c`` of the NT analysis.

    Scans the depth upward from ``delta_start`` in steps ``delta_step`` until some wave number
    in ``m_range`` (default ``2 .. 2.5 tau^(2/3) + 20``) is unstable, then bisects to ``tol``.

    Parameters
    ----------
    tau, nu : float
        Dimensionless pressure and Poisson's ratio.
    cap_radius : float or None
        Clamped cap radius (l_p); None for the paper's unbounded shell, truncated at
        ``outer_radius`` (see :func:`femshell.reference.axisym.indentation_path`).
    indenter, punch_radius :
        As in :func:`femshell.reference.axisym.indentation_path`.

    Returns
    -------
    NTOnset
    """
    if not np.isfinite(tau):
        raise ValueError("the NT analysis needs a finite tau; the membrane limit is "
                         "femshell.reference.axisym.delta_c_membrane")
    far = cap_radius is None
    outer = outer_radius if far else float(cap_radius)
    setting = Indentation(tau, nu, outer, indenter, punch_radius, far, refine, None)
    lo_m, hi_m = m_range or _default_m_range(tau)
    if lo_m < 2:
        raise ValueError(f"wave numbers start at m = 2 (m = 0, 1 are not wrinkles), got {lo_m}")
    ms = np.arange(lo_m, hi_m + 1)
    scan = _DepthScan(setting)

    def unstable(delta, candidates):
        forms = scan.at(delta)
        return [m for m in candidates if not forms.stable(m)]

    if unstable(delta_start, ms):
        raise ValueError(f"already unstable at delta_start = {delta_start}; lower it")
    lo, hi = delta_start, delta_start + delta_step
    while True:
        bad = unstable(hi, ms)
        if bad:
            break
        lo, hi = hi, hi + delta_step
        if hi > 50.0:
            raise RuntimeError("no instability found up to delta = 50; widen m_range")
    if bad[-1] == ms[-1]:
        raise ValueError(f"the unstable band reaches m_range's top m = {ms[-1]}; raise it")
    candidates = np.arange(max(lo_m, bad[0] - 2), bad[-1] + 3)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        now = unstable(mid, candidates)
        if now:
            hi, bad = mid, now
        else:
            lo = mid
    # at hi the unstable band is one or a few m: take the one losing stability first
    if len(bad) == 1:
        m_c = bad[0]
    else:
        m_c = min(bad, key=lambda m: _critical_depth_between(scan, m, lo, hi))
    return NTOnset(delta_c=0.5 * (lo + hi), m_c=int(m_c), tau=tau, nu=nu, cap_radius=cap_radius,
                   outer_radius=outer, indenter=indenter, m_range=(lo_m, hi_m))


def _critical_depth_between(scan, m, lo, hi, tol=1e-9):
    """Bisection for ``delta_c(m)`` in ``[lo, hi]`` (stable at lo, unstable at hi)."""
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if scan.at(mid).stable(m):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def critical_depth(tau, m, nu=0.3, cap_radius=None, indenter="point", punch_radius=None,
                   delta_start=2.0, delta_step=0.1, tol=1e-6, refine=1.0,
                   outer_radius=UNBOUNDED_RADIUS):
    """``delta_c(m)`` for each wave number in ``m`` (the neutral curve of the NT analysis).

    Parameters are those of :func:`near_threshold_onset`; ``m`` is an int >= 2 or an array of
    them.  Each ``delta_c(m)`` is bracketed by steps ``delta_step`` from ``delta_start`` and
    bisected to ``tol``.

    Returns
    -------
    ndarray, shape like ``m``
    """
    far = cap_radius is None
    outer = outer_radius if far else float(cap_radius)
    setting = Indentation(tau, nu, outer, indenter, punch_radius, far, refine, None)
    scan = _DepthScan(setting)
    out = []
    for k in np.atleast_1d(m):
        lo, hi = delta_start, delta_start + delta_step
        if not scan.at(lo).stable(int(k)):
            raise ValueError(f"mode {k} already unstable at delta_start = {delta_start}")
        while scan.at(hi).stable(int(k)):
            lo, hi = hi, hi + delta_step
            if hi > 50.0:
                raise RuntimeError(f"mode {k} stays stable up to delta = 50")
        out.append(_critical_depth_between(scan, int(k), lo, hi, tol))
    return np.array(out) if np.ndim(m) else out[0]
