r"""Axisymmetric Föppl–von Kármán shallow shell: pressurize, then indent at the pole.

The 1D counterpart of the 2D model, used on its own (stress profiles, the membrane limit) and as
the base state of the near-threshold analysis (:mod:`femshell.reference.near_threshold`).

Everything is dimensionless (paper units): radius ``rho`` in ``l_p``, deflection
``W = R w / l_p^2``, radial displacement ``U = R^2 u_r / l_p^3``, stresses in units of ``p R``,
force ``F / (p l_p^2)``, energy in units of ``p l_p^4 / R`` (the planform energy below, unit
stretching modulus).

The axisymmetric state minimizes (paper EQ:Vertical_nondimensionalized,
EQ:Radial_nondimensionalized, EQ:err, EQ:ett with d/dtheta = 0 are its Euler-Lagrange equations)

.. math::

    \Pi[W, U] = 2\pi \int_0^L \Big\{ \tfrac12 \tau^{-2} \big[ (W'' + W'/\rho)^2
        - 2(1-\nu) W'' W'/\rho \big] + \tfrac12 \sigma:\varepsilon - W \Big\} \rho\, d\rho

with :math:`\varepsilon_{rr} = U' + \tfrac12 W'^2 + W`,
:math:`\varepsilon_{\theta\theta} = U/\rho + W` and plane-stress Hooke's law.

Discretization: cubic Hermite (C1) finite elements for both ``W`` and ``U`` on a graded radial
mesh (geometric towards the pole, the clamped edge and a punch rim, where the bending boundary
layers of width ``~ 1/(tau sigma^(1/2))`` sit), Gauss quadrature with 5 points per element and
Newton's method on the exact discrete Hessian.  The indentation depth is
imposed as a displacement constraint; the force is the reaction, ``F = dPi/d delta`` exactly for
the discrete energy.  ``tau = inf`` drops the bending term (membrane limit).
"""

import dataclasses

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq, minimize_scalar

__all__ = [
    "AxisymState",
    "Indentation",
    "RadialMesh",
    "radial_mesh",
    "pressurized_deflection",
    "solve_cap",
    "solve_unbounded",
    "solve_membrane",
    "indentation_path",
    "delta_c_membrane",
    "stress_profiles",
    "force_from_vertical_balance",
]

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(5)
_GAUSS_X = 0.5 * (_GAUSS_X + 1.0)  # on [0, 1]
_GAUSS_W = 0.5 * _GAUSS_W

W_FIELD, U_FIELD = 0, 1  # field numbers of the axisymmetric problem
UNBOUNDED_RADIUS = 30.0  # default outer radius standing in for the unbounded shell (l_p)


def pressurized_deflection(nu):
    """Uniform deflection of the pressurized unbounded shell, ``W0 = (1 - nu) / 2``.

    With ``U = 0`` it gives the isotropic Laplace tension ``sigma = I / 2`` (paper, far-field
    condition ``sigma_rr, sigma_tt -> pR/2``).
    """
    return 0.5 * (1.0 - nu)


# --------------------------------------------------------------------------------------------
# Hermite cubic elements on a radial mesh
# --------------------------------------------------------------------------------------------


class RadialMesh:
    """Cubic Hermite finite elements for ``n_fields`` scalar fields on the nodes ``rho``.

    Every field has two dofs per node, value and radial derivative; dofs are numbered node by
    node, ``dof = (2 * n_fields) * node + 2 * field + component`` (component 0 value, 1 slope),
    so that matrices are banded with half bandwidth ``4 * n_fields - 1``.

    Parameters
    ----------
    rho : ndarray, shape (n_nodes,)
        Strictly increasing node radii, ``rho[0] = 0`` (l_p).
    n_fields : int
        Number of Hermite fields (2 for ``W, U``; 3 for the perturbation ``W1, U1, V1``).
    """

    def __init__(self, rho, n_fields):
        rho = np.asarray(rho, dtype=float)
        if rho.ndim != 1 or rho.size < 3 or np.any(np.diff(rho) <= 0.0):
            raise ValueError("rho must be a strictly increasing 1D array of at least 3 radii")
        self.rho = rho
        self.n_fields = int(n_fields)
        self.n_dofs = 2 * self.n_fields * rho.size
        h = np.diff(rho)
        self.h = h
        xi = _GAUSS_X
        self.rho_q = rho[:-1, None] + h[:, None] * xi[None, :]  # (ne, nq)
        self.dx = h[:, None] * _GAUSS_W[None, :]  # (ne, nq) quadrature weights, no rho factor
        one = np.ones_like(xi)
        # B[e, q, k, d]: d-th derivative of local shape function k (v0, s0, v1, s1)
        hh = h[:, None]
        B = np.empty((h.size, xi.size, 4, 3))
        B[:, :, 0, 0] = 1 - 3 * xi**2 + 2 * xi**3
        B[:, :, 0, 1] = (-6 * xi + 6 * xi**2) / hh
        B[:, :, 0, 2] = (-6 * one + 12 * xi) / hh**2
        B[:, :, 1, 0] = hh * (xi - 2 * xi**2 + xi**3)
        B[:, :, 1, 1] = 1 - 4 * xi + 3 * xi**2
        B[:, :, 1, 2] = (-4 * one + 6 * xi) / hh
        B[:, :, 2, 0] = 3 * xi**2 - 2 * xi**3
        B[:, :, 2, 1] = (6 * xi - 6 * xi**2) / hh
        B[:, :, 2, 2] = (6 * one - 12 * xi) / hh**2
        B[:, :, 3, 0] = hh * (-(xi**2) + xi**3)
        B[:, :, 3, 1] = -2 * xi + 3 * xi**2
        B[:, :, 3, 2] = (-2 * one + 6 * xi) / hh
        self.B = B
        nf = self.n_fields
        # G[e, q, (f, d), (f', k)] = delta_ff' B[e, q, k, d]: local dofs -> field derivatives
        G = np.zeros((h.size, xi.size, nf, 3, nf, 4))
        for fi in range(nf):
            G[:, :, fi, :, fi, :] = np.swapaxes(B, 2, 3)
        self.G = G.reshape(h.size, xi.size, 3 * nf, 4 * nf)
        e = np.arange(h.size)
        f = np.arange(self.n_fields)
        stride = 2 * self.n_fields
        # local (e, f, k) -> global dof
        node = e[:, None, None] + np.array([0, 0, 1, 1])[None, None, :]
        comp = np.array([0, 1, 0, 1])[None, None, :]
        self.elem_dofs = node * stride + 2 * f[None, :, None] + comp  # (ne, nf, 4)

    def dof(self, node, field, component=0):
        """Global index of the value (component 0) or slope (1) of ``field`` at ``node``."""
        return (2 * self.n_fields) * np.asarray(node) + 2 * field + component

    def evaluate(self, x):
        """Fields and their first two derivatives at the quadrature points.

        Returns
        -------
        ndarray, shape (n_elements, n_quad, n_fields, 3)
        """
        ne, nq = self.dx.shape
        loc = x[self.elem_dofs].reshape(ne, 1, -1, 1)
        return (self.G @ loc).reshape(ne, nq, self.n_fields, 3)

    def assemble_vector(self, g):
        """``sum_q dx g . B``: load vector from ``g`` of shape (n_elements, n_quad, n_fields, 3)."""
        ne, nq = self.dx.shape
        gq = (g * self.dx[..., None, None]).reshape(ne, nq, 1, -1)
        loc = (gq @ self.G).sum(axis=1)
        return np.bincount(self.elem_dofs.ravel(), loc.ravel(), minlength=self.n_dofs)

    def assemble_matrix(self, A):
        """Sparse matrix of the quadratic form ``sum_q dx y^T A y``.

        Parameters
        ----------
        A : ndarray, shape (n_elements, n_quad, n_fields, 3, n_fields, 3)
        """
        ne, nq = self.dx.shape
        n = 3 * self.n_fields
        Aq = A.reshape(ne, nq, n, n) * self.dx[..., None, None]
        loc = (np.swapaxes(self.G, 2, 3) @ Aq @ self.G).sum(axis=1)  # (ne, 4nf, 4nf)
        d = self.elem_dofs.reshape(ne, -1)
        rows = np.broadcast_to(d[:, :, None], loc.shape).ravel()
        cols = np.broadcast_to(d[:, None, :], loc.shape).ravel()
        return sp.csr_matrix((loc.ravel(), (rows, cols)), shape=(self.n_dofs, self.n_dofs))

    def spline(self, x, field):
        """C1 piecewise-cubic callable of ``field`` (exactly the finite-element interpolant)."""
        nodes = np.arange(self.rho.size)
        return CubicHermiteSpline(self.rho, x[self.dof(nodes, field, 0)],
                                  x[self.dof(nodes, field, 1)])


def radial_mesh(outer_radius, tau=np.inf, refine=1.0, punch_radius=None, core_spacing=0.01,
                far_spacing=0.1, growth=0.1, pole_spacing=None):
    """Graded radial nodes on ``[0, outer_radius]`` for the Hermite elements.

    The spacing is ``core_spacing`` for ``rho <= 3`` and grows linearly to ``far_spacing``
    beyond; it shrinks geometrically (ratio ``1 + growth``) towards the pole (down to
    ``pole_spacing``), the outer edge and the punch rim (down to a tenth of the bending
    boundary-layer width ``2^(1/2)/tau``).  All lengths scale with ``1/refine``.

    The default ``pole_spacing`` is ``min(1e-6, 1e-2 tau^(-3/2))``: under a point load the
    membrane's ``sigma ~ rho^(-2/3)`` gives way to the bending core ``W ~ rho^2 log rho`` at
    ``rho ~ tau^(-3/2)``, which the first elements must resolve (with a fixed ``1e-6`` the
    force loses its convergence order at large ``tau``).

    Parameters
    ----------
    outer_radius : float
        Cap radius ``L`` (l_p).
    tau : float
        Dimensionless pressure; sets the boundary-layer spacing (``inf``: membrane, 1e-3).
    refine : float
        Refinement factor (2 halves every spacing).
    punch_radius : float, optional
        Rim of a flat punch, inserted as a node.

    Returns
    -------
    ndarray, shape (n_nodes,)
    """
    if not outer_radius > 0.0:
        raise ValueError(f"outer_radius must be positive, got {outer_radius!r}")
    if not refine > 0.0:
        raise ValueError(f"refine must be positive, got {refine!r}")
    layer = 1e-3 if not np.isfinite(tau) else min(1e-3, 0.1 * np.sqrt(2.0) / tau)
    if pole_spacing is None:
        pole_spacing = 1e-6 if not np.isfinite(tau) else min(1e-6, 1e-2 * tau**-1.5)
    g = growth / refine
    focus = [(0.0, pole_spacing / refine), (outer_radius, layer / refine)]
    if punch_radius is not None:
        if not 0.0 < punch_radius < outer_radius:
            raise ValueError(f"punch_radius must lie in (0, {outer_radius}), got {punch_radius!r}")
        focus.append((punch_radius, layer / refine))

    def spacing(r):
        bulk = (core_spacing + max(r - 3.0, 0.0) * 0.05) / refine
        bulk = min(bulk, max(far_spacing, core_spacing) / refine)
        return min([bulk] + [max(g * abs(r - rf), hf) for rf, hf in focus])

    stops = sorted(rf for rf, _ in focus)
    nodes = [0.0]
    for start, end in zip(stops[:-1], stops[1:]):
        seg = [start]
        while seg[-1] < end:
            seg.append(seg[-1] + spacing(seg[-1]))
        seg = np.asarray(seg)
        if len(seg) > 2 and (seg[-1] - end) > 0.5 * (seg[-1] - seg[-2]):
            seg = seg[:-1]  # drop the overshoot, stretch the rest
        seg = start + (seg - start) * (end - start) / (seg[-1] - start)
        nodes.extend(seg[1:])
    return np.asarray(nodes)


# --------------------------------------------------------------------------------------------
# Energy of the axisymmetric state
# --------------------------------------------------------------------------------------------


def _strains(y, rho, nu):
    """Membrane strains and stresses at quadrature points.  (EQ:err, EQ:ett with d/dtheta = 0)"""
    w, a = y[..., W_FIELD, 0], y[..., W_FIELD, 1]
    u, p = y[..., U_FIELD, 0], y[..., U_FIELD, 1]
    e_rr = p + 0.5 * a**2 + w  # EQ:err
    e_tt = u / rho + w  # EQ:ett
    s_rr = (e_rr + nu * e_tt) / (1.0 - nu**2)
    s_tt = (e_tt + nu * e_rr) / (1.0 - nu**2)
    return e_rr, e_tt, s_rr, s_tt


def _energy_density_gradient(mesh, x, tau, nu, load=1.0):
    """Energy density and its gradient wrt (W, W', W'', U, U', U'') at the quadrature points."""
    D = 0.0 if not np.isfinite(tau) else tau**-2.0
    y = mesh.evaluate(x)
    r = mesh.rho_q
    w, a, b = y[..., W_FIELD, 0], y[..., W_FIELD, 1], y[..., W_FIELD, 2]
    e_rr, e_tt, s_rr, s_tt = _strains(y, r, nu)
    # bending: (W'' + W'/rho)^2 - 2(1-nu) W'' W'/rho = W''^2 + 2 nu W'' W'/rho + (W'/rho)^2
    bend = 0.5 * D * (b**2 + 2 * nu * a * b / r + (a / r) ** 2)
    dens = bend + 0.5 * (s_rr * e_rr + s_tt * e_tt) - load * w
    g = np.zeros_like(y)
    g[..., W_FIELD, 0] = s_rr + s_tt - load
    g[..., W_FIELD, 1] = D * (a / r**2 + nu * b / r) + s_rr * a
    g[..., W_FIELD, 2] = D * (b + nu * a / r)
    g[..., U_FIELD, 0] = s_tt / r
    g[..., U_FIELD, 1] = s_rr
    return dens, g


def _energy(mesh, x, tau, nu, need=2, load=1.0):
    """Energy ``Pi`` (2 pi included), its gradient and Hessian on the dofs ``x``.

    ``load`` scales the pressure work (a homotopy parameter for inflating the clamped cap).
    """
    dens, g = _energy_density_gradient(mesh, x, tau, nu, load)
    r = mesh.rho_q
    scale = 2 * np.pi * r
    energy = np.sum(mesh.dx * scale * dens)
    if need == 0:
        return energy
    grad = mesh.assemble_vector(g * scale[..., None, None])
    if need == 1:
        return energy, grad
    # Hessian: J^T C J + s_rr d2(e_rr)/dW'^2 + bending
    D = 0.0 if not np.isfinite(tau) else tau**-2.0
    y = mesh.evaluate(x)
    a = y[..., W_FIELD, 1]
    s_rr = _strains(y, r, nu)[2]
    ne, nq = r.shape
    J = np.zeros((ne, nq, 2, 2, 3))  # strain (rr, tt) wrt (field, derivative)
    J[..., 0, W_FIELD, 0] = 1.0
    J[..., 0, W_FIELD, 1] = a
    J[..., 0, U_FIELD, 1] = 1.0
    J[..., 1, W_FIELD, 0] = 1.0
    J[..., 1, U_FIELD, 0] = 1.0 / r
    C = np.array([[1.0, nu], [nu, 1.0]]) / (1.0 - nu**2)
    Jm = J.reshape(ne, nq, 2, 6)
    A = (np.swapaxes(Jm, 2, 3) @ C @ Jm).reshape(ne, nq, 2, 3, 2, 3)
    A[..., W_FIELD, 1, W_FIELD, 1] += s_rr + D / r**2
    A[..., W_FIELD, 1, W_FIELD, 2] += D * nu / r
    A[..., W_FIELD, 2, W_FIELD, 1] += D * nu / r
    A[..., W_FIELD, 2, W_FIELD, 2] += D
    hess = mesh.assemble_matrix(A * scale[..., None, None, None, None])
    return energy, grad, hess


def _far_field_energy(mesh, x, nu, need=2):
    """Energy of the unbounded exterior ``rho > R`` seen through ``U(R)`` (2 pi included).

    Outside the domain the deflection perturbation has decayed and the in-plane field is the
    Lamé solution ``U = U(R) R / rho`` under the far tension 1/2: its energy minus the work of
    the far tension is ``-pi R U(R) + pi U(R)^2 / (1 + nu)``, so that the natural condition
    at ``R`` is ``sigma_rr = 1/2 - U / ((1 + nu) R)``.
    """
    R = mesh.rho[-1]
    i = mesh.dof(mesh.rho.size - 1, U_FIELD, 0)
    u = x[i]
    energy = -np.pi * R * u + np.pi * u**2 / (1.0 + nu)
    if need == 0:
        return energy
    grad = np.zeros(mesh.n_dofs)
    grad[i] = -np.pi * R + 2 * np.pi * u / (1.0 + nu)
    if need == 1:
        return energy, grad
    hess = sp.csr_matrix(([2 * np.pi / (1.0 + nu)], ([i], [i])), shape=(mesh.n_dofs,) * 2)
    return energy, grad, hess


class _Problem:
    """Discrete energy with its constraints: the thing Newton minimizes."""

    def __init__(self, mesh, tau, nu, far_field):
        self.mesh, self.tau, self.nu, self.far_field = mesh, tau, nu, far_field
        self.load = 1.0

    def __call__(self, x, need=2):
        out = _energy(self.mesh, x, self.tau, self.nu, need, self.load)
        if not self.far_field:
            return out
        extra = _far_field_energy(self.mesh, x, self.nu, need)
        if need == 0:
            return out + extra
        return tuple(o + e for o, e in zip(out, extra))


def _newton(problem, x, fixed, tol=1e-10, max_iter=60):
    """Damped Newton minimization over the free dofs; ``x[fixed]`` is held.

    Converged when the full Newton step is below ``tol`` (relative to ``max|x|``), or when it
    has stopped shrinking below ``1e3 tol``: the round-off floor of the graded mesh.
    Returns the converged dofs and the number of iterations.  Raises RuntimeError if the
    Hessian is singular or the iteration does not converge (reduce the depth step).
    """
    free = np.setdiff1d(np.arange(x.size), fixed)
    previous = np.inf
    for it in range(1, max_iter + 1):
        scale = max(1.0, np.max(np.abs(x)))
        energy, grad, hess = problem(x)
        K = hess[free][:, free].tocsc()
        dx = spla.spsolve(K, -grad[free])
        if not np.all(np.isfinite(dx)):
            raise RuntimeError(f"singular tangent at Newton iteration {it}")
        step = 1.0
        while True:
            trial = x.copy()
            trial[free] += step * dx
            e_trial = problem(trial, need=0)
            if e_trial <= energy + 1e-13 * abs(energy) or step < 1e-4:
                break
            step *= 0.5
        x = trial
        size = np.max(np.abs(dx)) / scale
        if step == 1.0 and (size < tol or (size < 1e3 * tol and size > 0.5 * previous)):
            return x, it
        previous = size if step == 1.0 else np.inf
    raise RuntimeError(f"Newton did not converge in {max_iter} iterations")


# --------------------------------------------------------------------------------------------
# States
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class AxisymState:
    """One converged axisymmetric equilibrium.

    Attributes
    ----------
    tau, nu : float
        Dimensionless pressure (``inf``: membrane) and Poisson's ratio.
    delta : float
        Indentation depth, measured from the pressurized state.
    rho : ndarray, shape (n,)
        Mesh nodes (l_p).
    W, dW, d2W : ndarray, shape (n,)
        Total deflection (pressurization included), its slope and curvature at the nodes
        (``d2W`` is the right-hand limit; it is discontinuous across elements).
    U, dU : ndarray, shape (n,)
        Radial displacement and its derivative.
    sigma_rr, sigma_tt : ndarray, shape (n,)
        Radial and hoop stress (units of p R).
    force : float
        Indentation force ``F / (p l_p^2) = dPi / d delta`` (0 for the pressurized state).
    energy : float
        Total potential energy ``Pi`` (2 pi included).
    newton_iterations : int
    mesh : RadialMesh
    dofs : ndarray, shape (mesh.n_dofs,)
    W_pressurized_pole : float
        Pole deflection of the pressurized state, ``W(0) = W_pressurized_pole - delta``.
    W_pressurized : ndarray, shape (n,)
        Deflection of the pressurized state at the nodes; ``W - W_pressurized`` is the
        indentation profile measured from it (the paper's ``W`` for the unbounded shell).
    indenter, punch_radius, far_field :
        The setting (see :func:`indentation_path`).
    """

    tau: float
    nu: float
    delta: float
    rho: np.ndarray
    W: np.ndarray
    dW: np.ndarray
    d2W: np.ndarray
    U: np.ndarray
    dU: np.ndarray
    sigma_rr: np.ndarray
    sigma_tt: np.ndarray
    force: float
    energy: float
    newton_iterations: int
    mesh: RadialMesh = dataclasses.field(repr=False)
    dofs: np.ndarray = dataclasses.field(repr=False)
    W_pressurized_pole: float = 0.0
    W_pressurized: np.ndarray = dataclasses.field(repr=False, default=None)
    indenter: str = "point"
    punch_radius: float = None
    far_field: bool = False

    def deflection(self, rho):
        """Total deflection ``W(rho)``, callable on any radii, shape like ``rho``."""
        return self.mesh.spline(self.dofs, W_FIELD)(rho)

    def slope(self, rho):
        """``W'(rho)``."""
        return self.mesh.spline(self.dofs, W_FIELD)(rho, 1)

    def radial_displacement(self, rho):
        """``U(rho)``."""
        return self.mesh.spline(self.dofs, U_FIELD)(rho)

    def _stresses(self, rho):
        rho = np.asarray(rho, dtype=float)
        sw, su = self.mesh.spline(self.dofs, W_FIELD), self.mesh.spline(self.dofs, U_FIELD)
        w, a, p = sw(rho), sw(rho, 1), su(rho, 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u_over_r = np.where(rho > 0.0, su(rho) / np.where(rho > 0, rho, 1.0), p)
        e_rr = p + 0.5 * a**2 + w  # EQ:err
        e_tt = u_over_r + w  # EQ:ett
        nu = self.nu
        return (e_rr + nu * e_tt) / (1 - nu**2), (e_tt + nu * e_rr) / (1 - nu**2)

    def radial_stress(self, rho):
        """``sigma_rr(rho)`` (units of p R), shape like ``rho``."""
        return self._stresses(rho)[0]

    def hoop_stress(self, rho):
        """``sigma_tt(rho)`` (units of p R), shape like ``rho``."""
        return self._stresses(rho)[1]


def _state_from_dofs(mesh, x, tau, nu, delta, force, energy, iterations, **extra):
    n = np.arange(mesh.rho.size)
    W, dW = x[mesh.dof(n, W_FIELD, 0)], x[mesh.dof(n, W_FIELD, 1)]
    U, dU = x[mesh.dof(n, U_FIELD, 0)], x[mesh.dof(n, U_FIELD, 1)]
    rho = mesh.rho
    u_over_r = np.empty_like(U)
    u_over_r[1:] = U[1:] / rho[1:]
    u_over_r[0] = dU[0]
    e_rr = dU + 0.5 * dW**2 + W  # EQ:err
    e_tt = u_over_r + W  # EQ:ett
    s_rr = (e_rr + nu * e_tt) / (1 - nu**2)
    s_tt = (e_tt + nu * e_rr) / (1 - nu**2)
    d2W = mesh.spline(x, W_FIELD)(rho, 2)
    return AxisymState(tau=tau, nu=nu, delta=delta, rho=rho, W=W, dW=dW, d2W=d2W, U=U, dU=dU,
                       sigma_rr=s_rr, sigma_tt=s_tt, force=force, energy=energy,
                       newton_iterations=iterations, mesh=mesh, dofs=x.copy(), **extra)


def _check_parameters(tau, nu):
    if not (tau > 0.0):
        raise ValueError(f"tau must be positive (np.inf for the membrane limit), got {tau!r}")
    if not (-1.0 < nu < 0.5):
        raise ValueError(f"Poisson's ratio nu must lie in (-1, 0.5) (plane stress, "
                         f"e.g. 0.3), got {nu!r}")


class Indentation:
    """One axisymmetric setting: mesh, constraints, pressurized state and depth continuation.

    Most users call :func:`indentation_path`; this class is the reusable piece beneath it
    (the NT analysis continues its states in depth through :meth:`advance`).

    Parameters
    ----------
    tau, nu : float
        Dimensionless pressure (``np.inf``: membrane) and Poisson's ratio.
    outer_radius : float
        Cap radius, or truncation radius of the unbounded shell (l_p).
    indenter : {"point", "flat"}
    punch_radius : float or None
        Flat-punch radius (l_p).
    far_field : bool
        False: clamped cap (``W = W' = U = 0`` at the edge for the unstressed cap).
        True: unbounded shell (edge held at the pressurized state, exact Lamé exterior).
    refine : float
        Mesh refinement factor of :func:`radial_mesh` (ignored when ``mesh`` is given).
    mesh : array_like or None
        Radial nodes to use instead of :func:`radial_mesh`.

    Attributes
    ----------
    pressurized : AxisymState
        The inflated state (``delta = 0``), reference of every depth.
    """

    def __init__(self, tau, nu, outer_radius, indenter, punch_radius, far_field, refine, mesh):
        _check_parameters(tau, nu)
        if indenter not in ("point", "flat"):
            raise ValueError(f"indenter must be 'point' or 'flat', got {indenter!r}")
        if indenter == "flat" and not (punch_radius and punch_radius > 0.0):
            raise ValueError(f"a flat indenter needs punch_radius > 0 (l_p), got {punch_radius!r}")
        if indenter == "point":
            punch_radius = None
        if mesh is None:
            mesh = radial_mesh(outer_radius, tau, refine, punch_radius)
        else:
            mesh = np.asarray(mesh, dtype=float)
            if punch_radius is not None and not np.any(np.isclose(mesh, punch_radius)):
                raise ValueError("a given mesh must contain punch_radius as a node")
        self.mesh = RadialMesh(mesh, 2)
        self.tau, self.nu, self.far_field = tau, nu, far_field
        self.indenter, self.punch_radius = indenter, punch_radius
        self.problem = _Problem(self.mesh, tau, nu, far_field)
        m, last = self.mesh, self.mesh.rho.size - 1
        # regularity at the pole: U(0) = 0, W'(0) = 0 (no cusp; not imposed on a membrane)
        base = [m.dof(0, U_FIELD, 0)]
        if np.isfinite(tau):
            base.append(m.dof(0, W_FIELD, 1))
        # outer edge: clamped (cap) or held at the pressurized state (unbounded)
        base += [m.dof(last, W_FIELD, 0)]
        if np.isfinite(tau):
            base.append(m.dof(last, W_FIELD, 1))
        if not far_field:
            base.append(m.dof(last, U_FIELD, 0))
        self.base_fixed = np.array(base)
        if indenter == "point":
            self.pushed = np.array([m.dof(0, W_FIELD, 0)])
            held = []
        else:
            on = np.nonzero(m.rho <= punch_radius * (1 + 1e-12))[0]
            self.pushed = m.dof(on, W_FIELD, 0)
            held = list(m.dof(on, W_FIELD, 1))
        self.indent_fixed = np.unique(np.concatenate([self.pushed, held])).astype(int)
        self.pressurized = self._pressurize()

    def _pressurize(self):
        m = self.mesh
        W0 = pressurized_deflection(self.nu)
        x = np.zeros(m.n_dofs)
        n = np.arange(m.rho.size)
        if self.far_field:
            x[m.dof(n, W_FIELD, 0)] = W0  # exact: uniform, sigma = I/2
            it = 0
        else:
            x, it = self._inflate()
        energy = self.problem(x, need=0)
        return _state_from_dofs(m, x, self.tau, self.nu, 0.0, 0.0, energy, it,
                                W_pressurized_pole=x[m.dof(0, W_FIELD, 0)],
                                W_pressurized=x[m.dof(n, W_FIELD, 0)].copy(),
                                indenter=self.indenter, punch_radius=self.punch_radius,
                                far_field=self.far_field)

    def _inflate(self, first=0.05, max_halvings=12):
        """Clamped cap from the unstressed state, by continuation in the pressure work.

        The edge zone is nonlinear (a linear bending layer of width ``2^(1/2)/tau`` would need
        ``W'^2/2 >> 1``; the actual zone is ~1 l_p wide with ``max W' ~ 0.5`` for the default
        cap), and Newton from the unstressed cap at full load diverges.  So the load starts
        small and its step adapts (doubles on success, halves on failure).  The load factor
        is a homotopy only: the result is the state at load 1.
        """
        x = np.zeros(self.mesh.n_dofs)
        load, step, total, halvings = 0.0, first, 0, 0
        try:
            while load < 1.0:
                trial_load = min(1.0, load + step)
                self.problem.load = trial_load
                try:
                    x_new, it = _newton(self.problem, x, self.base_fixed, max_iter=30)
                except RuntimeError:
                    halvings += 1
                    if halvings > max_halvings:
                        raise RuntimeError("inflation of the clamped cap failed; "
                                           "try a finer mesh (refine > 1)") from None
                    step *= 0.5
                    continue
                x, load, total = x_new, trial_load, total + it
                step = min(2 * step, 1.0)
        finally:
            self.problem.load = 1.0
        return x, total

    def reaction(self, x):
        """Indentation force ``F = dPi/d delta``: the weak vertical residual tested with ``eta``.

        ``eta`` is a Hermite function equal to 1 on the indenter (slope 0) and decaying as
        ``cos^2`` to 0 one unit further out.  At equilibrium ``dPi[eta] = sum over the pushed
        dofs of dPi/dW``, the exact derivative of the discrete energy; written as a quadrature
        sum it avoids the round-off of the huge pole-element stiffness.
        """
        m = self.mesh
        ra = self.punch_radius or 0.0
        rb = ra + 1.0
        r = m.rho
        s = np.clip((r - ra) / (rb - ra), 0.0, 1.0)
        eta = np.zeros(m.n_dofs)
        n = np.arange(r.size)
        eta[m.dof(n, W_FIELD, 0)] = np.cos(0.5 * np.pi * s) ** 2
        eta[m.dof(n, W_FIELD, 1)] = -0.5 * np.pi / (rb - ra) * np.sin(np.pi * s)
        y_eta = m.evaluate(eta)
        _, g = _energy_density_gradient(m, x, self.tau, self.nu)
        return -float(np.sum(m.dx * 2 * np.pi * m.rho_q * np.sum(g * y_eta, axis=(-2, -1))))

    def advance(self, x, d_now, target, max_step=0.25):
        """Equilibrium dofs at depth ``target`` from the equilibrium ``x`` at depth ``d_now``.

        Steps of at most ``max_step`` with a tangent predictor, ``K_ff dx_f = -K_fc dx_c``.
        Returns the dofs and the Newton iterations of the last step.
        """
        fixed = np.unique(np.concatenate([self.base_fixed, self.indent_fixed]))
        free = np.setdiff1d(np.arange(self.mesh.n_dofs), fixed)
        it = 0
        n_steps = int(np.ceil(abs(target - d_now) / max_step - 1e-12))
        for d_next in np.linspace(d_now, target, n_steps + 1)[1:]:
            _, _, hess = self.problem(x)
            dc = np.zeros(x.size)
            dc[self.pushed] = -(d_next - d_now)
            guess = x + dc
            guess[free] += spla.spsolve(hess[free][:, free].tocsc(), -(hess @ dc)[free])
            x, it = _newton(self.problem, guess, fixed)
            d_now = d_next
        return x, it

    def state(self, x, delta, iterations=0):
        """The :class:`AxisymState` of the equilibrium dofs ``x`` at depth ``delta``."""
        if delta == 0.0:
            return self.pressurized
        return _state_from_dofs(
            self.mesh, x, self.tau, self.nu, float(delta), self.reaction(x),
            self.problem(x, need=0), iterations, W_pressurized_pole=self.pressurized.W[0],
            W_pressurized=self.pressurized.W,
            indenter=self.indenter, punch_radius=self.punch_radius, far_field=self.far_field)

    def solve(self, deltas, max_step=0.25):
        """States at the increasing depths ``deltas``, by tangent-predicted continuation."""
        deltas = np.atleast_1d(np.asarray(deltas, dtype=float))
        if np.any(deltas < 0.0) or np.any(np.diff(deltas) < 0.0):
            raise ValueError(f"depths must be non-negative and increasing, got {deltas!r}")
        x, d_now = self.pressurized.dofs.copy(), 0.0
        states = []
        for target in deltas:
            x, it = self.advance(x, d_now, target, max_step)
            d_now = target
            states.append(self.state(x, target, it))
        return states


def indentation_path(deltas, tau, nu=0.3, cap_radius=None, indenter="point", punch_radius=None,
                     refine=1.0, mesh=None, max_step=0.25):
    """Pressurize, then indent: axisymmetric states at the increasing depths ``deltas``.

    Parameters
    ----------
    deltas : array_like, shape (k,)
        Increasing depths, measured from the pressurized state (0 gives the pressurized state).
    tau : float
        Dimensionless pressure ``p R^2 / (E t B)^(1/2)``; ``np.inf`` for the membrane limit.
    nu : float
        Poisson's ratio.
    cap_radius : float or None
        Clamped cap of radius ``L`` (l_p): ``W = W' = U = 0`` at ``L`` for the unstressed cap,
        then inflated.  ``None``: the paper's unbounded shell, approximated on
        ``[0, UNBOUNDED_RADIUS]`` held at the pressurized state (``W = (1-nu)/2``, ``W' = 0``)
        with the exact exterior (Lamé) in-plane response.
    indenter : {"point", "flat"}
        Point: ``W(0) = W_p(0) - delta``, ``W'(0) = 0``.  Flat punch of radius ``punch_radius``:
        ``W = W_p - delta`` on ``rho <= punch_radius`` (rigid shift of the pressurized state,
        frictionless: ``U`` free under the punch).
    refine : float
        Mesh refinement factor (see :func:`radial_mesh`).
    mesh : array_like, optional
        Nodes to use instead of :func:`radial_mesh`.
    max_step : float
        Largest depth increment of the continuation.

    Returns
    -------
    list of AxisymState
    """
    far = cap_radius is None
    outer = UNBOUNDED_RADIUS if far else float(cap_radius)
    if mesh is not None:
        outer = float(np.asarray(mesh)[-1])
    if not far and not cap_radius > 0.0:
        raise ValueError(f"cap_radius must be positive (l_p) or None, got {cap_radius!r}")
    setting = Indentation(tau, nu, outer, indenter, punch_radius, far, refine, mesh)
    return setting.solve(deltas, max_step=max_step)


def solve_cap(tau, nu, cap_radius, delta, indenter="point", punch_radius=None, refine=1.0,
              mesh=None):
    """Clamped cap of radius ``cap_radius`` (l_p), pressurized then indented by ``delta``.

    See :func:`indentation_path` for the parameters.  ``delta = 0`` returns the pressurized
    cap, whose interior is ``sigma = I/2``, ``W = (1-nu)/2 + c``, ``U = -c rho`` (the clamped
    edge's boundary layer contracts the cap by ``c``).

    Returns
    -------
    AxisymState
    """
    return indentation_path([delta], tau, nu, cap_radius, indenter, punch_radius, refine,
                            mesh)[0]


def solve_unbounded(tau, nu, delta, indenter="point", punch_radius=None, outer_radius=None,
                    refine=1.0):
    """The paper's unbounded pressurized shell indented by ``delta`` (far field ``sigma -> I/2``).

    ``outer_radius`` (default :data:`UNBOUNDED_RADIUS`) is the truncation radius.
    """
    mesh = None
    if outer_radius is not None:
        mesh = radial_mesh(outer_radius, tau, refine,
                           punch_radius if indenter == "flat" else None)
    return indentation_path([delta], tau, nu, None, indenter, punch_radius, refine, mesh)[0]


def solve_membrane(nu, delta, cap_radius=None, refine=1.0):
    """Membrane limit ``tau -> inf`` (no bending) of the point-indented shell.

    The membrane has a conical-like tip (``W' (0) != 0``); only ``W(0)`` is imposed.
    """
    return indentation_path([delta], np.inf, nu, cap_radius, "point", None, refine)[0]


def _min_hoop_stress(state, rho_max=5.0):
    """Smallest hoop stress over ``0 < rho < rho_max`` and where it sits."""
    i = np.argmin(np.where(state.rho < rho_max, state.sigma_tt, np.inf))
    lo, hi = state.rho[max(i - 1, 0)], state.rho[i + 1]
    res = minimize_scalar(state.hoop_stress, bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-10})
    return float(res.fun), float(res.x)


def delta_c_membrane(nu=0.3, refine=1.0, bracket=(2.3, 2.8), xtol=1e-8):
    """Depth ``delta_c^inf`` at which the hoop stress first vanishes (membrane, unbounded shell).

    Paper (sec. 2c): ``delta_c^inf ~ 2.5199`` for ``nu = 0.3``.  Root of the smallest hoop
    stress against depth (Brent), each state continued from the last one solved.
    """
    setting = Indentation(np.inf, nu, UNBOUNDED_RADIUS, "point", None, True, refine, None)
    last = [0.0, setting.pressurized.dofs.copy()]

    def min_hoop(delta):
        x, _ = setting.advance(last[1].copy(), last[0], delta, max_step=0.5)
        last[:] = [delta, x]
        return _min_hoop_stress(setting.state(x, delta))[0]

    return brentq(min_hoop, *bracket, xtol=xtol)


def stress_profiles(delta=4.0, taus=(100.0, 1000.0, 1e4, np.inf), nu=0.3, rho_max=3.0,
                    n_points=301, refine=1.0):
    """Data of the paper's figure ``stressprofs``: stresses at fixed depth for increasing tau.

    Unbounded shell, point indenter.

    Returns
    -------
    rho : ndarray, shape (n_points,)
        Radii on ``[0, rho_max]`` (the pole itself excluded).
    profiles : dict
        ``tau -> (sigma_rr, sigma_tt)``, arrays of shape (n_points,).
    """
    rho = np.linspace(rho_max / n_points, rho_max, n_points)
    out = {}
    for tau in taus:
        s = solve_unbounded(tau, nu, delta, refine=refine)
        out[tau] = (s.radial_stress(rho), s.hoop_stress(rho))
    return rho, out


def force_from_vertical_balance(state, rho1, rho2):
    """Indentation force from the first integral of the vertical balance, averaged on [rho1, rho2].

    Multiplying EQ:Vertical_nondimensionalized by ``rho`` and using EQ:Radial_nondimensionalized,

        F / (2 pi) = rho^2/2 - rho^2 sigma_rr + rho sigma_rr W' - tau^-2 rho (Laplacian W)'

    for every ``rho`` inside the free shell.  The average against ``phi = sin^2`` bump on
    ``[rho1, rho2]`` moves the derivative of the Laplacian onto ``rho phi``; it uses the stress
    profiles only, independently of the reaction that gives ``state.force``.
    """
    m = state.mesh
    r = m.rho_q
    inside = (r > rho1) & (r < rho2)
    L = rho2 - rho1
    s = np.pi * (r - rho1) / L
    phi = np.where(inside, np.sin(s) ** 2, 0.0)
    d_rphi = np.where(inside, np.sin(s) ** 2 + r * np.pi / L * np.sin(2 * s), 0.0)
    y = m.evaluate(state.dofs)
    a, b = y[..., W_FIELD, 1], y[..., W_FIELD, 2]
    _, _, s_rr, _ = _strains(y, r, state.nu)
    D = 0.0 if not np.isfinite(state.tau) else state.tau**-2.0
    G = (0.5 * r**2 - r**2 * s_rr + r * s_rr * a) * phi + D * (b + a / r) * d_rphi
    return 2 * np.pi * np.sum(m.dx * G) / np.sum(m.dx * phi)
