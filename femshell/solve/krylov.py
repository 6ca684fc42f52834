r"""Inexact Newton on reused factors: the Newton system by preconditioned CG.

With ``NewtonOptions.linear = "inexact"`` the damped Newton (:mod:`femshell.solve.newton`)
solves its system ``(K + μ D) p = -g`` (``D = diag |K|``) by conjugate gradients preconditioned
with the last factorization it made -- of an earlier iterate's, or an earlier step's, shifted
or unshifted tangent, always positive definite (the shift loop's inertia says so), so CG
applies and MINRES is not needed.  The solve is inexact: to the Eisenstat–Walker forcing term
(:func:`forcing_term`).  Why: a factorization of the shell's tangent costs 10-100 solves with
it, and the tangent changes little between iterations and between nearby steps.

The Newton loop falls back to a fresh (shifted) factorization, which then becomes the
preconditioner, when CG meets negative curvature (the tangent is not positive definite: the
shift loop's inertia decides how far to shift), or needs more than ``krylov_max_iter``
iterations (the factor has aged).  The stability check never goes through here: its inertia
is always a full double-precision ``L D Lᵀ``.
"""

import numpy as np

from femshell.solve.linalg import SparseSolver

__all__ = ["Preconditioner", "forcing_term", "krylov_count", "preconditioned_cg",
           "preconditioner", "release_preconditioners"]

_COUNT = [0]
_KEPT = {}              # (n, model id) -> Preconditioner: the most recent problem only


def krylov_count() -> int:
    """CG iterations made by every inexact Newton solve of the process so far (a run's steps
    record the difference, beside the factorizations)."""
    return _COUNT[0]


class Preconditioner:
    """The factorization kept for preconditioning: ``solve(v) = S F⁻¹ S v`` with ``F`` the
    factor of an equilibrated ``S (K' + μ' D') S``; ``solver`` is this problem size's own
    :class:`~femshell.solve.linalg.SparseSolver` (two slots: the kept factor and a rejected
    shift's try, so a run's other factorizations never share its PARDISO slots)."""

    def __init__(self, n, precision="double"):
        self.solver = SparseSolver(symmetric=True, max_factors=2, precision=precision)
        self.n = n
        self.factor = None          # (factor of S A S, s), or None

    def keep(self, cache):
        """Keep ``cache = (factor, s)`` (a Newton iteration's fresh factorization)."""
        self.factor = cache

    def release(self):
        """Free the kept factor (before a new one takes its slot)."""
        if self.factor is not None:
            self.factor[0].free()
        self.factor = None

    def solve(self, v):
        factor, s = self.factor
        return s * factor.solve(s * v)


def preconditioner(n, model=None, precision="double") -> Preconditioner:
    """The process's :class:`Preconditioner` for ``n`` free dofs of ``model``, its factors in
    ``precision`` (``"single"``: PARDISO's iparm(28), about 2/3 of the time and memory of a
    double factorization, same inertia; SuperLU ignores it): shared across the Newton solves
    (iterations and steps) of one problem; a new problem releases the last's (its factor is
    the memory of one factorization)."""
    key = (int(n), id(model), precision)
    kept = _KEPT.get(key)
    if kept is None:
        release_preconditioners()
        kept = _KEPT[key] = Preconditioner(int(n), precision)
    return kept


def release_preconditioners():
    """Free every kept preconditioner (tests, benchmarks, the end of a run)."""
    for kept in _KEPT.values():
        kept.release()
    _KEPT.clear()


def forcing_term(res, res_previous, eta_previous, opts):
    r"""Eisenstat–Walker forcing term (choice 2) of the next Newton system's relative residual.

    ``η = γ (r_k / r_{k-1})^α`` (``γ = forcing_gamma``, ``α = forcing_alpha``); safeguards:
    ``η >= γ η_{k-1}^α`` where that exceeds 0.1 (no sudden over-solving after a slow step),
    ``η >= ½ rtol / r_k`` (no solving past what the Newton tolerance needs), ``η <=
    forcing_max``; the first system (``res_previous`` None) gets ``forcing_max``, and a system
    after an exact (direct) one (``eta_previous`` None) carries no safeguard.  Why: a loose
    system far from the solution, tightening as fast as Newton converges (superlinearly).
    ``res``: the scaled residual ``r_k``; returns ``η`` in ``(0, forcing_max]``.
    """
    if res_previous is None or not res_previous > 0:
        return opts.forcing_max
    eta = opts.forcing_gamma * (res / res_previous) ** opts.forcing_alpha
    carried = 0.0 if eta_previous is None else opts.forcing_gamma * eta_previous ** \
        opts.forcing_alpha
    if carried > 0.1:
        eta = max(eta, carried)
    eta = max(eta, 0.5 * opts.rtol / res) if res > 0 else eta
    return float(min(eta, opts.forcing_max))


def preconditioned_cg(matvec, b, precondition, rtol, max_iter):
    """Solve ``A x = b`` (``A`` symmetric) by CG preconditioned with the symmetric positive
    definite ``precondition``, from ``x = 0``, to ``‖b - A x‖ <= rtol ‖b‖``.

    Returns ``(x, iterations, status)``: ``status`` ``"converged"``, ``"negative-curvature"``
    (a search direction ``d`` with ``dᵀ A d <= 0``: ``A`` is not positive definite; ``x`` is
    the last iterate) or ``"cap"`` (``max_iter`` iterations without converging).  Why CG: the
    Newton system of an energy minimum is positive definite, and CG's iterates from 0 are
    descent directions while the curvature stays positive.
    """
    x = np.zeros_like(b)
    r = b.copy()
    target = rtol * np.linalg.norm(b)
    if not np.linalg.norm(r) > target:
        return x, 0, "converged"
    z = precondition(r)
    d = z.copy()
    rz = r @ z
    for it in range(1, max_iter + 1):
        Ad = matvec(d)
        curvature = d @ Ad
        if not curvature > 0:
            _COUNT[0] += it
            return x, it, "negative-curvature"
        alpha = rz / curvature
        x += alpha * d
        r -= alpha * Ad
        if np.linalg.norm(r) <= target:
            _COUNT[0] += it
            return x, it, "converged"
        z = precondition(r)
        rz_new = r @ z
        d = z + (rz_new / rz) * d
        rz = rz_new
    _COUNT[0] += max_iter
    return x, max_iter, "cap"
