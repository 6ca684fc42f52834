r"""Sparse direct solvers for the FvK tangent: one interface, several backends.

The Newton tangent of the shell is a large, sparse, symmetric and (away from stable equilibria)
indefinite matrix whose sparsity pattern does not change on a given mesh.  This module factorizes
such matrices and reports their inertia ``(n_pos, n_neg, n_zero)``, the numbers of positive,
negative and zero eigenvalues, which the damped Newton and the stability check need (Sylvester's
law of inertia: the inertia of :math:`A = L D L^T` is that of :math:`D`).

    from femshell.solve.linalg import SparseSolver, factorize
    F = factorize(K)                  # one matrix
    x = F.solve(b)                    # b of shape (n,) or (n, k)
    F.inertia                         # (n_pos, n_neg, n_zero), or None if the backend can't tell
    solver = SparseSolver()           # a sequence of matrices on one mesh: the ordering is
    F = solver.factorize(K)           # computed once and reused

Backends
--------
``"pardiso"``
    Intel MKL PARDISO through :mod:`pypardiso` (``pip install pypardiso``, x86-64 only).
    Symmetric matrices: symmetric-indefinite ``L D L^T`` (``mtype=-2``, Bunch--Kaufman pivoting
    within supernodes, tiny pivots perturbed to ``1e-8 ||A||``) of the upper triangle of
    :math:`(A + A^T) / 2` in CSR; the inertia is PARDISO's ``iparm(22)``, ``iparm(23)``.  A
    :class:`SparseSolver` keeps the symbolic analysis (METIS nested dissection, phase 11) and
    reuses it for every matrix whose pattern is the analysed one or part of it (scipy drops
    entries that come out exactly zero, so a tangent's pattern can shrink with the state); then
    a factorization is the numerical phase 22 only.  Up to ``max_factors`` factors share one
    analysis (PARDISO's ``maxfct`` / ``mnum``); each :class:`Factor` owns its slot, so live
    factors never overwrite each other.  General matrices (``symmetric=False``): ``mtype=11``
    with scaling and matching.  ``SparseSolver(precision="single")`` factorizes and solves in
    single precision (``iparm(28) = 1``, the values and right-hand sides cast to float32): about
    2/3 of the time and factor memory, the same inertia, solves to ~1e-4 -- for preconditioners
    only (the inexact Newton's), never for a stability check.
``"superlu"``
    :func:`scipy.sparse.linalg.splu`, always available.  Symmetric matrices are scaled to unit
    diagonal (``S A S``, ``S = |diag A|^(-1/2)``) and factorized in SuperLU's symmetric mode
    (ordering ``MMD_AT_PLUS_A``, a diagonal pivot kept if at least
    :data:`SUPERLU_DIAG_PIVOT_THRESH` of its column), several times faster than the default
    COLAMD ordering with partial pivoting on the FvK tangent.  When every pivot was diagonal,
    :math:`P A P^T = L U` with :math:`U = D L^T` and the inertia is the signs of ``diag(U)``
    (free); otherwise ``inertia`` is ``None``.  No analysis is reused.
``"auto"`` (default)
    ``"pardiso"`` when pypardiso and MKL load, else ``"superlu"``.

The environment variable ``FEMSHELL_SOLVER`` (``auto``, ``pardiso`` or ``superlu``) overrides the
``backend`` argument everywhere, so that a whole run can be switched without editing code.

Threads: MKL takes its thread count from ``MKL_NUM_THREADS``, else ``OMP_NUM_THREADS``, else the
number of cores, when it is first loaded (the first PARDISO factorization); set them before
that.  SuperLU is sequential.

Memory: a PARDISO factor is freed when its :class:`Factor` is garbage collected or
:meth:`Factor.free` is called; the analysis when the last factor and the solver using it are
gone.

Errors: a singular matrix raises :class:`SingularMatrixError`, any other failure of a backend
:class:`FactorizationError`; both subclass :class:`numpy.linalg.LinAlgError`.  PARDISO does not
fail on a zero pivot but perturbs it, so a factor with perturbed pivots (or a SuperLU factor with
a relative pivot below :data:`SMALL_PIVOT`) is checked by solving for a random right-hand
side: a relative residual above :data:`SINGULAR_RESIDUAL` means singular.  A successful
factorization therefore has ``n_zero == 0``.  Naming a backend that is not installed raises
:class:`BackendUnavailableError` (an :class:`ImportError`) that says how to install it; an unknown
name raises :class:`ValueError`.

Examples
--------
>>> import scipy.sparse as sp
>>> from femshell.solve.linalg import factorize
>>> A = sp.diags([1.0, -2.0, 3.0]).tocsr()
>>> F = factorize(A)
>>> F.solve([1.0, 1.0, 1.0]).round(3).tolist()
[1.0, -0.5, 0.333]
>>> F.inertia
(2, 1, 0)

"""

import ctypes
import os
import time
import weakref

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = [
    "BACKENDS",
    "BackendUnavailableError",
    "Factor",
    "FactorizationError",
    "SingularMatrixError",
    "SparseSolver",
    "available_backends",
    "equilibrated",
    "factorization_count",
    "factorize",
    "shared_solver",
    "is_positive_definite",
    "resolve_backend",
]

BACKENDS = ("auto", "pardiso", "superlu")
"""Names accepted for ``backend`` and for the ``FEMSHELL_SOLVER`` environment variable."""

ENV_VAR = "FEMSHELL_SOLVER"

_INSTALL_HINT = {
    "pardiso": "install it with `pip install pypardiso` (pulls in the MKL wheel)",
    "superlu": "it ships with scipy; check the scipy installation",
}


class FactorizationError(np.linalg.LinAlgError):
    """A sparse factorization or solve failed."""


class SingularMatrixError(FactorizationError):
    """The matrix is singular (to working precision)."""


class BackendUnavailableError(ImportError):
    """A solver backend was requested explicitly but cannot be imported."""


# --------------------------------------------------------------------------- backend choice


def _pardiso_importable():
    """Whether pypardiso imports and finds MKL (tests monkeypatch this to force the fallback)."""
    try:
        _PardisoHandle._solver_class()
    except (ImportError, OSError):
        return False
    return True


def available_backends():
    """Return the names of the backends that work in this environment.

    Returns
    -------
    tuple of str
        Always contains ``"superlu"``; ``"pardiso"`` first when pypardiso and MKL load.

    """
    return ("pardiso", "superlu") if _pardiso_importable() else ("superlu",)


def resolve_backend(backend="auto"):
    """Turn a backend name (or the ``FEMSHELL_SOLVER`` override) into a working backend.

    Parameters
    ----------
    backend : str
        One of :data:`BACKENDS`.  Ignored when ``FEMSHELL_SOLVER`` is set.

    Returns
    -------
    str
        ``"pardiso"`` or ``"superlu"``.

    Raises
    ------
    ValueError
        Unknown backend name.
    BackendUnavailableError
        The backend was named explicitly but cannot be loaded.

    """
    env = os.environ.get(ENV_VAR, "").strip().lower()
    source = f"the environment variable {ENV_VAR}" if env else "the argument backend"
    name = env or backend
    if not isinstance(name, str) or name.lower() not in BACKENDS:
        raise ValueError(
            f"Unknown linear solver backend {name!r} (from {source}); "
            f"choose one of {', '.join(repr(b) for b in BACKENDS)}."
        )
    name = name.lower()
    if name == "auto":
        return "pardiso" if _pardiso_importable() else "superlu"
    if name == "pardiso" and not _pardiso_importable():
        raise BackendUnavailableError(
            f"Linear solver backend 'pardiso' (from {source}) is not available: "
            f"{_INSTALL_HINT['pardiso']}, or choose backend='superlu'."
        )
    return name


# --------------------------------------------------------------------------- matrix checks


def _as_square_csr(A, sort=True):
    """``A`` as float64 CSR (no copy if it is one); with ``sort``, its indices sorted (a copy
    if they were not).  Unsorted indices are left to :func:`_pattern` otherwise: a match with a
    cached pattern proves them sorted without the O(nnz) check."""
    if not sp.issparse(A):
        raise TypeError(
            f"Expected a scipy.sparse matrix, got {type(A).__name__}; "
            "wrap dense arrays with scipy.sparse.csr_array(A)."
        )
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"Matrix must be square, got shape {A.shape}.")
    A = sp.csr_matrix(A, dtype=np.float64)
    if sort and not A.has_sorted_indices:
        A = A.sorted_indices()
    return A


SYMMETRY_RTOL = 1e-10
"""Largest relative asymmetry accepted from a matrix factorized as symmetric."""


def _asymmetry_error(asymmetry, rtol=SYMMETRY_RTOL):
    """The :class:`ValueError` for a matrix whose relative asymmetry exceeds ``rtol``."""
    return ValueError(
        f"Matrix is not symmetric (relative asymmetry {asymmetry:.2e} > {rtol:.0e}); "
        "pass symmetric=False to factorize a general matrix."
    )


def _check_symmetric(A, rtol=SYMMETRY_RTOL, seed=0):
    """Two matrix-vector products: ``y.A x == x.A y`` for random ``x, y`` (cheap, O(nnz)).

    SuperLU's path and :func:`is_positive_definite` check this way; PARDISO's path checks the
    entry pairs it gathers anyway (:meth:`_Pattern.upper`), deterministically and cheaper.
    """
    rng = np.random.default_rng(seed)
    x, y = rng.standard_normal((2, A.shape[0]))
    Ax, Ay = A @ x, A @ y
    scale = np.linalg.norm(y) * np.linalg.norm(Ax) + np.linalg.norm(x) * np.linalg.norm(Ay)
    gap = abs(y @ Ax - x @ Ay)
    if gap > rtol * scale:
        raise _asymmetry_error(gap / scale, rtol)


def _pairs(target, upper, lower, size):
    """``(first, second, lone, empty)`` of :class:`_Pattern`: for each of the ``size`` upper
    entries, the position in ``A.data`` of ``A_ij`` (an entry with ``upper``) and of ``A_ji``
    (with ``lower``; a diagonal entry has both); one absent is replaced by the other (those
    entries listed in ``lone``), both absent by 0 (``empty``).  ``target``: upper entry of
    each entry of ``A``."""
    first = np.full(size, -1, dtype=np.intp)
    second = first.copy()
    positions = np.arange(target.size, dtype=np.intp)
    first[target[upper]] = positions[upper]
    second[target[lower]] = positions[lower]
    lone = np.flatnonzero((first < 0) != (second < 0))
    empty = np.flatnonzero((first < 0) & (second < 0))
    first = np.maximum(np.where(first < 0, second, first), 0)
    return first, np.where(second < 0, first, second), lone, empty


class _Pattern:
    """How to gather the upper triangle of ``S ((A + A^T) / 2) S`` from ``A.data``, for one
    canonical CSR pattern: the positions ``first``, ``second`` of ``A_ij``, ``A_ji`` for every
    upper entry ``(i, j)`` of the union of the patterns of ``A`` and ``A^T``, diagonal included.

    PARDISO's symmetric modes read the upper triangle and require the diagonal in the pattern.
    The pattern is the union of those of ``triu(A)`` and ``triu(A^T)``: assembled tangents are
    symmetric only to rounding, and scipy drops entries that come out exactly zero on one side
    and not the other.  Explicit zeros of ``A`` are kept, so that the pattern depends on the
    stored pattern of ``A`` only.  Built once per pattern (a sort of the keys), so that a
    matrix then costs a few O(nnz / 2) passes and ``S A S`` is never formed (:meth:`upper`).
    An entry whose mirror is not stored pairs with itself (``first == second``; listed in
    ``lone``); a diagonal entry ``A`` does not store pairs with entry 0 (listed in ``empty``)
    and is zeroed.
    """

    def __init__(self, A):
        n, nnz = A.shape[0], A.nnz
        self.n, self.indptr, self.indices = n, A.indptr.copy(), A.indices.copy()
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(A.indptr))
        cols = A.indices.astype(np.int64)
        lo, hi = np.minimum(rows, cols), np.maximum(rows, cols)
        diagonal = np.arange(n, dtype=np.int64) * (n + 1)         # every diagonal entry in U
        keys, inverse = np.unique(np.concatenate((lo * n + hi, diagonal)), return_inverse=True)
        self.first, self.second, self.lone, self.empty = _pairs(inverse[:nnz], rows <= cols,
                                                                 rows >= cols, keys.size)
        self.u_indices = (keys % n).astype(np.int32)
        self.u_cols = self.u_indices.astype(np.intp)
        self.u_indptr = np.searchsorted(keys // n, np.arange(n + 1)).astype(np.int32)
        self.counts = np.diff(self.u_indptr)
        self.heads = self.u_indptr[:-1].astype(np.intp)     # U's diagonal heads each row
        self.diagonal_at = self.first[self.heads]
        self.empty_rows = (keys[self.empty] // n).astype(np.intp)

    def fits(self, A):
        """Whether ``A`` has this pattern (sizes and ``indptr`` first: the cheap rejections)."""
        return (A.shape[0] == self.n and A.indices.size == self.indices.size
                and np.array_equal(A.indptr, self.indptr)
                and np.array_equal(A.indices, self.indices))

    def diagonal(self, data):
        """``diag A`` from ``A.data`` (0 where not stored), as ``A.diagonal()`` gives it."""
        d = np.take(data, self.diagonal_at)
        d[self.empty_rows] = 0.0
        return d

    def upper(self, data, scale=None, shift=0.0):
        """``(U, norms)``: ``U`` the upper triangle of ``S ((A + A^T) / 2) S + shift I`` (CSR,
        every diagonal entry stored; ``S = diag(scale)``, or ``I``) from ``data = A.data``;
        ``norms = (|D|^2, |U|^2)``, ``D`` that of ``S ((A - A^T) / 2) S`` (Frobenius norms over
        the upper pattern), for the symmetry check (:func:`_check_pairs`).

        ``U_ij = h_ij A_ij + h_ij A_ji`` with ``h_ij = (s_i / 2) s_j``: bit for bit the
        ``0.5 B_ij + 0.5 B_ji`` of ``B = S A S``, ``B_ij = A_ij (s_i s_j)``, that copying ``A``,
        scaling it and gathering gave (halving is exact), in a few passes over the upper pairs
        instead of the copy, the scaling and the gather over all of ``A``; scratch arrays are
        reused (a fresh 40 MB array costs its page faults).
        """
        u = np.empty(self.first.size)
        half = self._halves(scale, scratch=u)
        u = np.take(data, self.first, out=u, mode="clip")   # (no buffering)
        u *= half
        mirror = np.take(data, self.second)
        mirror *= half
        diff = np.subtract(u, mirror, out=None if scale is None else half)
        u += mirror
        u[self.lone] *= 0.5                 # paired with itself: h A_ij + h A_ij, halved
        diff[self.lone] = u[self.lone]      # (its mirror is 0)
        u[self.empty] = diff[self.empty] = 0.0
        if shift:
            u[self.heads] += shift
        U = sp.csr_matrix((u, self.u_indices, self.u_indptr), shape=(self.n, self.n))
        return U, (float(diff @ diff), float(u @ u))

    def _halves(self, scale, scratch):
        """``h_ij = (s_i / 2) s_j`` on the upper pattern (``1/2`` unscaled): exactly half of
        the ``s_i s_j`` that scaled ``A_ij`` and ``A_ji`` to ``B = S A S``.  ``scratch``: an
        array of that size to use (and overwrite)."""
        if scale is None:
            return 0.5
        half = np.repeat(0.5 * scale, self.counts)
        half *= np.take(scale, self.u_cols, out=scratch, mode="clip")
        return half


def _check_pairs(norms, rtol=SYMMETRY_RTOL):
    """Raise :class:`ValueError` unless ``|B - B^T| <= rtol |B + B^T|`` (``norms`` from
    :meth:`_Pattern.upper`: the squares of half of both, over the upper pattern).

    Deterministic and nearly free, as the pairs ``(B_ij, B_ji)`` are at hand; an assembled
    tangent, symmetric to rounding, is at ~1e-16, a general matrix at O(1).
    """
    dd, uu = norms
    if dd > rtol * rtol * uu:
        with np.errstate(divide="ignore"):
            raise _asymmetry_error(float(np.sqrt(np.divide(dd, uu))), rtol)


_PATTERNS = []          # the most recent patterns, newest last


def _find_pattern(A):
    """The cached :class:`_Pattern` that ``A`` fits (moved to the newest place), or ``None``."""
    for k, pattern in enumerate(_PATTERNS):
        if pattern.fits(A):
            _PATTERNS.append(_PATTERNS.pop(k))
            return pattern
    return None


def _pattern(A):
    """``(A, pattern)``: ``A`` (CSR) made canonical if needed, and its :class:`_Pattern`.

    A match with a cached pattern proves ``A`` canonical, so no sort check is needed then.
    Otherwise ``A`` is sorted and its duplicates summed (copies) -- the gather used to sum
    them too -- and a new pattern is built.  The last three patterns are kept: a Newton path
    factorizes hundreds of matrices of one pattern.
    """
    pattern = _find_pattern(A)
    if pattern is not None:
        return A, pattern
    A = _as_square_csr(A)
    if not A.has_canonical_format:
        A = A.copy()
        A.sum_duplicates()
    pattern = _find_pattern(A)
    if pattern is None:
        pattern = _Pattern(A)
        _PATTERNS.append(pattern)
        del _PATTERNS[:-3]
    return A, pattern


def _equilibration_scale(A, pattern=None):
    """``s = |diag A|^(-1/2)`` (1 where the diagonal is 0) for :func:`equilibrated`; the
    diagonal from ``A``'s :class:`_Pattern` if given (a gather, not ``A.diagonal()``)."""
    d = np.abs(A.diagonal() if pattern is None else pattern.diagonal(A.data))
    d[d == 0.0] = 1.0
    return 1.0 / np.sqrt(d)


def equilibrated(A):
    """``(S A S, s)`` with ``S = diag(s)``, ``s = |diag A|^(-1/2)`` (1 where the diagonal is 0).

    A congruence, so the inertia is unchanged, while the very different scales of the dofs
    (displacements, deflections, Argyris' Hessian dofs at tau >> 1) no longer spoil PARDISO's
    pivoting (unequilibrated, the Argyris tangent at tau = 188 gave 18 perturbed pivots and a
    residual of 3e-3).  ``A`` sparse square; the result is CSR on ``A``'s pattern, its own
    arrays, ``B_ij = A_ij (s_i s_j)``.  :func:`factorize` and
    :meth:`SparseSolver.factorize_equilibrated` never form it: they scale while gathering.
    """
    A = sp.csr_matrix(A)
    s = _equilibration_scale(A, _find_pattern(A))
    factor = np.repeat(s, np.diff(A.indptr))
    factor *= np.take(s, A.indices)
    B = sp.csr_matrix((A.data * factor, A.indices.copy(), A.indptr.copy()), shape=A.shape)
    return B, s


def _full_csr(A):
    """``A`` with every diagonal entry stored (PARDISO needs no empty rows)."""
    n = A.shape[0]
    coo = A.tocoo()
    row = np.concatenate((coo.row, np.arange(n)))
    col = np.concatenate((coo.col, np.arange(n)))
    data = np.concatenate((coo.data, np.zeros(n)))
    M = sp.csr_matrix((data, (row, col)), shape=(n, n))
    M.sum_duplicates()
    return M


def _rhs(b, n):
    b = np.asarray(b)
    if b.ndim not in (1, 2) or b.shape[0] != n:
        raise ValueError(
            f"Right-hand side must have shape ({n},) or ({n}, k) for this {n}x{n} matrix, "
            f"got {b.shape}."
        )
    if not np.issubdtype(b.dtype, np.floating) and not np.issubdtype(b.dtype, np.integer):
        raise TypeError(f"Right-hand side must be real, got dtype {b.dtype}.")
    return b.astype(np.float64, copy=False)


# --------------------------------------------------------------------------- factors


class Factor:
    """A factorized sparse matrix, ready to solve.

    Created by :func:`factorize` or :meth:`SparseSolver.factorize`, not directly.

    Attributes
    ----------
    shape : tuple of int
        ``(n, n)``.
    backend : str
        ``"pardiso"`` or ``"superlu"``.
    symmetric : bool
        Whether the matrix was factorized as symmetric.
    inertia : tuple of int or None
        ``(n_pos, n_neg, n_zero)``, the number of positive, negative and zero eigenvalues
        (``n_zero`` is 0: singular matrices raise), or ``None`` when the backend cannot tell
        (non-symmetric matrix, or SuperLU took an off-diagonal pivot).
    info : dict
        Statistics: ``nnz_matrix`` and ``nnz_factors`` (as the backend stores them: upper
        triangle and ``L`` for PARDISO, ``A`` and ``L + U`` for SuperLU), ``prepare_s``,
        ``analysis_s`` (``None`` for SuperLU), ``factorization_s``, ``analysis_reused``; PARDISO
        also ``perturbed_pivots`` and ``memory_mb`` (its peak, from ``iparm(15..17)``).

    """

    backend = None

    def __init__(self, shape, symmetric, inertia, info):
        self.shape = shape
        self.symmetric = symmetric
        self.inertia = inertia
        self.info = info

    def solve(self, b):
        """Solve ``A x = b``.

        Parameters
        ----------
        b : array_like, shape (n,) or (n, k)
            Right-hand side(s).

        Returns
        -------
        numpy.ndarray, shape (n,) or (n, k)
            The solution, same shape as ``b``.

        """
        if self.freed:
            raise FactorizationError(
                f"This {self.backend} factor was freed; factorize the matrix again."
            )
        b = _rhs(b, self.shape[0])
        if b.size == 0:
            return np.zeros(b.shape)
        return self._solve(b)

    @property
    def freed(self):
        """bool: whether :meth:`free` released the factor."""
        return False

    def free(self):
        """Release the factor's memory now rather than at garbage collection."""

    def __repr__(self):
        n = self.shape[0]
        state = "freed" if self.freed else f"inertia={self.inertia}"
        return f"<{type(self).__name__} {n}x{n} backend={self.backend!r} {state}>"


class SuperLUFactor(Factor):
    """Factor computed by :func:`scipy.sparse.linalg.splu`.

    Symmetric matrices: scaled symmetric mode (:func:`_superlu_symmetric`).  Every factor is
    checked by one solve with a random right-hand side: if the small pivot threshold of the
    symmetric mode let the factor grow unstable (backward error above :data:`BACKWARD_ERROR`),
    the matrix is refactorized with COLAMD and partial pivoting (``info["pivoting"] ==
    "partial"``, no inertia).  A tiny pivot triggers the singularity test of
    :func:`_raise_if_singular`.

    """

    backend = "superlu"

    def __init__(self, A, symmetric):
        n = A.shape[0]
        pivoting = "symmetric" if symmetric else "partial"
        self._lu, self._scale = _superlu(A, pivoting)
        if symmetric and _backward_error(self._solve, A) > BACKWARD_ERROR:
            pivoting = "partial"
            self._lu, self._scale = _superlu(A, pivoting)
        pivots = np.abs(self._lu.U.diagonal())
        if pivots.min() <= SMALL_PIVOT * (1.0 if pivoting == "symmetric" else abs(A).max()):
            _raise_if_singular(self._solve, A, "SuperLU", "a tiny pivot")
        lu = self._lu
        inertia = None
        if pivoting == "symmetric" and np.array_equal(lu.perm_r, lu.perm_c):
            d = lu.U.diagonal()
            inertia = (int(np.sum(d > 0)), int(np.sum(d < 0)), 0)
        info = {
            "nnz_factors": int(lu.L.nnz + lu.U.nnz - n),
            "nnz_matrix": int(A.nnz),
            "pivoting": pivoting,
            "off_diagonal_pivots": int(np.sum(lu.perm_r != lu.perm_c)) if symmetric else None,
        }
        super().__init__((n, n), symmetric, inertia, info)

    @property
    def freed(self):
        return self._lu is None

    def free(self):
        self._lu = None

    def _solve(self, b):
        if self._scale is None:
            return self._lu.solve(b)
        s = self._scale if b.ndim == 1 else self._scale[:, None]
        return s * self._lu.solve(s * b)


def _superlu_symmetric(A, diag_pivot_thresh):
    """SuperLU in symmetric mode on the diagonally scaled ``S A S``, ``S = |diag A|^(-1/2)``.

    The scaling makes the pivot threshold independent of the units of the dofs (bending dofs
    carry ``tau^-2``, membrane dofs ``1``); it is a congruence, so the inertia is unchanged.

    Returns
    -------
    lu : scipy.sparse.linalg.SuperLU
        Factor of ``S A S``.
    scale : numpy.ndarray, shape (n,)
        The diagonal of ``S`` (1 where ``A`` has a zero diagonal entry).

    """
    d = np.abs(A.diagonal())
    scale = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    S = sp.diags(scale)
    lu = spla.splu(
        (S @ A @ S).tocsc(),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=diag_pivot_thresh,
        options={"SymmetricMode": True},
    )
    return lu, scale


def _superlu(A, pivoting):
    """``(lu, scale)`` by :func:`_superlu_symmetric` or by COLAMD with partial pivoting."""
    n = A.shape[0]
    try:
        if pivoting == "symmetric":
            return _superlu_symmetric(A, SUPERLU_DIAG_PIVOT_THRESH)
        return spla.splu(A.tocsc(), permc_spec="COLAMD"), None
    except RuntimeError as error:
        if "singular" in str(error).lower():
            msg = f"SuperLU: the {n}x{n} matrix is singular ({error})."
            raise SingularMatrixError(msg) from error
        raise FactorizationError(f"SuperLU failed on the {n}x{n} matrix: {error}") from error


def _test_residual(solve, A):
    """Relative residual ``|A x - b| / |b|`` of ``x = solve(b)`` for a random ``b`` (or inf)."""
    b = np.random.default_rng(0).standard_normal(A.shape[0])
    with np.errstate(all="ignore"):
        residual = np.linalg.norm(A @ solve(b) - b) / np.linalg.norm(b)
    return residual if np.isfinite(residual) else np.inf


def _backward_error(solve, A):
    """Normwise backward error ``|A x - b| / (|A| |x| + |b|)`` (max norms), random ``b``."""
    b = np.random.default_rng(1).standard_normal(A.shape[0])
    with np.errstate(all="ignore"):
        x = solve(b)
        norm_a = abs(A).sum(axis=1).max()
        error = np.abs(A @ x - b).max() / (norm_a * np.abs(x).max() + np.abs(b).max())
    return error if np.isfinite(error) else np.inf


BACKWARD_ERROR = 1e-10
"""Largest backward error accepted from SuperLU's symmetric mode before refactorizing with partial
pivoting (a stable factorization gives about 1e-16)."""


SMALL_PIVOT = 1e-8
"""Pivots below ``SMALL_PIVOT * max|A|`` (PARDISO perturbs such pivots to this size; for SuperLU's
symmetric mode, below ``SMALL_PIVOT`` on the scaled matrix of unit diagonal) trigger the
singularity test of :func:`_raise_if_singular`."""

SINGULAR_RESIDUAL = 1e-6
"""A factor whose solution of ``A x = b`` (random ``b``) leaves a relative residual above this is
taken as the factor of a singular matrix."""

SINGLE_SINGULAR_RESIDUAL = 1e-2
"""The same for a single-precision PARDISO factor (``precision="single"``), whose solves leave
~1e-4 on the equilibrated tangent of the default cap."""


def _raise_if_singular(solve, A, backend, reason, threshold=SINGULAR_RESIDUAL):
    """Raise :class:`SingularMatrixError` if ``solve`` cannot reproduce a random right-hand side.

    A tiny or perturbed pivot does not by itself mean that ``A`` is singular (PARDISO perturbs
    pivots of nonsingular saddle-point matrices too, and recovers by iterative refinement); a
    singular ``A`` shows as a solution whose residual cannot be reduced.  ``threshold``:
    :data:`SINGULAR_RESIDUAL`, or :data:`SINGLE_SINGULAR_RESIDUAL` for a single-precision
    factor.

    """
    n = A.shape[0]
    residual = _test_residual(solve, A)
    if not residual <= threshold:
        raise SingularMatrixError(
            f"{backend}: the {n}x{n} matrix is singular to working precision ({reason}; the "
            f"relative residual of a test solve is {residual:.1e} > {threshold:.0e}). "
            "Check the boundary conditions (a rigid-body or otherwise unconstrained mode)."
        )


SUPERLU_DIAG_PIVOT_THRESH = 1e-4
"""SuperLU symmetric mode: a diagonal pivot of the scaled matrix is kept when it is at least this
fraction of the largest entry of its column; otherwise SuperLU pivots off the diagonal, which
costs fill and the inertia (on the FvK tangent 1e-4 takes no off-diagonal pivot; the measurement
is in ``docs/history/solve.md``).  Stability is checked after the fact (:data:`BACKWARD_ERROR`)."""


# --------------------------------------------------------------------------- PARDISO

_PARDISO_ERRORS = {
    -1: "input inconsistent",
    -2: "not enough memory",
    -3: "reordering problem",
    -4: "zero pivot, numerical factorization or iterative refinement problem",
    -5: "unclassified (internal) error",
    -6: "reordering failed",
    -7: "diagonal matrix is singular",
    -8: "32-bit integer overflow problem (matrix too large for the 32-bit interface)",
    -9: "not enough memory for out-of-core solver",
    -10: "error opening out-of-core files",
    -11: "read/write error with out-of-core files",
}

# Intel's 1-based iparm numbers, as in the MKL reference; stored 0-based in the array.
_IPARM = {
    1: 1,  # use the values below, not PARDISO's defaults
    2: 2,  # fill-in reducing ordering: METIS nested dissection
    4: 0,  # no iterative (CGS) solver
    5: 0,  # no user permutation
    6: 0,  # solution written to x, b untouched
    8: 0,  # iterative refinement: automatic (two steps when pivots were perturbed)
    12: 0,  # solve A x = b, not the transpose
    18: -1,  # report nonzeros in the factors
    19: 0,  # no Mflop count
    21: 1,  # Bunch-Kaufman 1x1 and 2x2 pivoting (symmetric indefinite)
    24: 0,  # classic factorization algorithm (reports the inertia)
    25: 0,  # sequential forward / backward solve
    27: 0,  # no matrix checker
    28: 0,  # double precision
    35: 0,  # one-based indices
    60: 0,  # in-core
}
# PARDISO's own defaults per matrix type: pivot perturbation 10^-iparm(10) * ||A||, scaling
# iparm(11) and maximum weighted matching iparm(13)
_IPARM_SYMMETRIC = {10: 8, 11: 0, 13: 0}
_IPARM_GENERAL = {10: 13, 11: 1, 13: 1}


def _pardiso_call(self, phase, maxfct, mnum, n, data, ia, ja, b, x):
    """Call ``pardiso`` with every argument given; return PARDISO's error code."""
    c_int = ctypes.c_int32
    int_p = ctypes.POINTER(c_int)
    dbl_p = ctypes.POINTER(ctypes.c_float if data.dtype == np.float32 else ctypes.c_double)
    error = c_int(0)
    nrhs = 1 if b.ndim == 1 else b.shape[1]
    self._mkl_pardiso(
        self.pt.ctypes.data_as(ctypes.POINTER(self._pt_type[0])),
        ctypes.byref(c_int(maxfct)),
        ctypes.byref(c_int(mnum)),
        ctypes.byref(c_int(self.mtype)),
        ctypes.byref(c_int(phase)),
        ctypes.byref(c_int(n)),
        data.ctypes.data_as(dbl_p),
        ia.ctypes.data_as(int_p),
        ja.ctypes.data_as(int_p),
        self.perm.ctypes.data_as(int_p),
        ctypes.byref(c_int(nrhs)),
        self.iparm.ctypes.data_as(int_p),
        ctypes.byref(c_int(int(self.msglvl))),
        b.ctypes.data_as(dbl_p),
        x.ctypes.data_as(dbl_p),
        ctypes.byref(error),
    )
    return error.value


def _root(array):
    """The array that owns ``array``'s memory (scipy's constructor stores views)."""
    return array if array.base is None else array.base


def _pattern_keys(indptr, indices):
    """``row * n + column`` of the entries of an n x n CSR pattern (sorted indices): ascending."""
    n = indptr.size - 1
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    return rows * n + indices


def _pattern_union(U, handle):
    """``U`` with explicit zeros added where ``handle``'s pattern has entries ``U`` lacks."""
    old = sp.csr_matrix(
        (np.zeros(handle.indices.size), handle.indices, handle.indptr), shape=U.shape
    ).tocoo()
    new = U.tocoo()
    M = sp.csr_matrix(
        (np.concatenate((new.data, old.data)),
         (np.concatenate((new.row, old.row)), np.concatenate((new.col, old.col)))),
        shape=U.shape,
    )
    M.sum_duplicates()
    return M


class _PardisoHandle:
    """One PARDISO handle: a symbolic analysis plus up to ``maxfct`` numerical factors.

    PARDISO keeps several numerical factorizations of matrices that share a sparsity pattern
    in one handle (``maxfct``, indexed by ``mnum``); the analysis is done once per handle.

    """

    _cls = None
    _error = None

    @classmethod
    def _solver_class(cls):
        """Subclass of ``pypardiso.PyPardisoSolver`` whose calls pass ``maxfct`` and ``mnum``.

        pypardiso's own ``_call_pardiso`` hard-codes ``maxfct = mnum = 1`` and copies the index
        arrays on every call; everything else (loading ``mkl_rt``, ``pt``, ``iparm``) is reused.

        """
        if cls._cls is None:
            if cls._error is not None:
                raise cls._error
            try:
                from pypardiso.pardiso_wrapper import PyPardisoSolver

                prototype = PyPardisoSolver()  # finds and loads mkl_rt, or raises ImportError
            except (ImportError, OSError) as error:
                cls._error = error  # remembered: find_library is slow, do not retry it
                raise

            def __init__(self, mtype):
                # PyPardisoSolver.__init__ runs ctypes.util.find_library (a subprocess) every
                # time; load MKL once and give each handle its own pt, iparm and perm.
                self.libmkl = prototype.libmkl
                self._mkl_pardiso = prototype._mkl_pardiso
                self._pt_type = prototype._pt_type
                self.pt = np.zeros(64, dtype=self._pt_type[1])
                self.iparm = np.zeros(64, dtype=np.int32)
                self.perm = np.zeros(0, dtype=np.int32)
                self.mtype = mtype
                self.phase = 13
                self.msglvl = 0
                self.factorized_A = sp.csr_matrix((0, 0))
                self.size_limit_storage = prototype.size_limit_storage
                self._solve_transposed = False

            cls._cls = type(
                "_PyPardisoSolver",
                (PyPardisoSolver,),
                {"__init__": __init__, "call": _pardiso_call},
            )
        return cls._cls

    def __init__(self, U, symmetric, maxfct, single=False):
        self.solver = self._solver_class()(mtype=-2 if symmetric else 11)
        iparm = {**_IPARM, **(_IPARM_SYMMETRIC if symmetric else _IPARM_GENERAL)}
        for i, value in iparm.items():
            self.solver.iparm[i - 1] = value
        self.single = bool(single)
        self.dtype = np.float32 if single else np.float64
        if single:
            self.solver.iparm[27] = 1          # iparm(28): single-precision factor and solves
        self.symmetric = symmetric
        self.maxfct = maxfct
        self.n = U.shape[0]
        self.indptr = U.indptr.copy()
        self.indices = U.indices.copy()
        self._keys = None  # sorted row * n + column of the pattern, built when first needed
        self._source = (_root(U.indptr), _root(U.indices))      # for embed: same arrays?
        self._ia = (U.indptr + 1).astype(np.int32)
        self._ja = (U.indices + 1).astype(np.int32)
        self.free_slots = list(range(maxfct, 0, -1))
        self.analysed = True  # from here on, __del__ releases PARDISO's memory
        self._call(11, 1, U.data.astype(self.dtype), np.zeros((self.n, 1), self.dtype),
                   "analysis")
        iparm = self.solver.iparm
        self.info = {
            "peak_memory_analysis_kb": int(iparm[14]),
            "permanent_memory_kb": int(iparm[15]),
            "nnz_factors": int(iparm[17]),  # known after the analysis (iparm(18) < 0 on input)
        }

    def embed(self, U):
        """Values of ``U`` on the analysed pattern, or ``None`` if ``U`` does not fit in it.

        scipy drops entries that come out exactly zero from sums and products, so the pattern of
        an assembled tangent can shrink with the state (e.g. no ``U``-``W`` coupling at ``W = 0``);
        any sub-pattern of the analysed one reuses the analysis, its missing entries zero.

        """
        if U.shape[0] != self.n:
            return None
        if _root(U.indptr) is self._source[0] and _root(U.indices) is self._source[1]:
            return U.data         # views of a _Pattern's own arrays: nobody writes to them
        if np.array_equal(U.indptr, self.indptr) and np.array_equal(U.indices, self.indices):
            return U.data
        if U.nnz > self.indices.size:
            return None
        keys = _pattern_keys(U.indptr, U.indices)
        if self._keys is None:
            self._keys = _pattern_keys(self.indptr, self.indices)
        where = np.minimum(np.searchsorted(self._keys, keys), self._keys.size - 1)
        if not np.array_equal(self._keys[where], keys):
            return None
        data = np.zeros(self.indices.size)
        data[where] = U.data
        return data

    def _call(self, phase, mnum, data, b, what, x=None):
        if x is None:
            x = np.zeros_like(b)
        error = self.solver.call(
            phase, self.maxfct, mnum, self.n, data, self._ia, self._ja, b, x
        )
        if error:
            msg = (
                f"PARDISO {what} (phase {phase}) failed on the {self.n}x{self.n} matrix "
                f"with error {error}: {_PARDISO_ERRORS.get(error, 'unknown error')}."
            )
            if error in (-4, -7):
                raise SingularMatrixError(msg + " The matrix is singular.")
            raise FactorizationError(msg)
        return x

    def release(self, mnum):
        """Free the numerical factor ``mnum`` (phase 0) and hand its slot back."""
        if not self.analysed:
            return
        empty = np.zeros(0)
        self.solver.call(0, self.maxfct, mnum, self.n, empty, self._ia, self._ja, empty, empty)
        self.free_slots.append(mnum)

    def __del__(self):
        # phase -1: release everything, analysis included
        if getattr(self, "analysed", False):
            try:
                empty = np.zeros(0)
                self.solver.call(
                    -1, self.maxfct, 1, self.n, empty, self._ia, self._ja, empty, empty
                )
            except Exception:  # interpreter shutdown
                pass
            self.analysed = False


class PardisoFactor(Factor):
    """Factor held in one slot of a PARDISO handle."""

    backend = "pardiso"

    def __init__(self, handle, data):
        if not handle.free_slots:
            raise RuntimeError("no free PARDISO slot")  # SparseSolver opens a new handle first
        mnum = handle.free_slots.pop()
        data = data.astype(handle.dtype, copy=False)
        try:
            handle._call(22, mnum, data, np.zeros((handle.n, 1), handle.dtype), "factorization")
        except Exception:
            handle.release(mnum)
            raise
        self._handle, self._mnum, self._data = handle, mnum, data
        iparm = handle.solver.iparm
        n = handle.n
        info = dict(handle.info)
        info.update(
            {
                "nnz_matrix": int(data.size),
                "factorization_memory_kb": int(iparm[16]),
                "memory_mb": max(int(iparm[14]), int(iparm[15]) + int(iparm[16])) / 1024,
                "perturbed_pivots": int(iparm[13]),
            }
        )
        inertia = None
        if handle.symmetric:
            n_pos, n_neg = int(iparm[21]), int(iparm[22])
            inertia = (n_pos, n_neg, n - n_pos - n_neg)
        super().__init__((n, n), handle.symmetric, inertia, info)
        self._finalizer = weakref.finalize(self, handle.release, mnum)
        if info["perturbed_pivots"]:
            k = info["perturbed_pivots"]
            try:
                _raise_if_singular(self._solve, self._matrix(), "PARDISO", f"{k} perturbed pivots",
                                   SINGLE_SINGULAR_RESIDUAL if handle.single
                                   else SINGULAR_RESIDUAL)
            except SingularMatrixError:
                self.free()
                raise

    def _matrix(self):
        h = self._handle
        U = sp.csr_matrix((self._data.astype(np.float64), h.indices, h.indptr), shape=self.shape)
        if not self.symmetric:
            return U
        return U + sp.triu(U, k=1).T

    @property
    def freed(self):
        return not self._finalizer.alive

    def free(self):
        self._finalizer()

    def _solve(self, b):
        h = self._handle
        b = np.asfortranarray(b, dtype=h.dtype)
        x = h._call(33, self._mnum, self._data, b, "solve")
        return np.ascontiguousarray(x, dtype=np.float64)


# --------------------------------------------------------------------------- public API


class SparseSolver:
    """Factorizes a sequence of sparse matrices, reusing the symbolic analysis.

    With PARDISO, the first :meth:`factorize` analyses the sparsity pattern (METIS ordering,
    symbolic factorization); later calls whose pattern is the same, or a part of it, only
    refactorize numerically.  A matrix that does not fit starts a new analysis, of the union of
    both patterns.  Up to ``max_factors`` factors of one analysis may be alive at once (the
    Newton loop ``F = solver.factorize(K)`` holds two during the call); one more starts a new
    analysis, so that earlier factors stay valid.  SuperLU has no separate analysis and
    factorizes from scratch every time.  :meth:`factorize_equilibrated` factorizes the
    equilibrated ``S A S + shift I`` (:func:`equilibrated`; Newton's shifted tangent) without
    forming it: PARDISO's symmetric path scales the entries as it gathers the upper triangle.

    Parameters
    ----------
    backend : str, optional
        ``"auto"`` (default), ``"pardiso"`` or ``"superlu"``; ``FEMSHELL_SOLVER`` overrides it.
    symmetric : bool, optional
        Treat matrices as symmetric (default ``True``): only the upper triangle is used by
        PARDISO, and the inertia is reported.
    max_factors : int, optional
        PARDISO factors kept per analysis (``maxfct``), default 2.
    check_symmetry : bool, optional
        Check ``symmetric=True`` matrices (default ``True``; costs far less than the
        factorization) and raise :class:`ValueError` if the relative asymmetry exceeds
        :data:`SYMMETRY_RTOL` (``1e-10``): PARDISO compares ``|B - B^T|`` with ``|B + B^T|``
        (Frobenius norms of the upper pairs it gathers), SuperLU ``y.B x`` with ``x.B y`` for
        random ``x, y``.
    precision : str, optional
        ``"double"`` (default) or ``"single"`` (PARDISO only: ``iparm(28)``; SuperLU ignores
        it).

    Attributes
    ----------
    backend : str
        The backend in use, ``"pardiso"`` or ``"superlu"``.
    analyses : int
        Number of symbolic analyses made so far (PARDISO; 0 for SuperLU).

    Examples
    --------
    >>> solver = SparseSolver()                          # doctest: +SKIP
    >>> for K, r in newton_steps:                        # doctest: +SKIP
    ...     dx = solver.factorize(K).solve(-r)

    """

    def __init__(self, backend="auto", symmetric=True, max_factors=2, check_symmetry=True,
                 precision="double"):
        self.backend = resolve_backend(backend)
        if precision not in ("double", "single"):
            raise ValueError(f"precision must be 'double' or 'single', got {precision!r}.")
        self.precision = precision
        if int(max_factors) < 1:
            raise ValueError(f"max_factors must be at least 1, got {max_factors!r}.")
        self.symmetric = bool(symmetric)
        self.max_factors = int(max_factors)
        self.check_symmetry = check_symmetry
        self._handle = None
        self.analyses = 0  # number of symbolic analyses made, for tests and logs

    def factorize(self, A):
        """Factorize ``A``.

        Parameters
        ----------
        A : scipy.sparse matrix, shape (n, n)
            Real square matrix; symmetric unless the solver was created with
            ``symmetric=False``.

        Returns
        -------
        Factor
            Solve with ``Factor.solve(b)``; ``Factor.inertia`` is ``(n_pos, n_neg, n_zero)`` or
            ``None``.

        Raises
        ------
        SingularMatrixError
            The matrix is singular.
        FactorizationError
            The backend failed for another reason.

        """
        return self._factorize(A)[0]

    def factorize_equilibrated(self, A, shift=0.0):
        """Factorize ``S A S + shift I``, ``S = diag(s)``, ``s = |diag A|^(-1/2)`` (1 where the
        diagonal is 0; see :func:`equilibrated`) without forming ``S A S``.

        Returns ``(factor, s)``: ``factor`` of ``S A S + shift I`` (so ``x = s * factor.solve(s
        * b)`` solves ``(A + shift S^-2) x = b``), with its inertia.  Bit for bit the factor of
        ``equilibrated(A)`` with ``shift`` added to its diagonal, for about a third of the
        preparation (``benchmarks/bench_factor_overhead.py``): PARDISO's symmetric path scales
        the pairs as it gathers them.
        """
        return self._factorize(A, True, shift)

    def _factorize(self, A, equilibrate=False, shift=0.0):
        """``(factor, s)`` of ``S A S + shift I`` (``S = I``, ``s = None`` unless
        ``equilibrate``); the work of :meth:`factorize` and :meth:`factorize_equilibrated`."""
        start = time.perf_counter()
        A = _as_square_csr(A, sort=False)
        _COUNT[0] += 1
        if A.shape[0] == 0:
            raise ValueError("Cannot factorize an empty (0x0) matrix.")
        if self.backend == "superlu" or not self.symmetric:
            A, s = _equilibrated_shifted(A, shift) if equilibrate else (A, None)
            return self._factorize_plain(_as_square_csr(A), start), s
        A, pattern = _pattern(A)
        s = _equilibration_scale(A, pattern) if equilibrate else None
        U, norms = pattern.upper(A.data, s, shift)
        if self.check_symmetry:
            _check_pairs(norms)
        return self._pardiso_factor(U, start), s

    def _factorize_plain(self, A, start):
        """SuperLU, or PARDISO's general mode: ``A`` (sorted CSR) as it is."""
        if self.symmetric and self.check_symmetry:
            _check_symmetric(A)
        if self.backend != "superlu":
            return self._pardiso_factor(_full_csr(A), start)
        prepared = time.perf_counter()
        F = SuperLUFactor(A, self.symmetric)
        F.info.update(
            analysis_reused=False,
            prepare_s=prepared - start,
            analysis_s=None,
            factorization_s=time.perf_counter() - prepared,
        )
        return F

    def _pardiso_factor(self, U, start):
        """PARDISO's factor of ``U`` (the upper triangle, or the whole general matrix),
        reusing the analysis when ``U`` fits its pattern."""
        prepared = time.perf_counter()
        h = self._handle
        data = h.embed(U) if h is not None and h.free_slots else None
        reused = data is not None
        if not reused:
            if h is not None and h.n == U.shape[0]:
                U = _pattern_union(U, h)  # so that matrices of either pattern fit from now on
            h = self._handle = _PardisoHandle(U, self.symmetric, self.max_factors,
                                              single=self.precision == "single")
            data = U.data
            self.analyses += 1
        analysed = time.perf_counter()
        F = PardisoFactor(h, data)
        F.info.update(
            analysis_reused=reused,
            prepare_s=prepared - start,
            analysis_s=analysed - prepared,
            factorization_s=time.perf_counter() - analysed,
        )
        return F


def _equilibrated_shifted(A, shift):
    """``(S A S + shift I, s)`` formed (:func:`equilibrated`; the diagonal set as Newton's
    shifted step used to set it), for the paths that do not scale while gathering."""
    B, s = equilibrated(A)
    if shift:
        B.setdiag(B.diagonal() + shift)
    return B, s


_SHARED = {}
_COUNT = [0]


def factorization_count() -> int:
    """Numerical factorizations made by every :class:`SparseSolver` of the process so far (a
    run's steps record the difference: the unit of cost of a Newton path on one mesh)."""
    return _COUNT[0]


def shared_solver(backend="auto", symmetric=True, n=0):
    """The process's :class:`SparseSolver` for ``n x n`` matrices: one symbolic analysis shared
    by every factorization of that size (the constrained tangent's pattern does not change on a
    mesh), instead of one per call.

    Why: the analysis (ordering, symbolic factorization) costs more than a numerical
    factorization on the shell's tangents.  The two most recent sizes are kept (their handles
    hold PARDISO's analysis memory).
    """
    key = (resolve_backend(backend), bool(symmetric), int(n))
    solver = _SHARED.pop(key, None)
    if solver is None:
        solver = SparseSolver(key[0], symmetric=symmetric, max_factors=2)
    _SHARED[key] = solver                      # most recent last
    while len(_SHARED) > 2:
        _SHARED.pop(next(iter(_SHARED)))
    return solver


def factorize(A, symmetric=True, backend="auto", equilibrate=True):
    """Factorize a sparse matrix once (see :class:`SparseSolver` to reuse the analysis).

    Parameters
    ----------
    A : scipy.sparse matrix, shape (n, n)
        Real square matrix, symmetric when ``symmetric=True``.
    symmetric : bool, optional
        Default ``True``: symmetric (indefinite) factorization, inertia reported.
    backend : str, optional
        ``"auto"`` (default), ``"pardiso"`` or ``"superlu"``; ``FEMSHELL_SOLVER`` overrides it.
    equilibrate : bool, optional
        Default ``True`` (symmetric only): factorize ``S A S`` with ``S = diag|A_ii|^(-1/2)``
        and solve through it (:class:`EquilibratedFactor`); the inertia is that of ``A``.

    Returns
    -------
    Factor
        ``F.solve(b)`` for ``b`` of shape (n,) or (n, k); ``F.inertia``.

    Raises
    ------
    SingularMatrixError
        The matrix is singular (to working precision).
    FactorizationError
        The backend failed for another reason.
    BackendUnavailableError
        ``backend`` names a backend that is not installed.
    ValueError
        Unknown backend, non-square or (with ``symmetric=True``) non-symmetric matrix.

    """
    shape = getattr(A, "shape", ())
    solver = shared_solver(backend, symmetric, shape[0] if len(shape) == 2 else 0)
    if not (symmetric and equilibrate and sp.issparse(A) and A.ndim == 2
            and A.shape[0] == A.shape[1]):
        return solver.factorize(A)   # (and the solver's own checks of bad input)
    # symmetric diagonal equilibration (a congruence: same inertia; see equilibrated),
    # scaled while gathering the upper triangle rather than formed
    return EquilibratedFactor(*solver.factorize_equilibrated(A))


class EquilibratedFactor:
    """A factor of ``S A S`` that solves with ``A``: ``x = S (S A S)^{-1} S b``; same inertia."""

    def __init__(self, factor, scale):
        self.factor = factor
        self.scale = scale
        self.inertia = factor.inertia
        self.info = factor.info

    def solve(self, b):
        b = _rhs(b, self.scale.size)   # the same clear error for a wrong shape
        s = self.scale if b.ndim == 1 else self.scale[:, None]
        return s * self.factor.solve(s * b)

    def __getattr__(self, name):  # backend, shape, symmetric, freed, free, ...
        return getattr(self.factor, name)


def is_positive_definite(A, backend="auto", solver=None):
    """Whether the symmetric matrix ``A`` is positive definite (to working precision).

    With PARDISO the answer is the inertia of its ``L D L^T`` factorization: ``n_pos == n`` and
    no perturbed pivot.  With SuperLU it is a Cholesky-type test: ``L D L^T`` in SuperLU's
    symmetric mode with diagonal pivots only (``diag_pivot_thresh=0``, symmetric minimum-degree
    ordering), positive definite exactly when every pivot is positive.  A singular matrix gives
    ``False``.

    Parameters
    ----------
    A : scipy.sparse matrix, shape (n, n)
        Real symmetric matrix.
    backend : str, optional
        ``"auto"`` (default), ``"pardiso"`` or ``"superlu"``; ``FEMSHELL_SOLVER`` overrides it.
    solver : SparseSolver, optional
        Factorize with this solver instead (its backend wins over ``backend``), so that a
        PARDISO analysis of the same pattern is reused.

    Returns
    -------
    bool

    """
    A = _as_square_csr(A)
    _check_symmetric(A)
    n = A.shape[0]
    if solver is None and resolve_backend(backend) == "pardiso":
        solver = SparseSolver("pardiso", check_symmetry=False)
    if solver is not None and solver.backend == "pardiso":
        if not solver.symmetric:
            raise ValueError("is_positive_definite needs a SparseSolver with symmetric=True.")
        try:
            F = solver.factorize(A)
        except SingularMatrixError:
            return False
        positive = F.inertia[0] == n and F.info["perturbed_pivots"] == 0
        F.free()
        return positive
    try:
        lu, scale = _superlu_symmetric(A, 0.0)
    except RuntimeError:  # exactly zero pivot
        return False
    d = lu.U.diagonal()
    if not np.array_equal(lu.perm_r, lu.perm_c) or np.any(d <= 0):
        return False
    if d.min() <= SMALL_PIVOT:
        try:
            _raise_if_singular(lambda b: scale * lu.solve(scale * b), A, "SuperLU", "tiny pivot")
        except SingularMatrixError:
            return False
    return True
