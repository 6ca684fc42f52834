r"""Damped Newton's method for energy minimization.

For a problem object with ``energy(y)``, ``gradient(y)`` and ``hessian(y)`` (sparse, symmetric),
each iteration

1. factorizes the Levenberg–Marquardt-shifted tangent ``K + μ D``, ``D = diag(|K_ii|)`` (the
   diagonal, so that the shift respects the very different scales of displacement, deflection and
   derivative dofs), raising ``μ`` until the factorization's inertia says positive definite or --
   when the backend cannot tell -- the step is a descent direction with positive curvature.  The
   matrix is factorized symmetrically equilibrated, ``S K S + μ I`` with ``S = D^{-1/2}`` (same
   inertia; without it PARDISO perturbs pivots of the Argyris tangent at tau = 1e4);
2. backtracks (Armijo) on the energy along the step, and where the energy is flat to round-off
   (near convergence its changes are ``O(‖R‖²)``) accepts on a decrease of the residual norm --
   flat: it changed by less than ``1e3 eps |E|``, or the step is unshifted, the quadratic model
   predicts a change below that and the energy changed by at most :data:`NOISE_CEILING` times
   it (evaluation noise: measured 8x ``1e3 eps |E|`` at ``E = 2950``);
3. lowers the shift after each accepted step (``shift_rule="decade"``: ``μ ← μ / 10``, to 0
   below ``mu_min``); the next iteration starts from that shift -- unless this iteration had to
   raise it (the tangent was indefinite at the lower shift), then the next one starts at the same
   shift: trying the lower one again costs a factorization that is rejected (measured on a
   wrinkled step of the default scene: five iterations in a row at ``μ = 1e-2``, each paying for
   a rejected ``1e-3``).  ``shift_rule="ser"`` instead follows the residual, switched evolution
   relaxation: ``μ ← μ ‖R_new‖ / ‖R_old‖`` (at most tenfold up, to 0 below ``mu_min``) -- the
   shift of pseudo-transient continuation ``(D / Δt + K) p = -R`` with ``μ ~ 1 / Δt``, whose
   time step grows as ``Δt_{k+1} = Δt_k ‖R_k‖ / ‖R_{k+1}‖`` (Mulder & van Leer, "Experiments
   with implicit upwind methods for the Euler equations", J. Comput. Phys. 59, 1985; Kelley &
   Keyes, "Convergence analysis of pseudo-transient continuation", SIAM J. Numer. Anal. 35,
   1998): the shift falls as fast as the residual, and stays up while the residual does not --
   which on a wrinkled state, whose residual plateaus while the pattern drifts along its soft
   modes, keeps the steps short (measured in ``validation/reports/ser_study``: more
   factorizations than the decade rule from noise-seeded starts; so not the default).

Convergence
-----------
The scaled residual is ``r = ‖R_y‖₂ / R_ref`` with ``R_ref = problem.residual_scale`` (for the shell:
the norm of the reduced pressure load at full pressure, O(1) and independent of ``tau``), or
``max(1, ‖R_y(y0)‖₂)`` when the problem has none.  Converged when ``r <= rtol``, or when the full
unshifted Newton step is tiny, ``‖Δy‖_∞ <= stol (1 + ‖y‖_∞)``, while ``r <= rtol_stagnation``
(round-off stagnation), or when ``r <= rtol_stagnation``, the unshifted step had to be
backtracked, and either its Newton decrement ``-g·p / 2`` (the quadratic model's estimate of the
energy still to gain) is below the energy's round-off ``1e3 eps |E|``, or three such damped
steps in a row gained less than that each, or the line search found no step along which the
energy decreases beyond round-off or the residual decreases (energy stagnation:
along a nearly neutral mode -- a wrinkle pattern's slow drift -- the full step overshoots and
damped steps crawl on at round-off in energy.  Measured on the default scene's step 4.51 -> 5:
before these rules 83 iterations (321 s), 69 of them crawling from ``r = 1.8e-8`` to
``1.5e-10`` at ``1e-13`` in energy each; with the decrement rule 18 iterations (88 s), stopped
at ``r = 6.6e-8``, the energy 1.7e-10 (1.7e-12 relative) above the crawled state's, the
indentation force within 2e-10 relative, the same wave number -- the states differ by 2 % of
``max |x|`` along the pattern's neutral drift.  From a slightly different state at 4.51 the
decrement stayed above round-off while steps of 1e-3 crawled on (100 iterations, a failure); the
three-flat-steps rule stopped that one after 19 iterations at ``r = 1.9e-8``).  And, after
:data:`NEUTRAL_STOP_AFTER` iterations, when ``r <= rtol_stagnation`` and the full step's Newton
decrement without its nearly neutral mode (:func:`femshell.solve.stability.without_neutral_mode`) is
below the round-off of what the energy sums, ``1e3 eps (|bending| + |stretching| + |pressure
work|)`` (``problem.energy_scale``, else ``|E|``): the state is an equilibrium but for the
pattern's rotation against the mesh.  Measured on paper-tau944-d5's step 4.616 -> 4.691
(1.30M dofs; ``validation/glide_probe.py``), a *glide*: the m = 41 pattern's phase moved by the
same 3e-4 to 1e-3 per iteration on every ring, its amplitude fixed to 3e-4, full steps accepted
for a gain of 1-6e-11 in energy each (the decrement 4-9e-11), the residual hovering at 0.5-3e-6;
40 iterations and then a 300-iteration slide went by without convergence.  The decrement
without the rotation was 6-9e-12, the energy's parts 0.008 + 21.6 + 27.4 (round-off 1.1e-11)
for ``E = -5.2`` (``1e3 eps |E|`` = 1.2e-12); with the stop the step took 14 iterations.  Such a
stop is logged and the residual reached is returned; it is tried from ``r <= 10 rtol_stagnation``
on, and takes the step without the mode when that lands at ``r <= rtol_stagnation`` (else it stops
only at ``r <= rtol_stagnation``).  Otherwise :class:`NewtonFailure` is raised: a
non-equilibrium state is never returned silently.
"""

import logging
import os
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from femshell.solve.linalg import EquilibratedFactor, equilibrated, shared_solver

__all__ = ["NewtonFailure", "NewtonResult", "newton", "ENERGY_ROUND_OFF"]

log = logging.getLogger(__name__)

#: Iterations after which a step at the round-off residual may stop with only a nearly neutral
#: mode left to move along (the glide of the module notes); below it a step converges as before.
NEUTRAL_STOP_AFTER = 10

#: Relative round-off of the energy (times ``max(1, |E|)``): changes below it are flat to the
#: line search and to the stagnation stop (and to :func:`femshell.wrinkling.slide`'s progress test).
ENERGY_ROUND_OFF = 1e3 * np.finfo(float).eps

#: How far above ``1e3 eps |E|`` an energy change still counts as round-off noise when the
#: quadratic model predicts less than that (the line search then goes by the residual).  Measured
#: on a tau = 3000 cap indented to delta = 39 (592 triangles, no follower, E = 2950): the full
#: Newton step from a scaled residual of 6.8e-6 lands at 1.8e-9, the model's decrease 9e-11, but
#: the energy evaluates 5e-9 *higher* (8x its 6.5e-10 round-off estimate); the line search
#: backtracked to steps of 1e-3 and crawled 33 iterations at 6.8e-6 to the 40-iteration cap.
NOISE_CEILING = 100.0

#: Default ``rtol_stagnation``: the scaled residual accepted where a step stagnates at round-off
#: (also what :meth:`NewtonResult.settled` times a step by, in :func:`femshell.solve.path.indent`).
RTOL_STAGNATION = 1e-6


@dataclass
class NewtonResult:
    """Outcome of :func:`newton`.

    Attributes
    ----------
    state : ndarray, shape (m,)
        Converged free unknowns ``y``.
    iterations : int
        Newton steps taken.
    residual : float
        Scaled residual ``‖R_y‖₂ / R_ref`` at ``state``.
    energy : float
    history : list of dict
        One record per iteration: ``iteration``, scaled ``residual`` and ``energy`` after the step,
        line-search ``step`` length (0 for the initial record), the ``shift`` μ used, ``wall_s``.
    """

    state: np.ndarray
    iterations: int
    residual: float
    energy: float
    history: list = field(default_factory=list)
    factorizations: int = 0

    def settled(self, tolerance):
        """Iterations after which the scaled residual stayed at or below ``tolerance`` (e.g.
        ``rtol_stagnation``) to the end; ``iterations`` if it ended above it or there is no
        history.  For a solve stopped on round-off stagnation this is what the step cost: the
        iterations after it only wandered at the residual's round-off floor (measured at
        tau = 944, 1.30M dofs, delta = 3.83: the residual 8.9e-8 after iteration 1, then seven
        more between 2e-7 and 8e-7 before the stagnation stop)."""
        residuals = [h["residual"] for h in self.history]
        if not residuals or not residuals[-1] <= tolerance:
            return self.iterations
        k = len(residuals) - 1
        while k > 0 and residuals[k - 1] <= tolerance:
            k -= 1
        return k


class NewtonFailure(RuntimeError):
    """Newton did not converge; carries the last ``state`` and the ``history``."""

    def __init__(self, message, state, history):
        super().__init__(message)
        self.state = state
        self.history = history


def _shifted_step(solver, K, g, mu, mu0, mu_max):
    """Solve ``(K + μ D) p = -g``, ``D = diag |K|``, with ``μ`` raised until positive definite.

    Factorizes the equilibrated ``S (K + μ D) S = S K S + μ I``.  Returns ``p, μ`` and the
    ``(factor, S)`` used, for reuse (:func:`_reused_step`)."""
    A, s = equilibrated(K)
    diagonal = A.diagonal()

    def shifted(mu):            # S K S + mu I on the same pattern (so the analysis is reused)
        B = A.copy()
        B.setdiag(diagonal + mu)
        return B
    factor = None
    while True:
        if factor is not None:   # a rejected shift's factor: let its PARDISO slot go first
            factor.free()        # (else 3 alive with the caller's last: a new analysis)
        try:
            factor = solver.factorize(shifted(mu) if mu > 0 else A)
        except np.linalg.LinAlgError:          # singular: shift further
            factor, ok = None, False
        else:
            p = -s * factor.solve(s * g)
            inertia = factor.inertia
            if inertia is not None:
                ok = inertia[1] == 0 and inertia[2] == 0
            else:
                ok = np.all(np.isfinite(p)) and g @ p < 0 and p @ (K @ p) > 0
            if ok or not g.any():
                return p, mu, (factor, s)
        mu = max(10.0 * mu, mu0)
        if mu > mu_max:
            raise np.linalg.LinAlgError(f"no positive-definite shift up to mu={mu_max:g}")


def _reused_step(K, g, cache, rtol=1e-6, max_krylov=3):
    """Solve ``K p = -g`` by GMRES preconditioned with an earlier factorization ``cache`` (of a
    nearby positive-definite tangent); None if it needs more than ``max_krylov`` iterations or
    ``p`` is not a descent direction (the caller then refactorizes).

    Inexact Newton (forcing term ``rtol``): one factorization serves the later iterations of a
    step, and the next step's first ones, while the tangent changes little."""
    factor, s = cache
    n = g.size
    precondition = spla.LinearOperator((n, n), matvec=lambda v: s * factor.solve(s * v),
                                       dtype=float)
    p, info = spla.gmres(K, -g, M=precondition, rtol=rtol, atol=0.0, restart=max_krylov,
                         maxiter=1)
    if info != 0 or not np.all(np.isfinite(p)) or not g @ p < 0:
        return None
    if np.linalg.norm(K @ p + g) > 10.0 * rtol * np.linalg.norm(g):
        return None
    return p


def _without_neutral_mode(K, cache, p):
    """``p`` without its component along a nearly neutral mode of ``K``
    (:func:`femshell.solve.stability.without_neutral_mode`), or None; ``cache = (factor of S K S, s)``
    is the step's own factorization."""
    from femshell.solve.stability import without_neutral_mode

    q, rho = without_neutral_mode(K, EquilibratedFactor(*cache), p)   # K⁻¹ = S (S K S)⁻¹ S
    if q is not None:
        log.debug("newton: step without a nearly neutral mode (eigenvalue %.2e)", rho)
    return q


def newton(problem, y0, rtol=1e-9, stol=1e-12, rtol_stagnation=RTOL_STAGNATION, max_iter=50,
           neutral_stop_after=NEUTRAL_STOP_AFTER,
           mu0=1e-4, mu_min=1e-8, mu_max=1e8, armijo=1e-4, min_alpha=2.0 ** -20,
           reuse=None, reuse_cache=None, shift_rule=None):
    r"""Minimize ``problem.energy`` from ``y0`` by damped, regularized Newton.

    Parameters
    ----------
    problem : object
        With ``energy(y) -> float``, ``gradient(y) -> (m,)``, ``hessian(y) -> sparse (m, m)``;
        optionally ``residual_scale`` (float), the reference norm ``R_ref``.
    y0 : ndarray, shape (m,)
        Initial free unknowns.
    rtol : float, default 1e-9
        Tolerance on the scaled residual ``‖R_y‖₂ / R_ref``.
    stol : float, default 1e-12
        Relative step-size tolerance ``‖Δy‖_∞ / (1 + ‖y‖_∞)`` (with ``rtol_stagnation``).
    rtol_stagnation : float, default :data:`RTOL_STAGNATION` (1e-6)
        Scaled residual accepted when the step has stagnated at round-off.
    max_iter : int, default 50
    neutral_stop_after : int, default :data:`NEUTRAL_STOP_AFTER`
        After this many iterations, stop at ``r <= rtol_stagnation`` when the energy still to
        gain without a nearly neutral mode is below round-off (see Convergence).
    mu0 : float, default 1e-4
        First nonzero Levenberg–Marquardt shift (relative to ``diag |K|``), raised tenfold until
        positive definite.
    mu_min, mu_max : float, defaults 1e-8, 1e8
        Shifts decreasing below ``mu_min`` become 0; beyond ``mu_max`` Newton fails.
    armijo : float, default 1e-4
        Sufficient-decrease constant.
    min_alpha : float, default 2**-20
        Smallest line-search step before giving up.
    reuse : bool, optional
        Reuse the last unshifted factorization as a GMRES preconditioner (:func:`_reused_step`)
        while it converges in a few Krylov iterations, refactorizing only when it stops
        paying.  Default: the ``FEMSHELL_REUSE`` environment variable ("1" = on), else off.
    reuse_cache : dict, optional
        A dict shared across calls (e.g. the steps of a path): the factorization is kept in
        it under ``"factor"`` so that the next solve can start from it.
    shift_rule : {"decade", "ser"}, optional
        How the shift ``μ`` (dimensionless: relative to ``diag |K|``) is lowered after an
        iteration that did not have to raise it.  ``"decade"``: ``μ ← μ / 10``.  ``"ser"``
        (switched evolution relaxation, Mulder & van Leer 1985; Kelley & Keyes 1998):
        ``μ ← μ min(10, ‖R_new‖ / ‖R_old‖)``, the residual ratio of the iteration.  Either way
        ``μ < mu_min`` becomes 0, and an indefinite tangent raises ``μ`` tenfold (from
        ``mu0`` when ``μ = 0``) until positive definite; an iteration that raised it passes it
        on unchanged.  Default: the ``FEMSHELL_SHIFT_RULE`` environment variable, else
        ``"decade"``.

    Returns
    -------
    NewtonResult

    Raises
    ------
    NewtonFailure
        After ``max_iter`` steps or a failed line search, with the last state and history.
    """
    if max_iter < 0:
        raise ValueError(f"max_iter={max_iter} must be >= 0")
    if shift_rule is None:
        shift_rule = os.environ.get("FEMSHELL_SHIFT_RULE", "decade")
    if shift_rule not in ("decade", "ser"):
        raise ValueError(f"shift_rule={shift_rule!r} is not 'decade' or 'ser'")
    y = np.array(y0, dtype=float)
    g = problem.gradient(y)
    energy = problem.energy(y)
    ref = getattr(problem, "residual_scale", None) or max(1.0, float(np.linalg.norm(g)))
    res = np.linalg.norm(g) / ref
    history = []
    mu, step, t0 = 0.0, 0.0, time.perf_counter()
    flat_tol = ENERGY_ROUND_OFF               # relative energy round-off (line search, stop)
    stagnated, flat_steps = False, 0
    solver = shared_solver(symmetric=True, n=y.size)   # one symbolic analysis per problem size
    if reuse is None:
        reuse = os.environ.get("FEMSHELL_REUSE", "0") == "1"
    cache = reuse_cache if reuse_cache is not None else {}
    if cache.get("n") != y.size:
        cache.clear()
    factorizations = reused = 0

    def record(k, alpha):
        rec = dict(iteration=k, residual=res, energy=energy, step=alpha, shift=mu,
                   wall_s=time.perf_counter() - t0)
        history.append(rec)
        log.debug("newton %3d  residual %.3e  energy %.12g  step %.3g  shift %.1e",
                 k, res, energy, alpha, mu)

    record(0, 0.0)
    factor = None
    for k in range(1, max_iter + 1):
        if res <= rtol:
            break
        K = problem.hessian(y)
        p, raised = None, False
        if reuse and mu == 0.0 and cache.get("factor") is not None:
            p = _reused_step(K, g, cache["factor"])
            reused += p is not None
        if p is None:
            mu_tried = mu
            try:
                p, mu, factor = _shifted_step(solver, K, g, mu, mu0, mu_max)
            except np.linalg.LinAlgError as err:
                raise NewtonFailure(f"newton: {err} at iteration {k}", y, history) from err
            raised = mu > mu_tried
            factorizations += 1
            if reuse:
                cache.update(n=y.size, factor=factor if mu == 0.0 else None)
        step = np.abs(p).max() / (1.0 + np.abs(y).max())
        slope = g @ p
        if (k > neutral_stop_after and mu == 0.0 and factor is not None
                and res <= 10.0 * rtol_stagnation and step > stol):
            q = _without_neutral_mode(K, factor, p)
            if q is not None:
                log.debug("newton: decrement %.2e, without the nearly neutral mode %.2e",
                          -0.5 * slope, -0.5 * (g @ q))
            # (the round-off of what the energy sums: its parts can be 10x |E|)
            scale = getattr(problem, "energy_scale", None)
            floor = flat_tol * max(1.0, abs(energy), scale(y) if scale is not None else 0.0)
            if q is not None and -0.5 * (g @ q) <= floor:
                # the step without the mode: where the equilibrium is but for the mode
                y_q = y + q
                e_q, g_q = problem.energy(y_q), problem.gradient(y_q)
                r_q = np.linalg.norm(g_q) / ref
                landed = r_q <= rtol_stagnation and e_q <= energy + floor
                if landed:
                    y, g, energy, res = y_q, g_q, e_q, r_q
                    record(k, 1.0)
                if landed or res <= rtol_stagnation:
                    log.info("newton: stopped at residual %.2e after %d iterations: only a "
                             "nearly neutral mode is left to move along (the energy still to gain "
                             "without it %.1e, below its round-off %.1e)", res,
                             len(history) - 1, -0.5 * (g @ q), floor)
                    stagnated = "neutral"      # (logged: not the damped-step message below)
                    break
        alpha, full, dropped = 1.0, None, False
        while True:
            if alpha == 0.5 and mu == 0.0 and factor is not None and full is None:
                # the full unshifted step was rejected: a nearly neutral mode (a wrinkle
                # pattern's rotation against the mesh) may carry it far past where the energy
                # is quadratic along that mode.  Try the full step without it, once; if that
                # is rejected too, backtrack along the step itself as before.
                full = (p, step, slope)
                q = _without_neutral_mode(K, factor, p)
                if q is not None:
                    p, alpha, dropped = q, 1.0, True
                    step, slope = np.abs(q).max() / (1.0 + np.abs(y).max()), g @ q
            elif alpha == 0.5 and dropped:
                (p, step, slope), dropped = full, False
            y_try = y + alpha * p
            e_try = problem.energy(y_try)
            change, round_off = abs(e_try - energy), flat_tol * max(1.0, abs(energy))
            # flat: the energy cannot tell this step from none -- it changed by less than its
            # round-off, or (unshifted) the quadratic model says it should change by less than
            # that and what it did change is within NOISE_CEILING of it: round-off noise (the
            # step is then taken only if it lowers the residual)
            flat = change <= round_off or (mu == 0.0 and -alpha * slope <= round_off
                                           and change <= NOISE_CEILING * round_off)
            if not np.isfinite(e_try):       # NaN/Inf energy: never a candidate, backtrack
                alpha *= 0.5
                if alpha < min_alpha:
                    raise NewtonFailure(f"newton: the energy is not finite along the step at "
                                        f"iteration {k} (residual {res:.3e}); the load step is "
                                        "too large or the state unphysical: try a smaller step",
                                        y, history)
                continue
            if not flat and e_try <= energy + armijo * alpha * slope:
                g_try = problem.gradient(y_try)
                if np.all(np.isfinite(g_try)):
                    break
            if flat:
                g_try = problem.gradient(y_try)
                # (the step without the neutral mode must at least halve the residual: it
                # moves little, and a round-off decrease is no progress)
                if np.linalg.norm(g_try) / ref < (0.5 if dropped else 1.0) * res:
                    break
            alpha *= 0.5
            if alpha < min_alpha:
                if mu == 0.0 and res <= rtol_stagnation:
                    break              # no descent left above round-off: energy stagnation
                raise NewtonFailure(f"newton: line search failed at iteration {k} (residual "
                                    f"{res:.3e}); try a smaller load step", y, history)
        # the factor is not kept into the next iteration: with the rejected tries of a raised
        # shift, three factors alive at once overflow the analysis' two slots, and each overflow
        # is a new symbolic analysis (measured: one per Newton iteration sliding off a saddle)
        factor = None
        if alpha < min_alpha:
            stagnated = True
            break
        decrement = -0.5 * slope    # the quadratic model's E(y) - E(y*): unshifted, the gap
        decrease = energy - e_try
        y, g, energy = y_try, g_try, e_try
        res, res_old = np.linalg.norm(g) / ref, res
        record(k, alpha)
        shift_used = mu
        if not raised:
            mu = mu / 10.0 if shift_rule == "decade" else mu * min(10.0, res / res_old)
            mu = mu if mu >= mu_min else 0.0
        if shift_used == 0.0 and alpha == 1.0 and step <= stol and res <= rtol_stagnation:
            break
        round_off = flat_tol * max(1.0, abs(energy))
        damped = shift_used == 0.0 and alpha < 1.0 and res <= rtol_stagnation
        flat_steps = flat_steps + 1 if damped and decrease <= round_off else 0
        if damped and (decrement <= round_off or flat_steps >= 3):
            stagnated = True
            break
    else:
        if not res <= rtol:                  # (NaN fails this too)
            raise NewtonFailure(f"newton: no convergence in {max_iter} iterations (scaled "
                                f"residual {res:.3e} > rtol {rtol:g})", y, history)
    if stagnated is True and not res <= rtol:
        log.info("newton: stopped at residual %.2e (rtol %g): the energy is stationary to its "
                 "round-off along the damped step", res, rtol)
    log.debug("newton: %d factorizations, %d reused-factor (GMRES) steps", factorizations, reused)
    return NewtonResult(state=y, iterations=len(history) - 1, residual=res, energy=energy,
                        history=history, factorizations=factorizations)
