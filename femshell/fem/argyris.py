r"""The Argyris triangle mapped from one reference element.

scikit-fem's :class:`skfem.element.ElementTriArgyris` is an
:class:`skfem.element.ElementGlobal`: on every triangle it assembles and
inverts a 21 x 21 Vandermonde matrix of monomials in physical coordinates,
and then evaluates 21 monomials per basis function.  That costs seconds on a
thousand triangles and minutes on a few hundred thousand.

:class:`ElementTriArgyrisAffine` computes the same basis through the reference
triangle :math:`\hat K = \{(0,0), (1,0), (0,1)\}`.  The Argyris element is not
affine equivalent (the edge normal derivatives do not pull back to reference
normal derivatives), but it is affine *interpolation* equivalent after a
sparse, element-wise change of the degrees of freedom (Domínguez & Sayas
2008; Kirby 2018).  With :math:`F(\hat x) = J \hat x + b` and
:math:`\hat u = u \circ F`, the reference functionals :math:`\hat L` of
:math:`\hat u` are linear combinations of the physical functionals
:math:`L` of :math:`u`, exactly on :math:`P_5`:

.. math::

    \hat L(\hat u) = E \, L(u),
    \qquad
    \phi_i \circ F = \sum_j E_{ji} \hat\psi_j ,

where :math:`\hat\psi_j` is the reference Argyris basis and :math:`\phi_i`
the physical one.  The 21 x 21 matrix :math:`E` has at most 81 nonzeros; it
is never stored but rebuilt column by column from 36 numbers per triangle.

References
----------
V. Domínguez and F.-J. Sayas, "Algorithm 884: A simple Matlab implementation
of the Argyris element", ACM Trans. Math. Softw. 35(2), article 16 (2008).

R. C. Kirby, "A general approach to transforming finite elements",
SMAI J. Comput. Math. 4, 197-224 (2018); its FInAT implementation,
``finat/argyris.py``.

"""
from typing import Optional, Tuple

import numpy as np
from numpy import ndarray
from skfem.element import DiscreteField, Element
from skfem.refdom import RefTri

# Monomials x^a y^b with a + b <= 5, in the order of skfem's power basis.
_POWERS = np.array([(a, b) for a in range(6) for b in range(6) if a + b <= 5]).T

# Reference vertices, and the edges (a, b) in skfem's facet order
# ``RefTri.facets``: edge k joins vertices a and b, its dof is local dof 18 + k.
_VERTICES = np.array([[0., 1., 0.],
                      [0., 0., 1.]])
_EDGES = ((0, 1), (1, 2), (0, 2))

# Reference edge vectors e^_k = v^_b - v^_a and the reference normals used by
# the reference dofs, n^_k = rot(e^_k) / |e^_k| with rot(x, y) = (-y, x);
# any fixed choice works, this one makes E the identity at J = I.
_REF_EDGE_VECTORS = np.array([_VERTICES[:, b] - _VERTICES[:, a] for a, b in _EDGES]).T
_REF_NORMALS = (np.array([-_REF_EDGE_VECTORS[1], _REF_EDGE_VECTORS[0]])
                / np.linalg.norm(_REF_EDGE_VECTORS, axis=0))
# Midpoint minus opposite vertex, to orient boundary normals outwards.
_REF_OUTWARD = np.array([[0.5, 0.5, -1.0],
                         [-1.0, 0.5, 0.5]])

# Quintic Hermite data on an edge, g(s) = u(x_a + s e), s in [0, 1]:
#   g'(1/2) = 15/8 (g(1) - g(0)) - 7/16 (g'(0) + g'(1)) + 1/32 (g''(1) - g''(0)),
# exact for quintics (the coefficients follow from g = s, s^3, s^5 and the
# antisymmetry under s -> 1 - s); this is the tangential part of the
# Domínguez & Sayas (2008) transformation.
_HERMITE_VALUE = 15.0 / 8.0
_HERMITE_SLOPE = -7.0 / 16.0
_HERMITE_CURVATURE = 1.0 / 32.0

# Index pairs of the Hessian dofs (xx, xy, yy).
_SYMMETRIC = ((0, 0), (0, 1), (1, 1))


def _monomials(X: ndarray) -> Tuple[ndarray, ndarray, ndarray]:
    """Evaluate the 21 monomials of degree <= 5 and their derivatives.

    Parameters
    ----------
    X
        Points, shape ``(2, *S)``.

    Returns
    -------
    tuple of ndarray
        Values ``(21, *S)``, gradients ``(21, 2, *S)`` and Hessians
        ``(21, 2, 2, *S)``.

    """
    a = _POWERS[0].reshape((-1,) + (1,) * (X.ndim - 1))
    b = _POWERS[1].reshape((-1,) + (1,) * (X.ndim - 1))
    x, y = X[0][None], X[1][None]

    def power(z, n, k):
        # d^k/dz^k z^n = n (n-1) ... (n-k+1) z^(n-k); zero where n < k
        c = np.ones_like(n, dtype=np.float64)
        for m in range(k):
            c = c * (n - m)
        return c * z ** np.maximum(n - k, 0)

    px = [power(x, a, k) for k in range(3)]
    py = [power(y, b, k) for k in range(3)]
    value = px[0] * py[0]
    grad = np.stack((px[1] * py[0], px[0] * py[1]), axis=1)
    hess = np.stack((np.stack((px[2] * py[0], px[1] * py[1]), axis=1),
                     np.stack((px[1] * py[1], px[0] * py[2]), axis=1)), axis=1)
    return value, grad, hess


def _reference_coefficients() -> ndarray:
    r"""Monomial coefficients of the reference Argyris basis.

    Returns
    -------
    ndarray
        ``A``, shape ``(21, 21)``: :math:`\hat\psi_j = \sum_m A_{mj} x^{a_m} y^{b_m}`.

    """
    v, g, h = _monomials(_VERTICES)
    midpoints = np.array([0.5 * (_VERTICES[:, a] + _VERTICES[:, b]) for a, b in _EDGES]).T
    _, gm, _ = _monomials(midpoints)
    rows = []
    for k in range(3):
        rows += [v[:, k], g[:, 0, k], g[:, 1, k],
                 h[:, 0, 0, k], h[:, 0, 1, k], h[:, 1, 1, k]]
    for k in range(3):
        rows.append(np.einsum('i,mi->m', _REF_NORMALS[:, k], gm[:, :, k]))
    return np.linalg.inv(np.array(rows))


def _contract(coefficients: ndarray, psi: ndarray) -> ndarray:
    """Sum over reference functions, per element.

    Parameters
    ----------
    coefficients
        Shape ``(..., Nel, K)``.
    psi
        Reference functions at the points, shape ``(K, 1, Nqp)`` (points shared
        by all elements) or ``(K, Nel, Nqp)``.

    Returns
    -------
    ndarray
        Shape ``(..., Nel, Nqp)``.

    """
    if psi.shape[1] == 1:
        return coefficients @ psi[:, 0, :]
    return np.einsum('...ek,keq->...eq', coefficients, psi)


class ElementTriArgyrisAffine(Element):
    r"""The quintic Argyris triangle, evaluated through the reference element.

    A drop-in replacement for :class:`skfem.element.ElementTriArgyris`: the
    same dofs in the same order (per vertex ``u, u_x, u_y, u_xx, u_xy, u_yy``,
    then the normal derivative at each edge midpoint, edges ordered as
    ``mesh.t2f``) and the same normal orientation (``rot(v_a - v_b)`` for the
    edge from local vertex ``a`` to ``b``, outward on the boundary), so
    ``Basis(mesh, ElementTriArgyrisAffine())`` and
    ``Basis(mesh, ElementTriArgyris())`` share global dof numbering and
    basis functions.  Requires an affine mapping (``MeshTri``).

    Works with ``CellBasis`` (also on a subset of elements), ``FacetBasis``,
    ``interpolate``, ``probes`` and ``refinterp``.

    Notes
    -----
    ``CellBasis`` calls :meth:`gbasis` once per local basis function with the
    same ``(mapping, X, tind)``; the reference evaluations and the geometric
    data of the transformation are cached for that triple (by identity) and
    dropped after the last basis function.

    """

    nodal_dofs = 6
    facet_dofs = 1
    maxdeg = 5
    dofnames = ['u', 'u_x', 'u_y', 'u_xx', 'u_xy', 'u_yy', 'u_n']
    doflocs = np.array([[0., 0.]] * 6 + [[1., 0.]] * 6 + [[0., 1.]] * 6
                       + [[.5, 0.], [.5, .5], [0., .5]])
    refdom = RefTri

    _coefficients = _reference_coefficients()
    _cache = None

    def gbasis(self, mapping, X: ndarray, i: int,
               tind: Optional[ndarray] = None) -> Tuple[DiscreteField]:
        r"""Evaluate global basis function ``i`` on the elements ``tind``.

        Parameters
        ----------
        mapping
            A :class:`skfem.mapping.MappingAffine`.
        X
            Reference points, shape ``(2, Nqp)`` (same on every element) or
            ``(2, Nel, Nqp)`` (per element, as in ``FacetBasis``, ``probes``).
        i
            Local basis function index, ``0 <= i < 21``.
        tind
            Element indices, shape ``(Nel,)``; all elements if ``None``.

        Returns
        -------
        tuple of DiscreteField
            One field: value ``(Nel, Nqp)``, grad ``(2, Nel, Nqp)``,
            hess ``(2, 2, Nel, Nqp)``.

        """
        if not 0 <= i < 21:
            self._index_error()
        psi, geometry = self._prepare(mapping, X, tind)

        # phi_i o F = sum_j E_ji psi^_j  (at most five nonzero j), and the chain rule
        #   grad u = J^-T grad^ u^,  hess u = J^-T hess^ u^ J^-1,
        # folded into one coefficient tensor per derivative order, contracted
        # with the reference basis at once (a matrix product when X is shared)
        rows, E = zip(*self._column(i, geometry))
        rows, E = list(rows), np.stack(E, axis=1)  # E: (Nel, K)
        nel = E.shape[0]
        value = _contract(E, psi[0][rows])
        grad = _contract((geometry['T1'][:, :, None, :] * E[None, :, :, None])
                         .reshape(2, nel, -1),
                         psi[1][rows].reshape((-1,) + psi[1].shape[2:]))
        hess = _contract((geometry['T2'][:, :, :, None] * E[None, None, :, :, None, None])
                         .reshape(2, 2, nel, -1),
                         psi[2][rows].reshape((-1,) + psi[2].shape[3:]))

        if i == 20:
            self._cache = None
        return (DiscreteField(value=value, grad=grad, hess=hess),)

    def _prepare(self, mapping, X, tind):
        """Reference basis at ``X`` and transformation data, cached."""
        cache = self._cache
        if (cache is not None and cache[0] is mapping and cache[1] is X
                and cache[2] is tind):
            return cache[3], cache[4]
        if not hasattr(mapping, 'A'):
            raise NotImplementedError("ElementTriArgyrisAffine needs an affine mapping.")
        key = tind
        if tind is None:
            tind = np.arange(mapping.mesh.t.shape[1])
        # reference basis: shapes (21, 1 | Nel, Nqp), with derivative axes after 21
        Xe = X[:, None, :] if X.ndim == 2 else X
        v, g, h = _monomials(Xe)
        A = self._coefficients
        psi = (np.einsum('mj,m...->j...', A, v),
               np.einsum('mj,m...->j...', A, g),
               np.einsum('mj,m...->j...', A, h))
        geometry = self._geometry(mapping, tind)
        self._cache = (mapping, X, key, psi, geometry)
        return psi, geometry

    @staticmethod
    def _geometry(mapping, tind: ndarray) -> dict:
        r"""The numbers per element that determine :math:`E` and the chain rule.

        Returns
        -------
        dict
            ``J`` of shape ``(2, 2, Nel)``, edge vectors ``e`` ``(2, 3, Nel)``,
            normal weights ``alpha`` and tangential weights ``gamma``
            ``(3, Nel)``; chain-rule factors ``T1`` ``(2, Nel, 2)`` and ``T2``
            ``(2, 2, Nel, 2, 2)``.

        """
        mesh = mapping.mesh
        J = mapping.A[:, :, tind]
        invJ = mapping.invA[:, :, tind]
        # physical edge vectors e_k = J e^_k = x_b - x_a
        e = np.einsum('ije,jk->ike', J, _REF_EDGE_VECTORS)
        length = np.linalg.norm(e, axis=0)
        # skfem's normal of edge (a, b): rot(x_a - x_b) = (-e_y, e_x) / |e| ...
        n = np.array([-e[1], e[0]]) / length
        # ... flipped to point outwards on boundary facets
        boundary = mesh.f2t[1, mesh.t2f[:, tind]] == -1
        outward = np.einsum('ije,jk->ike', J, _REF_OUTWARD)
        flip = boundary & (np.einsum('ike,ike->ke', n, outward) < 0)
        n = np.where(flip[None], -n, n)
        # J n^_k = alpha_k n_k + gamma_k e_k  (n_k orthogonal to e_k)
        Jn = np.einsum('ije,jk->ike', J, _REF_NORMALS)
        alpha = np.einsum('ike,ike->ke', Jn, n)
        gamma = np.einsum('ike,ike->ke', Jn, e) / length ** 2
        # chain-rule factors: T1[a, e, b] = invJ[b, a, e] (J^-T),
        # T2[a, b, e, c, d] = invJ[c, a, e] invJ[d, b, e] (J^-T . J^-1)
        T1 = np.ascontiguousarray(invJ.transpose(1, 2, 0))
        T2 = np.einsum('cae,dbe->abecd', invJ, invJ, order='C')
        return {'J': J, 'e': e, 'alpha': alpha, 'gamma': gamma, 'T1': T1, 'T2': T2}

    @staticmethod
    def _column(i: int, geometry: dict):
        r"""Nonzeros of column ``i`` of :math:`E`.

        Rows of :math:`E` (Domínguez & Sayas 2008; Kirby 2018, the Argyris
        example), per vertex and edge:

        - value: :math:`\hat u = u`;
        - gradient: :math:`\hat\nabla \hat u = J^T \nabla u`;
        - Hessian: :math:`\hat H = J^T H J` on ``(xx, xy, yy)``;
        - edge :math:`k = (a, b)` at its midpoint:
          :math:`\hat n_k \cdot \hat\nabla \hat u = (J \hat n_k) \cdot \nabla u
          = \alpha_k \partial_{n_k} u + \gamma_k g'(1/2)`, and
          :math:`g'(1/2)` from the Hermite data of the endpoints with
          :math:`g' = e_k \cdot \nabla u`, :math:`g'' = e_k^T H e_k`.

        Parameters
        ----------
        i
            Physical local dof (column of :math:`E`).
        geometry
            Output of :meth:`_geometry`.

        Returns
        -------
        list of (int, ndarray)
            Reference dof ``j`` and :math:`E_{ji}`, shape ``(Nel,)``.

        """
        J, e, alpha, gamma = (geometry[k] for k in ('J', 'e', 'alpha', 'gamma'))
        if i >= 18:
            return [(i, alpha[i - 18])]
        vertex, kind = divmod(i, 6)
        base = 6 * vertex
        column = []
        if kind == 0:
            # u^(v^) = u(v)
            column.append((base, np.ones(J.shape[-1])))
        elif kind <= 2:
            # d^_d u^ = sum_c J_cd d_c u: physical component c feeds reference d
            c = kind - 1
            column += [(base + 1 + d, J[c, d]) for d in range(2)]
        else:
            # H^_ab = sum_cd J_ca J_db H_cd; physical (xx, xy, yy) = (c, d) pairs,
            # the xy entry counted twice (H symmetric)
            c, d = _SYMMETRIC[kind - 3]
            for s, (a, b) in enumerate(_SYMMETRIC):
                coef = J[c, a] * J[d, b]
                if c != d:
                    coef = coef + J[d, a] * J[c, b]
                column.append((base + 3 + s, coef))
        for k, (a, b) in enumerate(_EDGES):
            if vertex not in (a, b):
                continue
            # the Hermite data enter g'(1/2) with sign -1 at x_a, +1 at x_b
            # for g, g''; g' = e . grad u enters with the same sign at both
            sign = -1.0 if vertex == a else 1.0
            if kind == 0:
                coef = sign * _HERMITE_VALUE * gamma[k]
            elif kind <= 2:
                coef = _HERMITE_SLOPE * gamma[k] * e[kind - 1, k]
            else:
                c, d = _SYMMETRIC[kind - 3]
                # e^T H e = e_x^2 H_xx + 2 e_x e_y H_xy + e_y^2 H_yy
                coef = sign * _HERMITE_CURVATURE * gamma[k] * (1 + (c != d)) * e[c, k] * e[d, k]
            column.append((18 + k, coef))
        return column
