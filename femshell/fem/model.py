r"""The Föppl–von Kármán shallow-shell energy, written once.

On the planform :math:`(x, y)` of the cap, in the paper's units (lengths in :math:`l_p`, deflection
:math:`W = R w / l_p^2`, stresses in units of :math:`p R`), the total potential energy is

.. math::

    \Pi[W, U] = \int \tfrac12 \tau^{-2} \left[ (\Delta W)^2 - 2 (1-\nu) \det \nabla\nabla W \right]
              + \tfrac12 \sigma : \varepsilon - \lambda W \, dA,

    \varepsilon = \operatorname{sym} \nabla U + \tfrac12 \nabla W \otimes \nabla W + W I,
    \qquad
    \sigma = \frac{(1-\nu) \varepsilon + \nu \operatorname{tr}(\varepsilon) I}{1 - \nu^2},

with :math:`\lambda` the pressure load factor (1 at full pressure).  Its Euler–Lagrange equations
are the paper's (EQ:Vertical_nondimensionalized)–(EQ:ert).

Discretization
--------------
* ``W`` in the Morley or the Argyris element, ``U`` in vector Lagrange P2 (P1 as an option).
* Morley does not converge when the second-order tension term dominates bending (``tau >> 1``), so
  the Morley model is the *modified Morley* method of Wang, Xu & Hu (2006): the bending energy acts
  on the Morley field ``W``; every second-order term -- the membrane strain's ``½ ∇W ⊗ ∇W`` and
  ``W I`` and the pressure work -- acts on the P1 vertex interpolant ``Π W`` (Morley's vertex dofs are
  point values, so ``Π`` is a sparse 0/1 selection matrix).  Argyris is conforming: ``Π = I``.
  The energy is therefore ``Pi = bending(W) + membrane(U, ΠW) - λ load(ΠW)`` and the chain rule gives
  ``R_W = Πᵀ R_ΠW`` and ``K_WW = Πᵀ K Π``.
* With P1 ``Π W`` and P2 ``U`` the strain ``sym ∇U + W I`` is piecewise linear in both parts.
* Quadrature: Morley uses order 2 (every membrane and load integrand is then integrated exactly:
  the strain is linear, the energy quadratic); Argyris uses order 8 (exact for the bending energy,
  degree 6, and the tension and load terms, degree <= 8; the quartic membrane terms are integrated
  approximately, consistently between energy, residual and tangent).

Global dof vector
-----------------
``x = [U dofs ; W dofs]``: ``x[:model.n_inplane]`` are the dofs of ``model.inplane_basis`` (skfem's
vector layout), ``x[model.n_inplane:]`` those of ``model.deflection_basis`` (Morley: vertex values
and edge-midpoint normal derivatives; Argyris: ``u, u_x, u_y, u_xx, u_xy, u_yy`` at vertices and
``u_n`` at edge midpoints).  ``model.inplane_dofs`` and ``model.deflection_dofs`` are the slices.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from skfem import (Basis, BilinearForm, ElementTriArgyris, ElementTriMorley, ElementTriP1,
                   ElementTriP2, ElementVector, Functional, LinearForm)
from skfem.element import Element
from skfem.helpers import dd, ddot, grad, prod, sym_grad, trace

from femshell.solve.linalg import factorize

__all__ = [
    "Constraints",
    "EquilibriumProblem",
    "ShellModel",
    "membrane_strain",
    "membrane_strain_variation",
    "membrane_stress",
    "prestressed_plate",
]


# --------------------------------------------------------------------------------------------
# The constitutive and kinematic relations (the only place they are written)
# --------------------------------------------------------------------------------------------

def membrane_strain(grad_u, grad_w, w):
    r"""Membrane strain of the shallow shell, ``ε = sym ∇U + ½ ∇W ⊗ ∇W + W I``.

    Cartesian form of the paper's (EQ:err), (EQ:ett), (EQ:ert); the ``+ W I`` is the shell's natural
    curvature (radius 1 in these units).

    Parameters
    ----------
    grad_u : ndarray, shape (2, 2, ...)
        In-plane displacement gradient ``∂U_i/∂x_j`` (``U`` in units ``l_p^3 / R^2``, ``x`` in
        ``l_p``).
    grad_w : ndarray, shape (2, ...)
        Deflection gradient ``∇W``.
    w : ndarray, shape (...)
        Deflection ``W`` (units ``l_p^2 / R``).

    Returns
    -------
    ndarray, shape (2, 2, ...)
        Strain in units of ``l_p^2 / R^2`` (the paper's bar-epsilon).
    """
    g = grad_w
    exy = 0.5 * (grad_u[0, 1] + grad_u[1, 0] + g[0] * g[1])                     # EQ:ert
    return np.array([[grad_u[0, 0] + 0.5 * g[0] ** 2 + w, exy],                 # EQ:err
                     [exy, grad_u[1, 1] + 0.5 * g[1] ** 2 + w]])                # EQ:ett


def membrane_strain_variation(grad_w, sym_grad_du=None, grad_dw=None, dw=None):
    r"""First variation of :func:`membrane_strain` at the state ``W`` in the direction ``(δU, δW)``.

    ``δε = sym ∇δU + sym(∇W ⊗ ∇δW) + δW I``; absent parts of the direction are zero.

    Parameters
    ----------
    grad_w : ndarray, shape (2, ...)
        Deflection gradient of the state.
    sym_grad_du : ndarray, shape (2, 2, ...), optional
        ``sym ∇δU``.
    grad_dw, dw : ndarray, shapes (2, ...) and (...), optional
        ``∇δW`` and ``δW`` (give both or neither).

    Returns
    -------
    ndarray, shape (2, 2, ...)
    """
    if dw is None:
        return sym_grad_du
    g, a = grad_w, grad_dw
    exy = 0.5 * (g[0] * a[1] + g[1] * a[0])
    out = np.array([[g[0] * a[0] + dw, exy], [exy, g[1] * a[1] + dw]])
    if sym_grad_du is not None:
        out += sym_grad_du
    return out


def membrane_stress(strain, nu):
    r"""Plane-stress Hooke's law with unit stretching modulus (paper units, stress / (p R)).

    ``σ = [(1-ν) ε + ν tr(ε) I] / (1-ν²)``, the inverse of ``ε_rr = σ_rr - ν σ_θθ`` (EQ:err),
    ``ε_θθ = σ_θθ - ν σ_rr`` (EQ:ett), ``ε_rθ = (1+ν) σ_rθ`` (EQ:ert).

    Parameters
    ----------
    strain : ndarray, shape (2, 2, ...)
    nu : float
        Poisson's ratio.

    Returns
    -------
    ndarray, shape (2, 2, ...)
    """
    stress = (1.0 - nu) / (1.0 - nu ** 2) * strain
    pressure_part = nu / (1.0 - nu ** 2) * (strain[0, 0] + strain[1, 1])   # ν tr(ε) I / (1-ν²)
    stress[0, 0] += pressure_part
    stress[1, 1] += pressure_part
    return stress


# --------------------------------------------------------------------------------------------
# Forms.  The state (U, ΠW) enters as interpolated fields ``w.u``, ``w.w``.
# --------------------------------------------------------------------------------------------

@BilinearForm
def bending(u, v, w):
    r"""Plate bending, ``τ^-2 [ν ΔW Δv + (1-ν) ∇∇W : ∇∇v]``: the first variation of
    ``½ τ^-2 [(ΔW)² - 2(1-ν) det ∇∇W]`` (EQ:Vertical_nondimensionalized, ``τ^-2 ∇⁴W``)."""
    return w.tau ** -2 * (w.nu * trace(dd(u)) * trace(dd(v)) + (1.0 - w.nu) * ddot(dd(u), dd(v)))


@LinearForm
def pressure(v, w):
    """Pressure work per unit load factor, ``∫ v`` (the ``1`` on the right of
    EQ:Vertical_nondimensionalized)."""
    return v


def _state_strain(w):
    """Strain of the state carried by the form parameters ``w.u`` (U) and ``w.w`` (ΠW)."""
    return membrane_strain(grad(w.u), grad(w.w), np.asarray(w.w))


@Functional
def membrane_energy_density(w):
    """Stretching energy density ``½ σ : ε``."""
    eps = _state_strain(w)
    return 0.5 * ddot(membrane_stress(eps, w.nu), eps)


@LinearForm
def membrane_residual_inplane(v, w):
    """``∫ σ : δε[δU = v]`` (in-plane equilibrium, EQ:Radial/Azimuthal_nondimensionalized)."""
    return ddot(membrane_stress(_state_strain(w), w.nu), sym_grad(v))


@LinearForm
def membrane_residual_deflection(v, w):
    """``∫ σ : δε[δW = v] = ∫ σ : ∇W ⊗ ∇v + tr(σ) v``."""
    sigma = membrane_stress(_state_strain(w), w.nu)
    return ddot(sigma, membrane_strain_variation(grad(w.w), grad_dw=grad(v), dw=np.asarray(v)))


@BilinearForm
def membrane_tangent_uu(du, v, w):
    """``C sym ∇δU : sym ∇v``, state independent (assembled once)."""
    return ddot(membrane_stress(sym_grad(du), w.nu), sym_grad(v))


@BilinearForm
def membrane_tangent_wu(dw, v, w):
    """Trial ``δW`` (membrane W basis), test ``v`` in the in-plane basis."""
    deps = membrane_strain_variation(grad(w.w), grad_dw=grad(dw), dw=np.asarray(dw))
    return ddot(membrane_stress(deps, w.nu), sym_grad(v))


def geometric_stiffness(dw, v, sigma):
    """Pre-stress (tension) stiffness density ``σ : ∇δW ⊗ ∇v``; ``σ = T I`` gives ``-T ΔW``."""
    return ddot(sigma, prod(grad(dw), grad(v)))


@BilinearForm
def membrane_tangent_ww(dw, v, w):
    """``C δε[δW] : δε[v] + σ : ∇δW ⊗ ∇v`` (material + geometric), state stress ``w.sigma``."""
    gw = grad(w.w)
    deps = membrane_strain_variation(gw, grad_dw=grad(dw), dw=np.asarray(dw))
    eps_v = membrane_strain_variation(gw, grad_dw=grad(v), dw=np.asarray(v))
    return ddot(membrane_stress(deps, w.nu), eps_v) + geometric_stiffness(dw, v, w.sigma)


@BilinearForm
def tension(dw, v, w):
    """Stiffness of a prescribed membrane stress ``w.sigma`` (the pre-tensioned plate)."""
    return geometric_stiffness(dw, v, w.sigma)


@BilinearForm
def mass(u, v, w):
    """L2 inner product, for projections onto P1."""
    return u * v


@LinearForm
def projection_load(v, w):
    """``∫ f v`` of a quadrature-point field ``w.f``."""
    return w.f * v


# --------------------------------------------------------------------------------------------
# Constraints: the admissible set x = x_D + Z y
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Constraints:
    r"""Affine admissible set ``x = x_D + Z y`` of the global dof vector.

    Parameters
    ----------
    Z : scipy.sparse matrix, shape (n, m)
        Basis of the free directions; its columns have disjoint supports (so ``Zᵀ Z`` is diagonal).
    x_D : ndarray, shape (n,)
        Prescribed part (zero on the clamped edge; the indenter's values where prescribed).

    Notes
    -----
    Reduced residual ``R_y = Zᵀ R(x)`` and tangent ``K_y = Zᵀ K Z``.  An indenter prescribing
    ``W`` vertex values: ``Cd = C.with_prescribed(dofs, x0[dofs] - delta)`` once (removes those
    free directions), then ``Cd.with_values(dofs, x0[dofs] - delta_next)`` per depth (same ``Z``,
    same ``y`` layout); the force is :meth:`ShellModel.reaction_force`.
    """

    Z: sp.csc_matrix
    x_D: np.ndarray

    def __post_init__(self):
        Z = self.Z if sp.isspmatrix_csc(self.Z) else sp.csc_matrix(self.Z)  # keep identity
        x_D = np.asarray(self.x_D, dtype=float)
        if x_D.shape != (Z.shape[0],):
            raise ValueError(f"x_D has shape {x_D.shape}, expected ({Z.shape[0]},) to match Z "
                             f"{Z.shape}; pass one value per global dof")
        object.__setattr__(self, "Z", Z)
        object.__setattr__(self, "x_D", x_D)
        object.__setattr__(self, "_ZtZ", np.asarray(Z.multiply(Z).sum(axis=0)).ravel())

    @classmethod
    def fixing(cls, n, dofs, values=0.0):
        """Constraints with the global ``dofs`` fixed to ``values`` and every other dof free."""
        dofs = np.unique(np.asarray(dofs, dtype=np.int64))
        free = np.setdiff1d(np.arange(n), dofs)
        Z = sp.csc_matrix((np.ones(free.size), (free, np.arange(free.size))), shape=(n, free.size))
        x_D = np.zeros(n)
        x_D[dofs] = values
        return cls(Z, x_D)

    @property
    def n_free(self):
        """Number of free unknowns ``m = len(y)``."""
        return self.Z.shape[1]

    def expand(self, y):
        """Global state ``x = x_D + Z y``; ``y`` shape (m,) -> ``x`` shape (n,)."""
        return self.x_D + self.Z @ y

    def restrict(self, x):
        """Free unknowns of the admissible ``x`` nearest to ``x`` (least squares, exact if
        ``x`` is admissible); ``x`` shape (n,) -> ``y`` shape (m,)."""
        return (self.Z.T @ (x - self.x_D)) / self._ZtZ

    def reduce_vector(self, r):
        """``Zᵀ r``: reduced residual, shape (m,)."""
        return self.Z.T @ r

    def reduce_matrix(self, K):
        """``Zᵀ K Z``: reduced tangent (csr, symmetric when K is)."""
        return (self.Z.T @ K @ self.Z).tocsr()

    def with_prescribed(self, dofs, values):
        """Copy with the global ``dofs`` prescribed to ``values`` (scalar or one per dof).

        Each dof must be free and own its column of ``Z`` alone (a vertex-value dof of ``W``, say).
        The indenter: ``constraints.with_prescribed(dofs, x_D0[dofs] - delta * s)``.
        """
        dofs = np.atleast_1d(np.asarray(dofs, dtype=np.int64))
        values = np.broadcast_to(np.asarray(values, dtype=float), dofs.shape)
        Zr = self.Z[dofs].tocoo()
        if np.unique(Zr.row).size != dofs.size:
            raise ValueError(f"dofs {dofs[np.setdiff1d(np.arange(dofs.size), Zr.row)]} are "
                             "already constrained; prescribe only free dofs")
        cols = np.unique(Zr.col)
        colsize = np.diff(self.Z.indptr)[cols]
        if cols.size != dofs.size or np.any(colsize != 1):
            raise ValueError("a prescribed dof shares its free direction with other dofs (e.g. an "
                             "Argyris boundary Hessian dof); prescribe vertex-value dofs only")
        keep = np.setdiff1d(np.arange(self.n_free), cols)
        x_D = self.x_D.copy()
        x_D[dofs] = values
        return Constraints(self.Z[:, keep], x_D)

    def with_values(self, dofs, values):
        """Copy with new values of already prescribed ``dofs``; ``Z`` (hence the layout of ``y``)
        is shared, so an indentation step ``delta -> delta + h`` keeps ``y`` as initial guess."""
        dofs = np.atleast_1d(np.asarray(dofs, dtype=np.int64))
        if self.Z[dofs].nnz:
            raise ValueError(f"dofs {dofs[np.diff(self.Z[dofs].tocsr().indptr) > 0]} are free; "
                             "prescribe them first with with_prescribed")
        x_D = self.x_D.copy()
        x_D[dofs] = values
        return Constraints(self.Z, x_D)


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------

_DEFAULT_INTORDER = {"morley": 2, "argyris": 8}
_MORLEY_DOFS = list(ElementTriMorley.dofnames)            # ['u', 'u_n']
_ARGYRIS_DOFS = list(ElementTriArgyris.dofnames)          # ['u', 'u_x', ..., 'u_yy', 'u_n']


def _deflection_element(element):
    if isinstance(element, str):
        key = element.lower()
        if key == "morley":
            return ElementTriMorley(), "morley"
        if key == "argyris":
            # the affine-transformed Argyris of femshell.fem.argyris: the same basis and dof numbering
            # as skfem's ElementTriArgyris (tested to round-off), 15-40x faster to build
            from femshell.fem.argyris import ElementTriArgyrisAffine

            return ElementTriArgyrisAffine(), "argyris"
        raise ValueError(f"element={element!r} is not known; use 'morley', 'argyris' or an "
                         "skfem Element instance with the Morley or Argyris dof layout")
    if isinstance(element, Element):
        names = list(element.dofnames)
        if names == _MORLEY_DOFS:
            return element, "morley"
        if names == _ARGYRIS_DOFS:
            return element, "argyris"
        raise ValueError(f"element {type(element).__name__} has dofs {names}; expected the "
                         f"Morley layout {_MORLEY_DOFS} or the Argyris layout {_ARGYRIS_DOFS}")
    raise ValueError(f"element={element!r} must be 'morley', 'argyris' or an skfem Element")


def _inplane_element(inplane):
    if isinstance(inplane, Element):
        return inplane
    if inplane == "P2":
        return ElementVector(ElementTriP2())
    if inplane == "P1":
        return ElementVector(ElementTriP1())
    raise ValueError(f"inplane={inplane!r} is not known; use 'P2' (default), 'P1' or an skfem "
                     "vector Element instance")


class ShellModel:
    r"""FvK shallow-shell energy of a clamped cap on a triangulated disk.

    Parameters
    ----------
    mesh : skfem.MeshTri
        Planform (units ``l_p``), a disk centred at the origin; its boundary is the clamped edge.
    tau : float
        Dimensionless pressure ``τ = p R² / (E t B)^{1/2}`` (bending stiffness ``τ^-2``).
    nu : float, default 0.3
        Poisson's ratio, in (-1, 1/2].
    element : {"morley", "argyris"} or skfem Element, default "morley"
        Deflection element (an instance must have the Morley or the Argyris dof layout).
    inplane : {"P2", "P1"} or skfem Element, default "P2"
        In-plane displacement element (vector Lagrange).
    intorder : int, optional
        Quadrature order; default 2 for Morley, 8 for Argyris (see module notes).

    Attributes
    ----------
    deflection_basis, inplane_basis, membrane_deflection_basis : skfem CellBasis
        Bases of ``W``, ``U`` and of the ``W`` seen by the membrane (P1 for Morley; the deflection
        basis for Argyris), all on one quadrature.
    interpolant : scipy.sparse.csr_matrix, shape (membrane_deflection_basis.N, n_deflection)
        ``Π``: Morley dofs -> P1 vertex values (identity for Argyris).
    bending_stiffness : csr_matrix, shape (n_deflection, n_deflection)
    load : ndarray, shape (n_deflection,)
        ``Πᵀ ∫ φ``, the pressure load at load factor 1.
    """

    def __init__(self, mesh, tau, nu=0.3, element="morley", inplane="P2", intorder=None,
                 assembly="fast"):
        if not tau > 0:
            raise ValueError(f"tau={tau!r} must be positive (it is p R^2 / (E t B)^(1/2))")
        if not -1.0 < nu <= 0.5:
            raise ValueError(f"nu={nu!r} is outside (-1, 0.5]; Poisson's ratio of an isotropic "
                             "solid")
        self.mesh = mesh
        self.tau = float(tau)
        self.nu = float(nu)
        welem, self.element_name = _deflection_element(element)
        self.conforming = self.element_name == "argyris"
        if intorder is None:
            intorder = _DEFAULT_INTORDER[self.element_name]

        self.deflection_basis = Basis(mesh, welem, intorder=intorder)
        quadrature = self.deflection_basis.quadrature
        self.inplane_basis = Basis(mesh, _inplane_element(inplane), quadrature=quadrature)
        self.scalar_basis = Basis(mesh, ElementTriP1(), quadrature=quadrature)
        nw = self.deflection_basis.N
        if self.conforming:
            self.membrane_deflection_basis = self.deflection_basis
            self.interpolant = sp.identity(nw, format="csr")
        else:
            # Π: Morley vertex-value dofs are point values of W -> P1 dofs
            self.membrane_deflection_basis = self.scalar_basis
            rows = self.scalar_basis.nodal_dofs[0]
            cols = self.deflection_basis.nodal_dofs[0]
            self.interpolant = sp.csr_matrix((np.ones(rows.size), (rows, cols)),
                                             shape=(self.scalar_basis.N, nw))
        self.n_inplane = self.inplane_basis.N
        self.n_deflection = nw
        self.inplane_dofs = slice(0, self.n_inplane)
        self.deflection_dofs = slice(self.n_inplane, self.n_inplane + nw)

        # constant parts, assembled once
        self.bending_stiffness = bending.assemble(self.deflection_basis, tau=self.tau,
                                                  nu=self.nu).tocsr()
        self.load = self.interpolant.T @ pressure.assemble(self.membrane_deflection_basis)
        self.membrane_uu = membrane_tangent_uu.assemble(self.inplane_basis, nu=self.nu).tocsr()
        self._p1_mass = None
        if assembly not in ("fast", "forms"):
            raise ValueError(f"assembly={assembly!r} is not 'fast' (femshell.fem.assembly) or "
                             "'forms' (scikit-fem forms)")
        self.assembly = assembly
        self._assembler = None

    @property
    def assembler(self):
        """The :class:`femshell.fem.assembly.MembraneAssembler` of this mesh (built on first use)."""
        if self._assembler is None:
            from femshell.fem.assembly import MembraneAssembler

            self._assembler = MembraneAssembler(self)
        return self._assembler

    def reduce_tangent(self, K, constraints):
        """``Zᵀ K Z`` for a tangent ``K`` of this model (a cached gather on the fast path)."""
        if self.assembly == "fast":
            return self.assembler.reduce_matrix(K, constraints)
        return constraints.reduce_matrix(K)

    # -- sizes and splitting ------------------------------------------------------------------

    @property
    def n_dofs(self):
        """Length of the global dof vector ``x = [U ; W]``."""
        return self.n_inplane + self.n_deflection

    def split(self, x):
        """``(U dofs, W dofs)`` views of the global vector ``x`` (shape (n_dofs,))."""
        x = np.asarray(x)
        if x.shape != (self.n_dofs,):
            raise ValueError(f"state has shape {x.shape}, expected ({self.n_dofs},) = "
                             "[U dofs ; W dofs]")
        return x[self.inplane_dofs], x[self.deflection_dofs]

    def _fields(self, x):
        xu, xw = self.split(x)
        return dict(u=self.inplane_basis.interpolate(xu),
                    w=self.membrane_deflection_basis.interpolate(self.interpolant @ xw),
                    nu=self.nu)

    def load_vector(self):
        """Full-length pressure load ``[0 ; Πᵀ ∫φ]`` at load factor 1, shape (n_dofs,)."""
        return np.concatenate([np.zeros(self.n_inplane), self.load])

    # -- energy, residual, tangent ------------------------------------------------------------

    def energy(self, x, load_factor=1.0):
        """Total potential energy ``Π(x)`` at pressure load factor ``load_factor`` (dimensionless).

        ``Π = ½ Wᵀ K_b W + ∫ ½ σ:ε(U, ΠW) - λ loadᵀ W`` (bending, stretching, pressure work)."""
        if self.assembly == "fast":
            return self.assembler.energy(x, load_factor)
        bending, stretching, work = self.energy_parts(x, load_factor)
        return bending + stretching - work

    def energy_parts(self, x, load_factor=1.0):
        """``(bending, stretching, pressure work)``: ``Π = bending + stretching - work``.

        Their magnitudes, not ``|Π|``, set the round-off of ``Π``: on paper-tau944-d5 at
        ``δ = 4.616`` they are 0.008, 21.6 and 27.4 for ``Π = -5.81``."""
        if self.assembly == "fast":
            return self.assembler.energy_parts(x, load_factor)
        _, xw = self.split(x)
        stretching = membrane_energy_density.assemble(self.inplane_basis, **self._fields(x))
        return (0.5 * xw @ (self.bending_stiffness @ xw), stretching,
                load_factor * self.load @ xw)

    def residual(self, x, load_factor=1.0):
        """Gradient ``R = ∂Π/∂x``, shape (n_dofs,)."""
        if self.assembly == "fast":
            return self.assembler.residual(x, load_factor)
        _, xw = self.split(x)
        f = self._fields(x)
        r_u = membrane_residual_inplane.assemble(self.inplane_basis, **f)
        r_pw = membrane_residual_deflection.assemble(self.membrane_deflection_basis, **f)
        r_w = (self.bending_stiffness @ xw + self.interpolant.T @ r_pw
               - load_factor * self.load)
        return np.concatenate([r_u, r_w])

    def tangent(self, x):
        """Consistent tangent ``K = ∂²Π/∂x²`` (csr, symmetric, shape (n_dofs, n_dofs))."""
        if self.assembly == "fast":
            return self.assembler.tangent(x)
        f = self._fields(x)
        ub, mb = self.inplane_basis, self.membrane_deflection_basis
        k_uw = self._pull_back(membrane_tangent_wu.assemble(mb, ub, **f), left=False)
        k_ww = self._pull_back(membrane_tangent_ww.assemble(mb, sigma=self._stress(f), **f))
        return sp.bmat([[self.membrane_uu, k_uw], [k_uw.T, k_ww + self.bending_stiffness]],
                       format="csr")

    def _pull_back(self, K, left=True):
        """Chain rule through ``ΠW``: ``Πᵀ K Π`` (``K Π`` if not ``left``); no-op for Argyris."""
        if self.conforming:
            return K
        return self.interpolant.T @ K @ self.interpolant if left else K @ self.interpolant

    def _stress(self, fields):
        """Membrane stress of the state at the quadrature points, shape (2, 2, n_el, n_qp)."""
        u, w = fields["u"], fields["w"]
        return membrane_stress(membrane_strain(grad(u), grad(w), np.asarray(w)), self.nu)

    def quadrature_membrane_stress(self, x):
        """Membrane stress ``σ`` of the state ``x`` at the quadrature points of
        ``model.inplane_basis`` (see ``inplane_basis.global_coordinates()``), shape
        (2, 2, n_elements, n_quadrature_points), units ``p R``."""
        return self._stress(self._fields(x))

    def tension_stiffness(self, stress):
        r"""Geometric stiffness ``Πᵀ [∫ σ : ∇δ(ΠW) ⊗ ∇(Πv)] Π`` of a given membrane stress.

        Parameters
        ----------
        stress : array_like, shape (2, 2) or (2, 2, n_elements, n_quadrature_points)
            Membrane stress (units ``p R``); a constant ``T I`` realizes ``-T ΔW``.

        Returns
        -------
        csr_matrix, shape (n_deflection, n_deflection)
        """
        stress = np.asarray(stress, dtype=float)
        n_qp = self.membrane_deflection_basis.X.shape[-1]
        if stress.shape == (2, 2):
            stress = np.broadcast_to(stress[:, :, None, None], (2, 2, self.mesh.t.shape[1], n_qp))
        if stress.shape[:2] != (2, 2):
            raise ValueError(f"stress has shape {stress.shape}; expected (2, 2) or (2, 2, "
                             "n_elements, n_quadrature_points)")
        return self._pull_back(tension.assemble(self.membrane_deflection_basis, sigma=stress)).tocsr()

    # -- constraints --------------------------------------------------------------------------

    def clamped_edge(self):
        r"""Constraints of the clamped outer edge: ``U = 0``, ``W = 0``, ``∂W/∂n = 0``.

        Morley: boundary vertex values and the normal-derivative dofs of boundary facets vanish
        (the normal of the polygon edge).  Argyris: at boundary vertices ``W = ∂xW = ∂yW = 0``;
        the facet-midpoint normal derivative vanishes; the Hessian is ``W_nn n ⊗ n`` with ``n``
        the circle's outward normal ``x / |x|`` (the clamped circle has ``W_tt = W_nt = 0``), one
        free unknown per boundary vertex.

        Returns
        -------
        Constraints
        """
        mesh = self.mesh
        facets = mesh.boundary_facets()
        nodes = mesh.boundary_nodes()
        off = self.n_inplane
        wb = self.deflection_basis
        fixed = [self.inplane_basis.get_dofs(facets).all(), off + wb.facet_dofs[0, facets]]
        if not self.conforming:
            fixed.append(off + wb.nodal_dofs[0, nodes])
            return Constraints.fixing(self.n_dofs, np.concatenate(fixed))
        fixed.append(off + wb.nodal_dofs[:, nodes].ravel())  # all six, Hessian added back below
        base = Constraints.fixing(self.n_dofs, np.concatenate(fixed))
        n = mesh.p[:, nodes] / np.linalg.norm(mesh.p[:, nodes], axis=0)
        hess = off + wb.nodal_dofs[3:6, nodes]            # u_xx, u_xy, u_yy
        vals = np.array([n[0] ** 2, n[0] * n[1], n[1] ** 2])
        cols = np.broadcast_to(np.arange(nodes.size), hess.shape)
        Zh = sp.csc_matrix((vals.ravel(), (hess.ravel(), cols.ravel())),
                           shape=(self.n_dofs, nodes.size))
        return Constraints(sp.hstack([base.Z, Zh], format="csc"), base.x_D)

    def vertex_deflection_dofs(self, vertices):
        """Global indices (into ``x``) of the ``W`` value dofs at mesh ``vertices``."""
        return self.n_inplane + self.deflection_basis.nodal_dofs[0, np.asarray(vertices)]

    def reaction_force(self, x, direction, load_factor=1.0):
        r"""Force conjugate to a prescribed motion, ``F = dΠ/dδ = -s · R(x)``.

        For prescribed values ``x_D = x_D0 - δ s`` (``s`` shape (n_dofs,), e.g. 1 on the
        indenter's vertex-value dofs): the indentation force ``𝓕`` in units of ``p l_p^2``.
        """
        return -np.asarray(direction) @ self.residual(x, load_factor)

    # -- post-processing ----------------------------------------------------------------------

    def nodal_deflection(self, x):
        """``W`` at the mesh vertices (the element's vertex values), shape (n_vertices,)."""
        return self.split(x)[1][self.deflection_basis.nodal_dofs[0]]

    def nodal_displacement(self, x):
        """``U`` at the mesh vertices, shape (2, n_vertices)."""
        return self.split(x)[0][self.inplane_basis.nodal_dofs]

    def _project(self, values):
        """L2 projection onto P1 of quadrature-point arrays, shape (k, n_el, n_qp) -> (k, n_v)."""
        if self._p1_mass is None:
            self._p1_mass = factorize(mass.assemble(self.scalar_basis))
        rhs = np.stack([projection_load.assemble(self.scalar_basis, f=v) for v in values], axis=1)
        sol = self._p1_mass.solve(rhs)
        return sol[self.scalar_basis.nodal_dofs[0]].T

    def nodal_membrane_stress(self, x):
        """Membrane stress ``(σ_xx, σ_yy, σ_xy)`` L2-projected onto P1, shape (3, n_vertices),
        units ``p R``."""
        s = self.quadrature_membrane_stress(x)
        return self._project([s[0, 0], s[1, 1], s[0, 1]])

    def nodal_hessian(self, x):
        """Hessian ``(W_xx, W_yy, W_xy)`` of the Morley/Argyris field, L2-projected onto P1,
        shape (3, n_vertices)."""
        h = dd(self.deflection_basis.interpolate(self.split(x)[1]))
        return self._project([h[0, 0], h[1, 1], h[0, 1]])

    def probe(self, x, points):
        """Fields at arbitrary points of the planform.

        Parameters
        ----------
        x : ndarray, shape (n_dofs,)
        points : ndarray, shape (2, n_points)

        Returns
        -------
        dict
            ``"W"`` (n_points,) from the deflection element itself; ``"U"`` (2, n_points) from the
            in-plane element; ``"stress"`` (3, n_points) ``(σ_xx, σ_yy, σ_xy)`` and ``"hessian"``
            (3, n_points) ``(W_xx, W_yy, W_xy)`` interpolated from their P1 projections.
        """
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[0] != 2:
            raise ValueError(f"points has shape {points.shape}; expected (2, n_points)")
        xu, xw = self.split(x)
        p1 = self.scalar_basis.probes(points)
        return {"W": self.deflection_basis.probes(points) @ xw,
                "U": self.inplane_basis.interpolator(xu)(points),
                "stress": (p1 @ self.nodal_membrane_stress(x).T).T,
                "hessian": (p1 @ self.nodal_hessian(x).T).T}


# --------------------------------------------------------------------------------------------
# Reduced problems
# --------------------------------------------------------------------------------------------

class EquilibriumProblem:
    r"""The shell's equilibrium on the admissible set, in the free unknowns ``y``.

    ``energy(y) = Π(x_D + Z y)``, ``gradient(y) = Zᵀ R``, ``hessian(y) = Zᵀ K Z``; the interface
    :func:`femshell.solve.newton.newton` expects.

    Parameters
    ----------
    model : ShellModel
    constraints : Constraints
    load_factor : float, default 1.0
        Pressure load factor ``λ`` (1 = full pressure ``p``).

    Attributes
    ----------
    residual_scale : float
        ``‖Zᵀ load‖₂`` at full pressure, the reference of the scaled residual (``tau``-independent:
        the pressure load is O(1)).
    """

    def __init__(self, model, constraints, load_factor=1.0):
        self.model = model
        self.constraints = constraints
        self.load_factor = float(load_factor)
        self.residual_scale = float(np.linalg.norm(constraints.reduce_vector(model.load_vector())))

    def state(self, y):
        """Global state ``x = x_D + Z y``."""
        return self.constraints.expand(y)

    def energy(self, y):
        return self.model.energy(self.state(y), self.load_factor)

    def energy_scale(self, y):
        """``|bending| + |stretching| + |pressure work|`` at ``y``: the size of what the energy
        sums, the scale of its round-off (:func:`femshell.solve.newton.newton`)."""
        return float(sum(abs(e) for e in self.model.energy_parts(self.state(y), self.load_factor)))

    def gradient(self, y):
        return self.constraints.reduce_vector(self.model.residual(self.state(y), self.load_factor))

    def hessian(self, y):
        return self.model.reduce_tangent(self.model.tangent(self.state(y)), self.constraints)


def prestressed_plate(model, constraints, tension=0.0, load_factor=1.0):
    r"""Solve the linear pre-tensioned plate ``τ^-2 Δ²W - T ΔW = λ`` with the model's terms.

    The bending stiffness, the geometric stiffness of the isotropic pre-stress ``T I``
    (:meth:`ShellModel.tension_stiffness`, on ``ΠW`` for Morley) and the pressure load; ``U = 0``.

    Returns
    -------
    ndarray, shape (n_dofs,)
        Global state with ``U = 0``.
    """
    wd = model.deflection_dofs
    Zw = constraints.Z[wd]
    cols = np.flatnonzero(np.diff(Zw.indptr))          # free directions that move W
    Zw = Zw[:, cols]
    if constraints.Z[model.inplane_dofs][:, cols].nnz:
        raise ValueError("constraints couple U and W; prestressed_plate needs separate blocks")
    K = model.bending_stiffness + model.tension_stiffness(tension * np.eye(2))
    xw_D = constraints.x_D[wd]
    rhs = Zw.T @ (load_factor * model.load - K @ xw_D)
    Ky = (Zw.T @ K @ Zw).tocsr()
    s = 1.0 / np.sqrt(Ky.diagonal())          # SPD: equilibrate (Argyris dof scales at tau >> 1)
    S = sp.diags(s)
    y = s * factorize((S @ Ky @ S).tocsr()).solve(s * rhs)
    x = np.zeros(model.n_dofs)
    x[wd] = xw_D + Zw @ y
    return x
