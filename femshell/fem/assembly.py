r"""Fast assembly of the FvK membrane residual and tangent, near the memory floor.

:class:`~femshell.fem.model.ShellModel` writes the energy once, as scikit-fem forms; assembling those
forms at every Newton iteration is generic per-quadrature-point tensor algebra followed by a
COO -> CSR conversion (a sort).  :class:`MembraneAssembler` computes the *same* residual, tangent
and energy -- the same quadrature, the same bases, round-off agreement -- with everything that does
not depend on the state precomputed once per mesh:

* per element only ``J⁻¹`` and ``|det J|`` (affine triangles): the P2/P1 reference gradients and
  P1 values at the quadrature points enter through tiny dense products (``einsum``; all arrays laid
  out with the element index last, ``(..., n_elements)``, so that every operation streams);
* the global CSR pattern of the full tangent ``[[K_uu, K_uw], [K_wu, K_ww + B]]`` and, for every
  state-dependent element-matrix entry, its slot in the compact data of its block; the constant
  matrices (``K_uu``, the bending ``B``, and the state-independent ``W I`` parts of ``K_uw`` and
  ``K_ww``) are assembled once, into a template of the tangent's ``data``.

Per iteration: gather the element dofs, a few small contractions, one ``np.bincount`` per block,
and indexed writes of the block data into a copy of the template.  No sort, no COO.  The time is
then memory traffic (the tangent's ``data`` alone is ``8 nnz`` bytes), not flops.

The math (notation of :mod:`femshell.fem.model`; Voigt-free, tensors ``2 x 2``)
---------------------------------------------------------------------------
State at a quadrature point: ``ε = sym ∇U + ½ g ⊗ g + W I`` with ``g = ∇(ΠW)``, ``W = ΠW``;
``σ = c1 ε + c2 tr(ε) I`` with ``c1 = 1/(1+ν)``, ``c2 = ν/(1-ν²)`` (so ``C I = I/(1-ν)``).
For a vector in-plane basis function ``e_c φ_s`` and a membrane-``W`` basis function ``ψ_j``
(``a_j = ∇ψ_j``), ``δε_j = S_j + ψ_j I``, ``S_j = sym(g ⊗ a_j)``:

    r_u[c,s] = ∫ σ[c,:] · ∇φ_s
    r_w[j]   = ∫ (σ g) · a_j + tr(σ) ψ_j                       (then Πᵀ, bending, load)
    K_uw[c,s,j] = ∫ (C δε_j)[c,:] · ∇φ_s
    K_ww[j,k]   = ∫ C δε_j : δε_k + a_j · σ a_k                 (then Πᵀ · Π, + bending)

Modified Morley (membrane ``W`` = P1 interpolant, the fast path): ``g`` and ``a_j`` are constant
on each element, so only ``σ`` varies over it and, with ``t_j = g · a_j``, ``A_jk = a_j · a_k``:

    K_uw[c,s,j] = Σ_d (C S_j)[c,d] ∫∂_d φ_s  +  1/(1-ν) ∫ ψ_j ∂_c φ_s
    K_ww[j,k]   = |T| [ c1/2 (g·g) A_jk + (c1/2 + c2) t_j t_k ]
                  + (t_j m_k + m_j t_k)/(1-ν) + 2/(1-ν) M_jk + a_j · σ̄ a_k
    σ̄ = ∫ σ,  m_j = ∫ ψ_j,  M_jk = ∫ ψ_j ψ_k,  |T| = ∫ 1

(``C S_j : S_k = c1/2 [(g·g) A_jk + t_j t_k] + c2 t_j t_k``, ``tr C S_j = t_j/(1-ν)``); the
state-dependent part of ``K_ww`` is computed as the rank-4 sum
``a_j · (σ̄ + α I) a_k + t_j (β t_k + m_k/(1-ν)) + m_j t_k/(1-ν)``.

where every integral of basis functions alone is precomputed with the model's own quadrature
weights (so any quadrature order agrees with the model to round-off; order 2, the model's default,
is exact for all of these integrands: the strain is linear).  The last two terms of ``K_uw`` and
``K_ww`` that carry ``1/(1-ν)`` without ``t`` are state-independent and live in the template.
Argyris and any other membrane basis go through the general per-quadrature-point kernel (skfem's
basis values, stored element-first ``(E, ..., Q)``, the per-element products batched BLAS
matmuls): correct, ~10x skfem, not tuned further.

Element-array layout: in-plane dofs ``(c, s, E)`` -- component ``c`` of scalar function ``s``
(skfem's vector dof ``2 s + c``) -- so ``K_uw`` is ``(2, S, J, E)`` and ``K_ww`` ``(J, J, E)``.
"""

import numpy as np
import scipy.sparse as sp
from skfem import ElementTriP1

__all__ = ["MembraneAssembler"]


def _elementwise(field_values):
    """skfem ``(..., n_elements, n_qp)`` -> contiguous ``(..., n_qp, n_elements)``."""
    return np.ascontiguousarray(np.swapaxes(np.asarray(field_values), -1, -2))


def _csr_keys(A):
    """``row * n_cols + col`` of every stored entry of the csr ``A`` (ascending if canonical)."""
    rows = np.repeat(np.arange(A.shape[0], dtype=np.int64), np.diff(A.indptr))
    return rows * A.shape[1] + A.indices


def _transposed_pattern(indptr, indices, shape):
    """CSR pattern ``(perm, indptr_t, indices_t)`` of the transpose of the ``shape`` pattern
    ``(indptr, indices)``: entry ``k'`` of the transpose is entry ``perm[k']`` of the original."""
    label = sp.csr_matrix((np.arange(1, indices.size + 1, dtype=float), indices, indptr),
                          shape=shape)
    label_t = label.T.tocsr()
    label_t.sort_indices()
    perm_t = label_t.data.astype(np.intp) - 1
    return perm_t, label_t.indptr.astype(np.int64), label_t.indices


def _block_pattern(rows, cols, shape, extra=None):
    """CSR pattern of the entries ``(rows, cols)`` united with that of ``extra``, and the slot of
    each entry in it.

    Parameters
    ----------
    rows, cols : ndarray of int, same shape (...)
        Global row and column of every element-matrix entry.
    shape : tuple (n_rows, n_cols)
    extra : scipy.sparse.csr_matrix, optional
        A constant matrix (canonical) whose pattern joins the union.  When it already holds every
        entry (the bending pattern holds the membrane ``ww`` entries) its pattern is reused and
        the slots are found by a binary search instead of a sort.

    Returns
    -------
    indptr, indices : ndarray
        Canonical CSR pattern (sorted, no duplicates).
    slot : ndarray of intp, shape rows.shape
        Index into the pattern's data of each entry.
    extra_slot : ndarray of intp, shape (extra.nnz,) or None
    """
    n_rows, n_cols = shape
    keys = rows.astype(np.int64).ravel() * n_cols + cols.ravel()
    if extra is not None:
        extra_keys = _csr_keys(extra)
        slot = np.searchsorted(extra_keys, keys)
        found = slot < extra_keys.size
        found[found] = extra_keys[slot[found]] == keys[found]
        if found.all():
            return (extra.indptr.astype(np.int64), extra.indices, slot.reshape(rows.shape),
                    np.arange(extra_keys.size))
        keys = np.concatenate([keys, extra_keys])
    unique, slot = np.unique(keys, return_inverse=True)
    slot = slot.ravel().astype(np.intp)
    indptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(np.bincount(unique // n_cols, minlength=n_rows), out=indptr[1:])
    indices = unique % n_cols
    n_entries = rows.size
    extra_slot = slot[n_entries:] if extra is not None else None
    return indptr, indices, slot[:n_entries].reshape(rows.shape), extra_slot


def _selection(interpolant):
    """Column of the single unit entry of each row of ``Π`` (the vertex-value dof of ``ΠW``)."""
    P = sp.csr_matrix(interpolant)
    P.sum_duplicates()
    if not (np.array_equal(P.indptr, np.arange(P.shape[0] + 1)) and np.all(P.data == 1.0)):
        raise ValueError("the model's interpolant is not a 0/1 selection (one unit entry per "
                         "row); MembraneAssembler pulls back through Π by relabelling dofs")
    return P.indices.astype(np.intp)


class MembraneAssembler:
    r"""Residual, tangent and energy of a :class:`~femshell.fem.model.ShellModel`, fast.

    Returns exactly what ``model.residual`` / ``model.tangent`` / ``model.energy`` return (to
    round-off): full global vector / csr matrix, bending and load included.

    Parameters
    ----------
    model : ShellModel
        Supplies the bases (``inplane_basis``: any skfem ``ElementVector`` of a scalar element;
        ``membrane_deflection_basis``: P1 takes the fast path, anything else -- Argyris -- the
        general quadrature kernel), ``interpolant`` (a 0/1 selection), ``nu`` and the constant
        ``membrane_uu``, ``bending_stiffness`` and ``load``.  Read once, at construction.
    kernel : {"auto", "general"}, default "auto"
        ``"auto"``: the P1 fast path where it applies, else the general quadrature kernel;
        ``"general"`` forces the latter (a cross-check of the fast path).

    Attributes
    ----------
    fast_path : bool
        True when the membrane ``W`` is P1 (modified Morley): ``∇ΠW`` constant per element.
    nnz : int
        Nonzeros of the tangent's pattern.

    Notes
    -----
    The returned tangents share the read-only ``indices`` / ``indptr`` arrays of one pattern (each
    has its own ``data``); in-place pattern changes (``eliminate_zeros``) raise -- copy first.
    The pattern is the same at every state (the element connectivity; numerically zero entries
    are kept), so a solver's symbolic analysis can be reused across Newton iterations.
    Setup (a sort of the element entries) costs about one skfem tangent assembly, a quarter of
    building the model.  It holds ~3.6 KB per element for Morley + P2 (32 KB for Argyris), most
    of it the tangent's pattern, template and slots (``nnz`` ~ 150 per element for Morley + P2).
    """

    def __init__(self, model, kernel="auto"):
        if kernel not in ("auto", "general"):
            raise ValueError(f"kernel={kernel!r} is not known; use 'auto' or 'general'")
        ub, mb = model.inplane_basis, model.membrane_deflection_basis
        nu = float(model.nu)
        self.nu = nu
        self._c1 = 1.0 / (1.0 + nu)                 # σ = c1 ε + c2 tr(ε) I
        self._c2 = nu / (1.0 - nu ** 2)
        self._cI = 1.0 / (1.0 - nu)                 # C I = I / (1-ν)
        self.n_inplane, self.n_deflection = model.n_inplane, model.n_deflection
        self.n_dofs = self.n_inplane + self.n_deflection
        self.bending_stiffness = sp.csr_matrix(model.bending_stiffness, copy=True)
        self.bending_stiffness.sum_duplicates()
        self.load = np.asarray(model.load, dtype=float)
        n_el = model.mesh.t.shape[1]
        self.n_elements = n_el

        # -- quadrature weights and the in-plane scalar gradients ∂_d φ_s, (S, 2, Q, E) -------
        dx = _elementwise(ub.dx)                                         # (Q, E)
        self._dx = dx
        if ub.Nbfun % 2:
            raise ValueError("inplane_basis must be a 2D vector element (ElementVector)")
        n_s = ub.Nbfun // 2
        G = np.empty((n_s, 2) + dx.shape)
        for s in range(n_s):       # skfem's ElementVector interleaves: local dof 2 s + c = e_c φ_s
            gx, gy = ub.basis[2 * s][0].grad, ub.basis[2 * s + 1][0].grad
            if not (np.array_equal(gx[0], gy[1]) and not gx[1].any() and not gy[0].any()):
                raise ValueError("inplane_basis is not skfem's interleaved ElementVector layout")
            G[s] = _elementwise(gx[0])
        # element dofs in (component c, scalar function s) layout, (2, S, E)
        self._udofs = np.ascontiguousarray(
            ub.element_dofs.reshape(n_s, 2, n_el).transpose(1, 0, 2), dtype=np.intp)

        # -- membrane deflection: values/gradients, dofs pulled back through Π ---------------
        select = _selection(model.interpolant)
        self._wdofs = np.ascontiguousarray(select[mb.element_dofs], dtype=np.intp)  # (J, E)
        n_w = mb.Nbfun
        psi = np.stack([_elementwise(mb.basis[j][0]) for j in range(n_w)])           # (J, Q, E)
        dpsi = np.stack([_elementwise(mb.basis[j][0].grad) for j in range(n_w)])     # (J,2,Q,E)
        self.fast_path = (kernel == "auto" and isinstance(mb.elem, ElementTriP1)
                          and self._init_reference(ub, mb, G, psi, dpsi))
        if not self.fast_path:
            # the general kernel works element-first (skfem's own order), so that the per-element
            # dense products are batched BLAS matmuls: arrays (E, ..., Q)
            self._dx = np.ascontiguousarray(ub.dx)                              # (E, Q)
            self._grad_u = np.ascontiguousarray(G.transpose(3, 0, 1, 2))        # (E, S, 2, Q)
            self._psi = np.ascontiguousarray(psi.transpose(2, 0, 1))            # (E, J, Q)
            self._dpsi = np.ascontiguousarray(dpsi.transpose(3, 1, 0, 2))       # (E, 2, J, Q)
            self._udofs_e = np.ascontiguousarray(self._udofs.transpose(2, 0, 1))  # (E, 2, S)
            self._wdofs_e = np.ascontiguousarray(self._wdofs.T)                   # (E, J)

        # -- the tangent's CSR pattern and the scatter slots --------------------------------
        self._build_pattern(sp.csr_matrix(model.membrane_uu), n_s, n_w)
        if self.fast_path:
            self._add_constant_parts(psi, G, dx)

    def _add_constant_parts(self, psi, G, dx):
        """Add the state-independent parts of ``K_uw``, ``K_ww`` to the compact block data, once:
        ``1/(1-ν) ∫ ψ_j ∂_c φ_s`` and ``2/(1-ν) ∫ ψ_j ψ_k`` (the ``W I`` part of the strain).

        ``psi`` (J, Q, E), ``G`` (S, 2, Q, E) and ``dx`` (Q, E), as in :meth:`__init__`.
        """
        D = np.einsum("jqe,scqe,qe->csje", psi, G, dx) * self._cI          # (2, S, J, E)
        M2 = np.einsum("jqe,kqe,qe->jke", psi, psi, dx) * (2.0 * self._cI)  # (J, J, E)
        self._const_uw += np.bincount(self._slot_uw.ravel(), D.ravel(),
                                      minlength=self._nnz_uw)
        self._const_ww += np.bincount(self._slot_ww.ravel(), M2.ravel(),
                                      minlength=self._nnz_ww)

    def _init_reference(self, ub, mb, G, psi, dpsi):
        r"""Reference-element data of the fast path (affine triangles, P1 membrane ``W``).

        ``∂_d φ_s(q) = Σ_i J⁻¹[i, d] ∂̂_i φ̂_s(q̂)``, ``dA = |det J| ŵ_q``: per element only
        ``J⁻¹`` (2, 2, E); the reference gradients enter through small dense products.  Checked
        against the bases' own values; returns False (general kernel) if they differ.
        """
        mapping = getattr(ub, "mapping", None)
        inv_jac = getattr(mapping, "invA", None)
        scalar = getattr(ub.elem, "elem", None)
        if inv_jac is None or scalar is None or getattr(mapping, "tind", None) is not None:
            return False
        X, w_ref = ub.quadrature
        n_s, n_q = G.shape[0], X.shape[1]
        ref_grad = np.stack([scalar.lbasis(X, s)[1] for s in range(n_s)])         # (S, 2, Q)
        ref_psi = np.stack([mb.elem.lbasis(X, j)[0] for j in range(psi.shape[0])])  # (J, Q)
        inv_jac = np.ascontiguousarray(inv_jac)                                    # (2, 2, E)
        G_rebuilt = np.einsum("ide,siq->sdqe", inv_jac, ref_grad)
        a = dpsi[:, :, 0]                                                          # (J, 2, E)
        if not (np.allclose(G_rebuilt, G, rtol=0, atol=1e-12 * np.abs(G).max())
                and np.allclose(psi, ref_psi[:, :, None], rtol=0, atol=1e-14)
                and np.allclose(dpsi, a[:, :, None], rtol=0, atol=1e-12 * np.abs(a).max())):
            return False
        self._inv_jac = inv_jac
        # ∇̂U[c, i, q] = Σ_s U_cs ∂̂_i φ̂_s(q̂):  (2Q, S) @ (S, E) per component
        self._ref_grad = np.ascontiguousarray(ref_grad.transpose(1, 2, 0).reshape(2 * n_q, n_s))
        self._ref_psi = np.ascontiguousarray(ref_psi.T)                            # (Q, J)
        self._ref_gbar = np.einsum("siq,q->si", ref_grad, w_ref)      # ∫̂ ∂̂_i φ̂_s, (S, 2)
        self._detabs = np.abs(np.asarray(mapping.detA, dtype=float))               # (E,)
        self._a = np.ascontiguousarray(a)
        self._area = self._dx.sum(axis=0)                                          # |T|
        self._m = np.einsum("qj,qe->je", self._ref_psi, self._dx)                  # ∫ψ_j (J, E)
        return True

    # -- setup ---------------------------------------------------------------------------------

    def _build_pattern(self, K_uu, n_s, n_w):
        n_u, n_w_glob, n_el = self.n_inplane, self.n_deflection, self.n_elements
        K_uu = K_uu.copy()
        K_uu.sum_duplicates()
        rows_uw = np.broadcast_to(self._udofs[:, :, None, :], (2, n_s, n_w, n_el))
        cols_uw = np.broadcast_to(self._wdofs[None, None], (2, n_s, n_w, n_el))
        ptr_b, ind_b, self._slot_uw, _ = _block_pattern(rows_uw, cols_uw, (n_u, n_w_glob))
        self._nnz_uw = ind_b.size
        rows_ww = np.broadcast_to(self._wdofs[:, None, :], (n_w, n_w, n_el))
        cols_ww = np.broadcast_to(self._wdofs[None, :, :], (n_w, n_w, n_el))
        ptr_w, ind_w, self._slot_ww, bend_slot = _block_pattern(
            rows_ww, cols_ww, (n_w_glob, n_w_glob), extra=self.bending_stiffness)
        self._nnz_ww = ind_w.size
        # K_wu = K_uwᵀ: csr of the transpose, entry k' of which is entry perm[k'] of K_uw
        perm_t, ptr_bt, ind_bt = _transposed_pattern(ptr_b, ind_b, (n_u, n_w_glob))

        # global rows: top = [K_uu | K_uw], bottom = [K_wu | K_ww + B]
        len_a, len_b = np.diff(K_uu.indptr), np.diff(ptr_b)
        len_bt, len_w = np.diff(ptr_bt), np.diff(ptr_w)
        indptr = np.zeros(self.n_dofs + 1, dtype=np.int64)
        np.cumsum(np.concatenate([len_a + len_b, len_bt + len_w]), out=indptr[1:])
        nnz = int(indptr[-1])
        idx_dtype = np.int32 if max(nnz, self.n_dofs) < 2 ** 31 - 1 else np.int64

        def global_slots(ptr, row_offset, col_shift_len):
            """Global data index of every entry of a block whose rows start at global row
            ``row_offset``, placed after ``col_shift_len[row]`` entries of the block to its left:
            ``indptr[row_offset + row] + col_shift_len[row] + (k - ptr[row])``."""
            n_rows = ptr.size - 1
            shift = indptr[row_offset:row_offset + n_rows] + col_shift_len - ptr[:-1]
            return np.arange(ptr[-1], dtype=np.int64) + np.repeat(shift, np.diff(ptr))

        zeros_u, zeros_w = np.zeros(n_u, np.int64), np.zeros(n_w_glob, np.int64)
        g_a = global_slots(K_uu.indptr.astype(np.int64), 0, zeros_u)
        g_b = global_slots(ptr_b, 0, len_a)
        g_bt = global_slots(ptr_bt, n_u, zeros_w)
        g_w = global_slots(ptr_w, n_u, len_bt)
        indices = np.empty(nnz, dtype=idx_dtype)
        indices[g_a] = K_uu.indices
        indices[g_b] = ind_b + n_u
        indices[g_bt] = ind_bt
        indices[g_w] = ind_w + n_u

        template = np.zeros(nnz)                       # the constant block K_uu
        template[g_a] = K_uu.data
        bending = np.zeros(ind_w.size)                 # B in the compact order of its block
        np.add.at(bending, bend_slot, self.bending_stiffness.data)
        self._const_ww = bending                       # constant parts in compact block order
        self._const_uw = np.zeros(ind_b.size)
        g_bt_of_b = np.empty_like(g_bt)                # global slot of the transpose entry
        g_bt_of_b[perm_t] = g_bt
        self._template = template
        self._g_uw, self._g_wu, self._g_ww = g_b, g_bt_of_b, g_w
        indptr = indptr.astype(idx_dtype)
        indices.flags.writeable = False
        indptr.flags.writeable = False
        self._indptr, self._indices = indptr, indices
        self.nnz = nnz

    # -- state ---------------------------------------------------------------------------------

    def _state(self, x):
        """Quadrature-point state: dict with ``g`` = ∇ΠW, ``eps`` and ``sigma`` (components
        xx, yy, xy) and ``xw``.  Fast path: ``g`` (2, E), fields (Q, E); general kernel: ``g``
        (2, E, Q), fields (E, Q)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_dofs,):
            raise ValueError(f"state has shape {x.shape}, expected ({self.n_dofs},) = "
                             "[U dofs ; W dofs]")
        xu, xw = x[:self.n_inplane], x[self.n_inplane:]
        if self.fast_path:
            ue = xu[self._udofs]                                       # (2, S, E)
            we = xw[self._wdofs]                                       # (J, E)
            n_q = self._dx.shape[0]
            # ∇̂U[c, i, q].  The tiny dense products are einsums, not BLAS: a threaded BLAS call
            # on a (6, 6) x (6, E) product waits for its second thread (ms on a busy machine)
            gh = np.einsum("ks,cse->cke", self._ref_grad, ue).reshape(2, 2, n_q, -1)
            ij = self._inv_jac                                         # ∂_d = Σ_i J⁻¹[i, d] ∂̂_i
            u_xx = ij[0, 0] * gh[0, 0] + ij[1, 0] * gh[0, 1]
            u_yy = ij[0, 1] * gh[1, 0] + ij[1, 1] * gh[1, 1]
            u_sh = (ij[0, 1] * gh[0, 0] + ij[1, 1] * gh[0, 1]         # ∂_y U_x + ∂_x U_y
                    + ij[0, 0] * gh[1, 0] + ij[1, 0] * gh[1, 1])
            w = np.einsum("qj,je->qe", self._ref_psi, we)              # ΠW at the points
            a = self._a
            g = np.stack([np.einsum("je,je->e", a[:, 0], we),
                          np.einsum("je,je->e", a[:, 1], we)])        # ∇ΠW, constant
            gq = g[:, None, :]
        else:
            # element-first: ∇U[c, d] = Σ_s U_cs ∂_d φ_s, each (E, Q)
            ue, we = xu[self._udofs_e], xw[self._wdofs_e]              # (E, 2, S), (E, J)
            grad_u = np.einsum("ecs,esdq->cdeq", ue, self._grad_u)
            u_xx, u_yy, u_sh = grad_u[0, 0], grad_u[1, 1], grad_u[0, 1] + grad_u[1, 0]
            w = np.einsum("ej,ejq->eq", we, self._psi)
            g = np.einsum("ej,edjq->deq", we, self._dpsi)               # (2, E, Q)
            gq = g
        # ε = sym ∇U + ½ g ⊗ g + W I
        exx = u_xx + 0.5 * gq[0] ** 2 + w
        eyy = u_yy + 0.5 * gq[1] ** 2 + w
        exy = 0.5 * (u_sh + gq[0] * gq[1])
        # σ = c1 ε + c2 tr(ε) I
        p = self._c2 * (exx + eyy)
        sigma = (self._c1 * exx + p, self._c1 * eyy + p, self._c1 * exy)
        return dict(g=g, eps=(exx, eyy, exy), sigma=sigma, xw=xw)

    # -- energy and residual -------------------------------------------------------------------

    def energy(self, x, load_factor=1.0):
        """Total potential energy ``Π(x)``, as ``model.energy``."""
        bending, stretching, work = self.energy_parts(x, load_factor)
        return bending + stretching - work

    def energy_parts(self, x, load_factor=1.0):
        """``(bending, stretching, pressure work)`` of ``Π = bending + stretching - work``,
        as ``model.energy_parts``."""
        st = self._state(x)
        (exx, eyy, exy), (sxx, syy, sxy) = st["eps"], st["sigma"]
        stretching = 0.5 * np.sum(self._dx * (sxx * exx + syy * eyy + 2.0 * sxy * exy))
        xw = st["xw"]
        return (0.5 * xw @ (self.bending_stiffness @ xw), stretching,
                load_factor * self.load @ xw)

    def _residual(self, st, load_factor):
        dx = self._dx
        sxx, syy, sxy = (s * dx for s in st["sigma"])                 # σ dA at the points
        tr = sxx + syy
        g = st["g"]
        if self.fast_path:
            # r_u[c, s] = Σ_q Σ_i ∂̂_i φ̂_s(q̂) H[c, i, q],  H[c, i] = Σ_d J⁻¹[i, d] σ[c, d] dA
            ij = self._inv_jac
            n_q = dx.shape[0]
            H = np.empty((2, 2, n_q, self.n_elements))
            for i in range(2):
                H[0, i] = ij[i, 0] * sxx + ij[i, 1] * sxy
                H[1, i] = ij[i, 0] * sxy + ij[i, 1] * syy
            r_u = np.einsum("ks,cke->cse", self._ref_grad, H.reshape(2, 2 * n_q, -1))
            sb = (sxx.sum(0), syy.sum(0), sxy.sum(0))                  # σ̄ = ∫σ
            sg = (sb[0] * g[0] + sb[2] * g[1], sb[2] * g[0] + sb[1] * g[1])
            a = self._a
            r_w = a[:, 0] * sg[0] + a[:, 1] * sg[1] + np.einsum("qj,qe->je", self._ref_psi, tr)
            udofs, wdofs = self._udofs, self._wdofs
        else:
            # r_u[c, s] = Σ_q Σ_d σ[c, d] ∂_d φ_s, element-first (E, 2, S) and r_w (E, J)
            sigma = np.array([[sxx, sxy], [sxy, syy]])                 # (2, 2, E, Q)
            r_u = np.einsum("esdq,cdeq->ecs", self._grad_u, sigma)
            sg = np.stack([sxx * g[0] + sxy * g[1], sxy * g[0] + syy * g[1]])
            r_w = (np.einsum("edjq,deq->ej", self._dpsi, sg)
                   + np.einsum("ejq,eq->ej", self._psi, tr))
            udofs, wdofs = self._udofs_e, self._wdofs_e
        xw = st["xw"]
        ru = np.bincount(udofs.ravel(), r_u.ravel(), minlength=self.n_inplane)
        rw = np.bincount(wdofs.ravel(), r_w.ravel(), minlength=self.n_deflection)
        rw += self.bending_stiffness @ xw - load_factor * self.load
        return np.concatenate([ru, rw])

    def residual(self, x, load_factor=1.0):
        """Gradient ``R = ∂Π/∂x``, shape (n_dofs,), as ``model.residual``."""
        return self._residual(self._state(x), load_factor)

    # -- tangent -------------------------------------------------------------------------------

    def _element_tangents(self, st):
        """``K_uw`` (2, S, J, E) and ``K_ww`` (J, J, E) element matrices; on the fast path
        without their state-independent parts (assembled once into ``_const_uw/ww``)."""
        if self.fast_path:
            return self._reference_element_tangents(st)
        return self._general_element_tangents(st)

    def _reference_element_tangents(self, st):
        """Fast path (P1 membrane ``W``, affine triangles): ``g`` and ``a_j`` constant per
        element, ``K_ww`` as a rank-4 sum (module docstring); shapes as in
        :meth:`_element_tangents`."""
        c1, c2, cI = self._c1, self._c2, self._cI
        g = st["g"]
        a = self._a
        t = a[:, 0] * g[0] + a[:, 1] * g[1]                        # t_j = g·a_j, (J, E)
        # C S_j, S_j = sym(g ⊗ a_j):  (C S_j)[c, d], each (J, E)
        cs_xx = c1 * g[0] * a[:, 0] + c2 * t
        cs_yy = c1 * g[1] * a[:, 1] + c2 * t
        cs_xy = 0.5 * c1 * (g[0] * a[:, 1] + g[1] * a[:, 0])
        # K_uw[c, s, j] = Σ_i ∫̂∂̂_iφ̂_s  |det J| Σ_d J⁻¹[i, d] (C S_j)[c, d]
        ij, det = self._inv_jac, self._detabs
        Y = np.empty((2, 2) + t.shape)                             # (c, i, J, E)
        for i in range(2):
            Y[0, i] = (det * ij[i, 0]) * cs_xx + (det * ij[i, 1]) * cs_xy
            Y[1, i] = (det * ij[i, 0]) * cs_xy + (det * ij[i, 1]) * cs_yy
        k_uw = np.einsum("si,cije->csje", self._ref_gbar, Y)           # (2, S, J, E)
        sxx, syy, sxy = (np.einsum("qe,qe->e", s, self._dx) for s in st["sigma"])  # σ̄
        # K_ww as a rank-4 sum  Σ_r L_r[j] R_r[k]  (one pass over the (J, J, E) output):
        #   a_j · (σ̄ + α I) a_k + t_j (β t_k + m_k/(1-ν)) + m_j t_k/(1-ν),
        #   α = c1/2 |T| g·g,  β = (c1/2 + c2) |T|
        area = self._area
        alpha = 0.5 * c1 * area * (g[0] ** 2 + g[1] ** 2)
        beta = (0.5 * c1 + c2) * area
        m = self._m
        L = np.stack([a[:, 0], a[:, 1], t, m])                             # (4, J, E)
        R = np.stack([(sxx + alpha) * a[:, 0] + sxy * a[:, 1],
                      sxy * a[:, 0] + (syy + alpha) * a[:, 1],
                      beta * t + cI * m,
                      cI * t])
        k_ww = np.einsum("rje,rke->jke", L, R)
        return k_uw, k_ww

    def _general_element_tangents(self, st):
        """General kernel: every term at the quadrature points, element-first; shapes as in
        :meth:`_element_tangents`."""
        c1, c2 = self._c1, self._c2
        g = st["g"]
        # arrays element-first (E, J, Q)
        dx, psi, dpsi = self._dx[:, None, :], self._psi, self._dpsi
        g0, g1 = g[0][:, None, :], g[1][:, None, :]
        # δε_j = sym(g ⊗ a_j) + ψ_j I, components (xx, yy, xy)
        dxx = g0 * dpsi[:, 0] + psi
        dyy = g1 * dpsi[:, 1] + psi
        dxy = 0.5 * (g0 * dpsi[:, 1] + g1 * dpsi[:, 0])
        p = c2 * (dxx + dyy)
        Txx, Tyy, Txy = (c1 * dxx + p) * dx, (c1 * dyy + p) * dx, (c1 * dxy) * dx   # C δε dA
        n_el, n_j = self.n_elements, psi.shape[1]

        def by_element(parts):
            """[(E, J, Q), ...] -> (E, J, V Q)."""
            out = np.empty((n_el, n_j, len(parts), dx.shape[-1]))
            for v, part in enumerate(parts):
                out[:, :, v] = part
            return out.reshape(n_el, n_j, -1)

        # per-element dense products as batched BLAS matmuls (the right factor a transposed view)
        # K_uw[c, s, j] = Σ_dq ∂_d φ_s (C δε_j)[c, d] dA
        G = self._grad_u.reshape(n_el, self._grad_u.shape[1], -1)         # (E, S, 2Q)
        k_uw = np.stack([G @ by_element([Txx, Txy]).transpose(0, 2, 1),
                         G @ by_element([Txy, Tyy]).transpose(0, 2, 1)])   # (2, E, S, J)
        k_uw = k_uw.transpose(0, 2, 3, 1)                                  # (2, S, J, E)
        # K_ww[j, k] = Σ_q C δε_j : δε_k dA + a_j · σ a_k dA
        sxx, syy, sxy = (s[:, None, :] * dx for s in st["sigma"])
        left = by_element([Txx, Tyy, 2.0 * Txy, dpsi[:, 0], dpsi[:, 1]])
        right = by_element([dxx, dyy, dxy, sxx * dpsi[:, 0] + sxy * dpsi[:, 1],
                            sxy * dpsi[:, 0] + syy * dpsi[:, 1]])
        k_ww = (left @ right.transpose(0, 2, 1)).transpose(1, 2, 0)          # (J, J, E)
        return k_uw, k_ww

    def _tangent(self, st):
        k_uw, k_ww = self._element_tangents(st)
        data = self._template.copy()
        b = np.bincount(self._slot_uw.ravel(), k_uw.ravel(), minlength=self._nnz_uw)
        b += self._const_uw
        data[self._g_uw] = b
        data[self._g_wu] = b
        w = np.bincount(self._slot_ww.ravel(), k_ww.ravel(), minlength=self._nnz_ww)
        w += self._const_ww
        data[self._g_ww] = w
        K = sp.csr_matrix((data, self._indices, self._indptr), shape=(self.n_dofs,) * 2,
                          copy=False)
        K.has_sorted_indices = True
        return K

    def tangent(self, x):
        """Consistent tangent ``K = ∂²Π/∂x²`` (csr, symmetric), as ``model.tangent``."""
        return self._tangent(self._state(x))

    def residual_and_tangent(self, x, load_factor=1.0):
        """``(residual(x, load_factor), tangent(x))`` from one interpolation of the state."""
        st = self._state(x)
        return self._residual(st, load_factor), self._tangent(st)

    # -- reduction to the free unknowns --------------------------------------------------------

    def reduce_matrix(self, K, constraints):
        r"""``Zᵀ K Z`` of a tangent from this assembler, as ``constraints.reduce_matrix(K)``.

        When every column of ``Z`` has a single entry in a distinct row (a clamped Morley edge,
        the indenter: a selection, possibly scaled), ``Zᵀ K Z = diag(v) K[i][:, i] diag(v)`` is
        a gather from ``K.data`` through slots computed once per ``constraints`` (the last one is
        cached); otherwise (Argyris' boundary Hessian columns) the sparse triple product.

        Parameters
        ----------
        K : csr_matrix, shape (n_dofs, n_dofs)
            A tangent returned by this assembler (its pattern).
        constraints : femshell.fem.model.Constraints

        Returns
        -------
        csr_matrix, shape (m, m)
            Canonical; on the gather path it shares a read-only pattern with the other
            reductions by the same ``constraints``.
        """
        Z = constraints.Z
        cached = getattr(self, "_reduction", None)
        if cached is None or cached[0] is not Z:
            self._reduction = cached = (Z, self._selection_reduction(Z))
        plan = cached[1]
        if plan is None or not np.shares_memory(K.indices, self._indices):
            return constraints.reduce_matrix(K)
        slots, scale, indices, indptr, m = plan
        data = K.data[slots]
        if scale is not None:
            data *= scale
        R = sp.csr_matrix((data, indices, indptr), shape=(m, m), copy=False)
        R.has_sorted_indices = True
        return R

    def _selection_reduction(self, Z):
        """Slots of ``K[i][:, i]`` in the tangent's data, or None if ``Z`` is no selection."""
        Z = sp.csc_matrix(Z)
        if Z.shape[0] != self.n_dofs or np.any(np.diff(Z.indptr) != 1):
            return None
        rows = Z.indices
        if np.bincount(rows, minlength=self.n_dofs).max(initial=0) > 1:
            return None
        v, m = Z.data, rows.size
        if np.all(np.diff(rows) > 0):
            # free dofs in ascending order (Constraints.fixing, with_prescribed): the kept
            # entries of each kept row stay in order, with sorted columns
            new = np.full(self.n_dofs, -1, dtype=np.int64)
            new[rows] = np.arange(m)
            row_new = np.repeat(new, np.diff(self._indptr))
            col_new = new[self._indices]
            slots = np.flatnonzero((row_new >= 0) & (col_new >= 0))
            row_new = row_new[slots]
            indices = col_new[slots].astype(self._indices.dtype)
            indptr = np.zeros(m + 1, dtype=self._indptr.dtype)
            np.cumsum(np.bincount(row_new, minlength=m), out=indptr[1:])
        else:
            label = sp.csr_matrix((np.arange(1, self.nnz + 1, dtype=float), self._indices,
                                   self._indptr), shape=(self.n_dofs,) * 2)
            sub = label[rows][:, rows].tocsr()
            sub.sort_indices()
            slots = sub.data.astype(np.intp) - 1
            indices, indptr = sub.indices, sub.indptr
            row_new = np.repeat(np.arange(m), np.diff(indptr))
        scale = None if np.all(v == 1.0) else v[row_new] * v[indices]
        indices.flags.writeable = False
        indptr.flags.writeable = False
        return slots, scale, indices, indptr, m
