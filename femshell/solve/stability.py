r"""Stability of an equilibrium: inertia and lowest eigenpairs of the constrained tangent.

An equilibrium ``y`` of the constrained energy is a (strict) local minimum when the reduced tangent
``K_y = Zᵀ K Z`` is positive definite.  Wrinkling modes come in degenerate ``cos mθ / sin mθ``
pairs, so the sign of a determinant misses them; femshell counts negative eigenvalues instead:

- the **inertia** of an ``L D Lᵀ`` factorization (Sylvester's law), where the backend gives it
  (PARDISO, or SuperLU with diagonal pivots: :mod:`femshell.solve.linalg`);
- the **lowest eigenpairs** by shift-invert Lanczos (:func:`scipy.sparse.linalg.eigsh`) in the
  Jacobi metric ``D = diag |K_ii|``: ``K φ = λ D φ``.  ``D`` is symmetric positive definite, so the
  signs of ``λ`` are those of ``K``'s eigenvalues (Sylvester again), while the scaling makes the
  eigenvalues comparable across the very different dof types (displacements, deflections, slopes);
- the **eigenpair nearest zero** by inverse iteration with a factorization already made (the
  inertia's), with a residual bound on its error (:func:`nearest_eigenpair`): a few solves.  It
  decides whether a wrinkled state's single negative eigenvalue is the pattern's neutral rotation,
  and takes that rotation out of Newton steps and predictors (:func:`without_neutral_mode`).

The wave number of a mode is read from the azimuthal Fourier spectrum of its deflection on rings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from femshell.solve.linalg import factorize

__all__ = ["StabilityReport", "negative_eigenvalue_count", "lowest_eigenpairs",
           "nearest_eigenpair", "without_neutral_mode", "azimuthal_spectrum",
           "dominant_wave_number", "check_stability"]


@dataclass
class StabilityReport:
    """Outcome of :func:`check_stability`.

    Attributes
    ----------
    stable : bool
        No negative eigenvalue of the reduced tangent.
    negative : int or None
        Count of negative eigenvalues (inertia), ``None`` when only eigenvalues were computed.
    eigenvalues : ndarray, shape (k,)
        Lowest eigenvalues in the Jacobi metric (ascending).
    modes : ndarray, shape (n_dofs, k)
        The corresponding modes as global vectors (constrained dofs zero).
    wave_numbers : ndarray of int, shape (k,)
        Dominant azimuthal wave number of each mode's deflection.
    """

    stable: bool
    negative: int | None
    eigenvalues: np.ndarray
    modes: np.ndarray
    wave_numbers: np.ndarray

    @property
    def lowest(self) -> float:
        return float(self.eigenvalues[0]) if self.eigenvalues.size else float("nan")

    @property
    def critical_wave_number(self) -> int:
        return int(self.wave_numbers[0]) if self.wave_numbers.size else -1


def _jacobi_diagonal(K):
    """``diag D = |K_ii|`` of the Jacobi metric (1 where ``K_ii = 0``), shape (m,)."""
    d = np.abs(K.diagonal())
    d[d == 0] = 1.0
    return d


def negative_eigenvalue_count(K) -> int | None:
    """Number of negative eigenvalues of the symmetric sparse ``K`` from its factorization's
    inertia, or ``None`` when the backend cannot tell."""
    inertia = factorize(sp.csr_matrix(K)).inertia
    return None if inertia is None else int(inertia[1])


def lowest_eigenpairs(K, k: int = 4, shift: float | None = None, tol: float = 1e-6):
    r"""The ``k`` lowest eigenpairs of ``K φ = λ D φ``, ``D = diag |K_ii|``.

    Shift-invert Lanczos about ``σ = shift`` (default: just below zero, ``-1e-6``, so that
    ``K - σ D`` is nonsingular at a stable state and the near-zero modes, which are the ones that
    matter near a bifurcation, are well separated and converge first).  The
    factorization of ``K - σ D`` goes through :func:`femshell.solve.linalg.factorize`.

    Parameters
    ----------
    K : sparse matrix, shape (m, m)
        Symmetric reduced tangent.
    k : int
        Number of eigenpairs.

    Returns
    -------
    eigenvalues : ndarray, shape (k,), ascending
    vectors : ndarray, shape (m, k)
    """
    K = sp.csr_matrix(K)
    m = K.shape[0]
    k = int(min(k, m - 2))
    d = _jacobi_diagonal(K)
    D = sp.diags(d).tocsr()
    sigma = -1e-6 if shift is None else float(shift)
    shifted = K.copy()            # K - σD on K's own pattern: the tangent's cached PARDISO
    shifted.setdiag(K.diagonal() - sigma * d)   # analysis and gather map fit it (K - σD as a
    factor = factorize(shifted)   # sparse sum drops entries: a new pattern, a new gather map)
    op = spla.LinearOperator((m, m), matvec=factor.solve, dtype=float)
    rng = np.random.default_rng(0)  # a fixed start vector: reproducible modes
    # a Lanczos basis of 3k + 6 (scipy's default is 2k + 1, at least 20): the modes near zero
    # converge in the first sweep, and each basis vector costs a solve
    ncv = min(m - 1, max(3 * k + 6, 10))
    vals, vecs = spla.eigsh(K, k=k, M=D, sigma=sigma, which="LM", OPinv=op, tol=tol,
                            ncv=ncv, v0=rng.standard_normal(m))
    order = np.argsort(vals)
    return vals[order], vecs[:, order]


def nearest_eigenpair(K, factor, iterations: int = 6, rtol: float = 1e-2, seed: int = 0):
    r"""The eigenpair of ``K φ = λ D φ`` (``D = diag |K_ii|``) nearest zero, by inverse iteration
    with a factorization of ``K`` itself, and a bound on its error.

    ``v ← K⁻¹ D v`` (normalized, ``vᵀ D v = 1``) converges to the mode of smallest ``|λ|`` at the
    rate ``|λ₁ / λ₂|`` per solve; ``ρ = vᵀ K v`` is its Rayleigh quotient and
    ``β = ‖K v - ρ D v‖_{D⁻¹}`` bounds the distance from ``ρ`` to an eigenvalue: some
    eigenvalue lies in ``[ρ - β, ρ + β]`` (the residual bound for the symmetric matrix
    ``D^{-1/2} K D^{-1/2}``; Parlett, *The Symmetric Eigenvalue Problem*, thm. 4.5.1).  The
    bound holds whatever the accuracy of the solves, since it is computed with ``K``.  Where the
    factorization is already there (the inertia of a stability check), this costs a few solves
    instead of a shift-invert Lanczos with a factorization of its own.

    Parameters
    ----------
    K : sparse matrix, shape (m, m)
        Symmetric reduced tangent.
    factor : Factor
        A factorization of ``K`` (:func:`femshell.solve.linalg.factorize`).
    iterations : int, default 6
        At most this many solves.
    rtol : float, default 1e-2
        Stop once ``β <= rtol |ρ|``.
    seed : int, default 0
        Start vector (reproducible).

    Returns
    -------
    rho : float
        Rayleigh quotient (the eigenvalue estimate).
    vector : ndarray, shape (m,)
        The mode, ``vᵀ D v = 1``.
    bound : float
        ``β``: an eigenvalue lies within ``β`` of ``rho``.
    """
    K = sp.csr_matrix(K)
    d = _jacobi_diagonal(K)
    v = np.random.default_rng(seed).standard_normal(K.shape[0])
    v /= np.sqrt(v @ (d * v))
    rho, bound = np.nan, np.inf
    for _ in range(int(iterations)):
        w = factor.solve(d * v)
        if not np.all(np.isfinite(w)):
            return np.nan, v, np.inf
        v = w / np.sqrt(w @ (d * w))
        Kv = K @ v
        rho = float(v @ Kv)
        r = Kv - rho * d * v
        bound = float(np.sqrt(r @ (r / d)))
        if bound <= rtol * abs(rho):
            break
    return rho, v, bound


NEUTRAL_MODE = 1e-8
"""Eigenvalue (Jacobi metric, i.e. relative to ``diag |K|``) up to which a mode counts as nearly
neutral in :func:`without_neutral_mode`: between a wrinkle pattern's rotation against the mesh
(1e-13 to 4e-10 on the default scene) and its softest wrinkle modes (~5e-7)."""


def without_neutral_mode(K, factor, p, threshold: float = NEUTRAL_MODE):
    r"""``(q, λ)``: the vector ``p`` without its component along the mode of ``K`` nearest
    zero, when that mode is nearly neutral (``|λ| + β <= threshold``); else ``(None, λ)``.

    The mode ``v`` comes from :func:`nearest_eigenpair` with ``factor`` (a factorization of
    ``K``: a few solves); ``q = p - (vᵀ D p) v``, the ``D``-orthogonal projection.  Why: a
    wrinkle pattern can rotate against the mesh at almost no cost, so a Newton step or a tangent
    predictor ``K⁻¹ r`` carries a large rotation (the residual's tiny rotational part over a
    tinier eigenvalue) far past where the energy is quadratic along it (measured in
    ``docs/history/solve.md``).

    Parameters
    ----------
    K : sparse matrix, shape (m, m)
    factor : object with ``solve(b)``
        Solves with ``K``.
    p : ndarray, shape (m,)
    threshold : float, default :data:`NEUTRAL_MODE`
    """
    rho, v, bound = nearest_eigenpair(K, factor, iterations=4, rtol=1e-2)
    if not (np.isfinite(rho) and abs(rho) + bound <= threshold):
        return None, rho
    d = _jacobi_diagonal(K)
    return p - (v @ (d * p)) * v, rho


def azimuthal_spectrum(points, values, radii, n_theta: int = 1024) -> np.ndarray:
    r"""Mean azimuthal Fourier amplitude of a nodal field over rings.

    Parameters
    ----------
    points : ndarray, shape (2, n)
        Vertex coordinates (l_p).
    values : ndarray, shape (n,)
        Nodal values (e.g. a mode's deflection).
    radii : array_like, shape (n_rings,)
        Ring radii where the field is sampled (nearest vertex).
    n_theta : int
        Samples per ring.

    Returns
    -------
    ndarray, shape (n_theta // 2 + 1,)
        Root-mean-square over rings of ``|ĉ_m|``, normalized per ring, for ``m = 0, 1, ...``.
    """
    from femshell.post.wrinkle_count import nearest_node_sampler, sample_rings

    rings = sample_rings(nearest_node_sampler(points, values), np.asarray(radii, dtype=float),
                         n_theta)
    amp = np.abs(np.fft.rfft(rings, axis=1))
    norm = np.linalg.norm(amp, axis=1, keepdims=True)
    norm[norm == 0] = 1.0
    return np.sqrt(np.mean((amp / norm) ** 2, axis=0))


def dominant_wave_number(points, values, radii, n_theta: int = 1024, m_min: int = 1) -> int:
    """The azimuthal wave number ``m >= m_min`` with the largest mean amplitude on ``radii``."""
    spectrum = azimuthal_spectrum(points, values, radii, n_theta)
    return int(m_min + np.argmax(spectrum[m_min:]))


def check_stability(model, constraints, x, k: int = 4, radii=None) -> StabilityReport:
    r"""Is the equilibrium ``x`` a minimum of the constrained energy?  Inertia and lowest modes.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    constraints : femshell.fem.model.Constraints
        The constraints ``x`` satisfies (clamped edge and indenter).
    x : ndarray, shape (n_dofs,)
    k : int
        Number of lowest eigenpairs.
    radii : array_like, optional
        Rings on which the wave number of the modes is read (default: 40 rings over the inner
        half of the cap, where wrinkles form).
    """
    K = model.reduce_tangent(model.tangent(x), constraints)
    negative = negative_eigenvalue_count(K)
    vals, vecs = lowest_eigenpairs(K, k=k)
    modes = constraints.Z @ vecs
    if radii is None:
        R = float(np.max(np.linalg.norm(model.mesh.p, axis=0)))
        radii = np.linspace(0.05 * R, 0.5 * R, 40)
    points = model.mesh.p
    wave = np.array([dominant_wave_number(points, model.nodal_deflection(modes[:, j]), radii)
                     for j in range(modes.shape[1])], dtype=int)
    stable = (negative == 0) if negative is not None else bool(vals[0] > 0)
    return StabilityReport(stable=stable, negative=negative, eigenvalues=vals, modes=modes,
                           wave_numbers=wave)
