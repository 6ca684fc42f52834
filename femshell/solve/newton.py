r"""Damped Newton's method for energy minimization, and the rules that stop it.

For a problem with ``energy(y)``, ``gradient(y)`` and ``hessian(y)`` (sparse, symmetric) each
iteration factorizes the Levenberg–Marquardt-shifted tangent ``S K S + μ I``, ``S = diag|K|^-1/2``
(the shift respects the different scales of the dofs), raising ``μ`` until the factorization's
inertia says positive definite; backtracks (Armijo) on the energy along the step, and by the
residual where the energy is flat to its round-off; and lowers the shift after an accepted step
(``shift_rule``: by a decade, or by the residual ratio).  Every knob is a field of
:class:`femshell.options.NewtonOptions`; the rules and why are in ``docs/method.md`` ("Newton"),
their measurements in ``docs/history/solve.md``.  With ``linear = "inexact"`` an iteration's
system is solved instead by CG preconditioned with the last factorization, to the
Eisenstat–Walker forcing term (:mod:`femshell.solve.krylov`), and refactorized only where that
fails: the rules below are the same.  With ``linear = "direct"`` and ``chord_contraction > 0``
an iteration after an unshifted one first tries the chord step on that one's factorization
(:meth:`_Descent.chord`).

Stopping rules (:attr:`NewtonResult.stop_reason`), on the scaled residual ``r = ‖R‖ / R_ref``
(``R_ref = problem.residual_scale``, else ``max(1, ‖R(y0)‖)``):

- ``"converged"``: ``r <= rtol``;
- ``"step-stagnation"``: the full unshifted step is below ``stol (1 + ‖y‖_∞)`` and
  ``r <= rtol_stagnation`` (round-off stagnation);
- ``"energy-decrement"``, ``"flat-steps"``, ``"no-descent"``: at ``r <= rtol_stagnation`` the
  unshifted step had to be damped and the Newton decrement is below the energy's round-off, or
  ``flat_steps_stop`` damped steps in a row gained less than that, or the line search found no
  descent above round-off (energy stagnation: along a nearly neutral mode damped steps crawl);
- ``"neutral-mode"``: after ``neutral_stop_after`` iterations, at ``r <= rtol_stagnation``, the
  energy still to gain without a nearly neutral mode (a wrinkle pattern's rotation against the
  mesh) is below the round-off of the energy's parts (``problem.energy_scale``).

Otherwise :class:`NewtonFailure` is raised (its ``reason``: ``"max-iter"``, ``"line-search"``,
``"non-finite"``, ``"no-shift"``): a non-equilibrium state is never returned silently.
"""

import dataclasses
import logging
import os
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from femshell.options import NewtonOptions, OptionsError
from femshell.solve.krylov import forcing_term, preconditioned_cg, preconditioner
from femshell.solve.linalg import EquilibratedFactor, shared_solver

__all__ = ["ENERGY_ROUND_OFF", "NewtonFailure", "NewtonResult", "newton", "newton_options"]

log = logging.getLogger(__name__)

_DEFAULTS = NewtonOptions()
#: :attr:`femshell.options.NewtonOptions.neutral_stop_after`'s default
NEUTRAL_STOP_AFTER = _DEFAULTS.neutral_stop_after
#: relative energy round-off (times ``max(1, |E|)``), also :func:`femshell.wrinkling.slide`'s
ENERGY_ROUND_OFF = _DEFAULTS.energy_round_off
#: :attr:`femshell.options.NewtonOptions.noise_ceiling`'s default
NOISE_CEILING = _DEFAULTS.noise_ceiling
#: default ``rtol_stagnation``, also what :meth:`NewtonResult.settled` times a path's step by
RTOL_STAGNATION = _DEFAULTS.rtol_stagnation


@dataclass
class NewtonResult:
    """Outcome of :func:`newton`.

    Attributes
    ----------
    state : ndarray, shape (m,)
        Converged free unknowns ``y``.
    residual : float
        Scaled residual ``‖R_y‖₂ / R_ref`` at ``state``.
    energy : float
    iterations : int
        Newton steps taken, chord steps included (what ``max_iter`` caps and the step control
        counts: a chord step is an iteration too, only a cheaper one).
    history : list of dict
        One record per iteration: ``iteration``, scaled ``residual`` and
        ``energy`` after the step, line-search ``step`` length (0 for the initial record), the
        ``shift`` μ used, ``chord`` (a chord step), ``wall_s``.
    factorizations : int
        Sparse factorizations made (rejected shifts included).
    krylov : int
        CG iterations made (``linear = "inexact"``; 0 otherwise).
    stop_reason : str
        The rule that stopped the iteration (module docstring): ``"converged"``,
        ``"step-stagnation"``, ``"energy-decrement"``, ``"flat-steps"``, ``"no-descent"`` or
        ``"neutral-mode"``.
    """

    state: np.ndarray
    iterations: int
    residual: float
    energy: float
    history: list = field(default_factory=list)
    factorizations: int = 0
    stop_reason: str = "converged"
    krylov: int = 0
    chord_steps: int = 0

    def settled(self, tolerance):
        """Iterations after which the scaled residual stayed at or below ``tolerance`` (e.g.
        ``rtol_stagnation``) to the end; ``iterations`` if it ended above it or there is no
        history.  For a solve stopped on round-off stagnation this is what the step cost: the
        iterations after it only wandered at the residual's round-off floor."""
        residuals = [h["residual"] for h in self.history]
        if not residuals or not residuals[-1] <= tolerance:
            return self.iterations
        k = len(residuals) - 1
        while k > 0 and residuals[k - 1] <= tolerance:
            k -= 1
        return k


class NewtonFailure(RuntimeError):
    """Newton did not converge; carries the last ``state``, the ``history`` and the ``reason``
    (``"max-iter"``, ``"line-search"``, ``"non-finite"``, ``"no-shift"``, or None)."""

    def __init__(self, message, state, history, reason=None):
        super().__init__(message)
        self.state = state
        self.history = history
        self.reason = reason


def newton_options(options=None, **fields) -> NewtonOptions:
    """``options`` (default :class:`~femshell.options.NewtonOptions`) with ``fields`` replaced;
    a :class:`TypeError` names a keyword that is not a field."""
    options = _DEFAULTS if options is None else options
    unknown = sorted(set(fields) - {f.name for f in dataclasses.fields(NewtonOptions)})
    if unknown:
        raise TypeError(f"newton() got unexpected keyword argument(s) {', '.join(unknown)}")
    return dataclasses.replace(options, **fields) if fields else options


def _shifted_step(solver, K, g, mu, mu0, mu_max, shift_raise=10.0):
    """Solve ``(K + μ D) p = -g``, ``D = diag |K|``, with ``μ`` raised until positive definite.

    Factorizes the equilibrated ``S (K + μ D) S = S K S + μ I``.  Returns ``p, μ`` and the
    ``(factor, S)`` used, for reuse (:func:`_reused_step`)."""
    factor = None
    while True:
        if factor is not None:   # a rejected shift's factor: let its PARDISO slot go first
            factor.free()        # (else 3 alive with the caller's last: a new analysis)
        try:     # S K S + mu I on K's pattern (so the analysis is reused), scaled in the gather
            factor, s = solver.factorize_equilibrated(K, shift=mu if mu > 0 else 0.0)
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
        mu = max(shift_raise * mu, mu0)
        if mu > mu_max:
            raise np.linalg.LinAlgError(f"no positive-definite shift up to mu={mu_max:g}")


def _reused_step(K, g, cache, rtol=1e-6, max_krylov=3, check=10.0):
    """Solve ``K p = -g`` by GMRES preconditioned with an earlier factorization ``cache`` (of a
    nearby positive-definite tangent); None if it needs more than ``max_krylov`` iterations,
    misses ``check x rtol`` in its true residual, or ``p`` is not a descent direction (the
    caller then refactorizes).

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
    if np.linalg.norm(K @ p + g) > check * rtol * np.linalg.norm(g):
        return None
    return p


def _without_neutral_mode(K, cache, p):
    """``p`` without its component along a nearly neutral mode of ``K``
    (:func:`femshell.solve.stability.without_neutral_mode`), or None; ``cache = (factor of S K S,
    s)`` is the step's own factorization."""
    from femshell.solve.stability import without_neutral_mode

    q, rho = without_neutral_mode(K, EquilibratedFactor(*cache), p)   # K⁻¹ = S (S K S)⁻¹ S
    if q is not None:
        log.debug("newton: step without a nearly neutral mode (eigenvalue %.2e)", rho)
    return q


def _environment(opts):
    """The shift rule and the reuse switch: the options', else the environment's."""
    shift_rule = opts.shift_rule
    if shift_rule is None:
        shift_rule = os.environ.get("FEMSHELL_SHIFT_RULE", "decade")
        if shift_rule not in ("decade", "ser"):
            raise OptionsError(f"NewtonOptions.shift_rule = {shift_rule!r} (from "
                               "FEMSHELL_SHIFT_RULE): must be one of 'decade', 'ser'")
    reuse = opts.reuse
    if reuse is None:
        reuse = os.environ.get("FEMSHELL_REUSE", "0") == "1"
    return shift_rule, reuse


_REDO = "redo"      # line_search: an inexact step's full length was rejected; solve directly


class _Descent:
    """One :func:`newton` solve in progress: the iterate ``y``, its gradient ``g``, ``energy``,
    scaled residual ``res``, the shift ``mu`` to start the next iteration from, the history."""

    def __init__(self, problem, y0, opts, reuse_cache):
        self.problem, self.opts = problem, opts
        self.shift_rule, self.reuse = _environment(opts)
        self.y = np.array(y0, dtype=float)
        self.g = problem.gradient(self.y)
        self.energy = problem.energy(self.y)
        norm = np.linalg.norm(self.g)
        self.ref = getattr(problem, "residual_scale", None) or max(1.0, float(norm))
        self.res = norm / self.ref
        self.history = []
        self.mu, self.t0 = 0.0, time.perf_counter()
        self.flat_tol = opts.energy_round_off        # relative energy round-off
        self.flat_steps = 0
        self.inexact = opts.linear == "inexact"
        if self.inexact:        # the kept factor and its own solver (slots), across steps
            self.preconditioner = preconditioner(self.y.size, getattr(problem, "model", None),
                                                 opts.factor_precision)
            self.solver = self.preconditioner.solver
        else:
            self.solver = shared_solver(symmetric=True, n=self.y.size)   # one analysis per size
        self.krylov = 0
        self.forcing = self.eta = self.res_previous = None
        self.direct_until_full = False
        self.cache = reuse_cache if reuse_cache is not None else {}
        if self.cache.get("n") != self.y.size:
            self.cache.clear()
        self.factorizations = self.reused = 0
        self.chording = opts.chord_contraction > 0 and not self.inexact and not self.reuse
        self.kept, self.last_step, self.chord_steps, self.chord_rate = None, np.inf, 0, None
        self.record(0, 0.0)

    def record(self, k, alpha, chord=False):
        self.history.append(dict(iteration=k, residual=self.res, energy=self.energy, step=alpha,
                                 shift=self.mu, chord=chord, wall_s=time.perf_counter() - self.t0))
        log.debug("newton %3d  residual %.3e  energy %.12g  step %.3g  shift %.1e%s",
                  k, self.res, self.energy, alpha, self.mu, "  (chord)" if chord else "")

    def release(self):
        """Free the kept factorization (its PARDISO slot, for the next one)."""
        if self.kept is not None:
            self.kept[0].free()
            self.kept = None

    def chord(self):
        """The chord step ``-K_j⁻¹ g`` on the kept factorization of an earlier unshifted
        iteration ``j``, as the line search's point at full length, where it descends (Armijo,
        or flat to round-off), is no longer than the step before and cuts the scaled residual to
        ``chord_contraction`` of this one, and where the chain's last rate reaches ``rtol`` in at
        most ``chord_run`` more such steps; else None, and the factor is freed.  Why: near
        convergence the tangent barely changes, and at 400k dofs a solve costs ~1/15 of a
        factorization, but a chord chain converges only linearly; the length bound keeps a
        nearly neutral mode of ``K_j`` (a pattern's rotation) from carrying the step away."""
        if self.kept is None:
            return None
        rate = self.chord_rate
        if rate is not None and np.log(self.opts.rtol / self.res) / np.log(rate) > \
                self.opts.chord_run:
            self.release()
            return None
        factor, s = self.kept
        p = -s * factor.solve(s * self.g)
        step = np.abs(p).max() / (1.0 + np.abs(self.y).max())
        slope = self.g @ p
        found = None
        if np.all(np.isfinite(p)) and slope < 0 and step <= self.last_step:
            y_try = self.y + p
            e_try = self.problem.energy(y_try)
            change, round_off = abs(e_try - self.energy), self.flat_tol * max(1.0, abs(self.energy))
            if np.isfinite(e_try) and (e_try <= self.energy + self.opts.armijo * slope
                                       or self.flat(change, -slope, round_off)):
                g_try = self.problem.gradient(y_try)
                r_try = np.linalg.norm(g_try) / self.ref
                if r_try <= self.opts.chord_contraction * self.res:
                    found = (1.0, y_try, e_try, g_try, step, slope)
                    self.chord_rate = max(r_try / self.res, 1e-16)
        if found is None:
            self.release()
        return found

    def fail(self, message, reason):
        return NewtonFailure(f"newton: {message}", self.y, self.history, reason=reason)

    def tangent_step(self, K, k, direct=False):
        """The step ``p`` from the tangent ``K``: an inexact (CG) or reused factorization's
        (GMRES) where that pays and not ``direct``, else a fresh, shifted one's; returns ``p``,
        whether the shift had to be raised, and the ``(factor, S)`` made (None for a reused
        step)."""
        opts = self.opts
        if self.inexact and not direct:
            p = self.inexact_step(K, k)
            if p is not None:
                return p, False, None
        elif self.reuse and self.mu == 0.0 and self.cache.get("factor") is not None:
            p = _reused_step(K, self.g, self.cache["factor"], opts.krylov_rtol, opts.max_krylov,
                             opts.krylov_check)
            if p is not None:
                self.reused += 1
                return p, False, None
        mu_tried = self.mu
        self.release()                          # the kept factor's slot for the new one
        if self.inexact:
            self.preconditioner.release()       # its slot for the new factor
            self.eta = None                     # an exact solve: no forcing to carry
        try:
            p, self.mu, factor = _shifted_step(self.solver, K, self.g, self.mu, opts.mu0,
                                               opts.mu_max, opts.shift_raise)
        except np.linalg.LinAlgError as err:
            raise self.fail(f"{err} at iteration {k}", "no-shift") from err
        self.factorizations += 1
        if self.inexact:
            self.preconditioner.keep(factor)
            if opts.factor_precision == "single":
                p = self.refined(K, p, k)
        elif self.reuse:
            self.cache.update(n=self.y.size, factor=factor if self.mu == 0.0 else None)
        elif self.chording and self.mu == 0.0:
            self.kept, self.chord_rate = factor, None
        return p, self.mu > mu_tried, factor

    def inexact_step(self, K, k, forcing=None, fresh=False):
        """``p`` solving ``(K + μ D) p = -g`` by CG preconditioned with the kept factorization,
        to the forcing term; None where that does not serve (no factor kept, a damped step
        still being mended, the neutral-mode rule's window, which needs this iterate's own
        factorization; negative curvature; more than ``krylov_max_iter`` iterations; no
        descent): the caller then refactorizes.  ``fresh``: the kept factor is this
        iteration's own (a single-precision step refined), to ``forcing``."""
        opts, kept = self.opts, self.preconditioner
        if not fresh and (kept.factor is None or self.direct_until_full or (
                k > opts.neutral_stop_after
                and self.res <= opts.neutral_try_above * opts.rtol_stagnation)):
            return None
        matvec = K.dot
        if self.mu > 0.0:                       # D = diag |K|, as the shift loop's
            d, mu = np.abs(K.diagonal()), self.mu
            d[d == 0.0] = 1.0
            matvec = lambda v: K @ v + mu * (d * v)
        p, iterations, status = preconditioned_cg(
            matvec, -self.g, kept.solve, self.forcing if forcing is None else forcing,
            opts.krylov_max_iter)
        self.krylov += iterations
        if status != "converged" or not np.all(np.isfinite(p)) or not self.g @ p < 0:
            log.debug("newton %d: CG %s after %d iterations: refactorizing", k, status,
                      iterations)
            return None
        if not fresh:
            self.eta = self.forcing
        return p

    def refined(self, K, p, k):
        """The step of a fresh single-precision factor (accurate to ~1e-4) solved again by CG
        in double, preconditioned by that factor, to the forcing term (measured: 3-5
        iterations to 1e-12); ``p`` itself where CG does not serve."""
        forcing = self.forcing if self.forcing is not None else self.opts.forcing_max
        q = self.inexact_step(K, k, forcing=forcing, fresh=True)
        return p if q is None else q

    def iterate(self, K, k, direct=False):
        """One iteration on the tangent ``K``: the step, the neutral-mode rule, the line search.
        Returns ``"neutral-mode"`` (stop), the line search's point, or None (no descent).  An
        unshifted inexact step whose full length the line search rejects is replaced by this
        iteration's direct step (its neutral-mode try needs the factorization), and the solve
        stays direct until a direct step is taken at full length; a shifted one backtracks."""
        opts = self.opts
        if self.inexact and not direct:
            self.forcing = forcing_term(self.res, self.res_previous, self.eta, opts)
            self.res_previous = self.res
        p, self.raised, factor = self.tangent_step(K, k, direct)
        step = np.abs(p).max() / (1.0 + np.abs(self.y).max())
        slope = self.g @ p
        if (k > opts.neutral_stop_after and self.mu == 0.0 and factor is not None
                and self.res <= opts.neutral_try_above * opts.rtol_stagnation
                and step > opts.stol and self.neutral_stop(K, factor, p, k)):
            return "neutral-mode"
        found = self.line_search(K, factor, p, step, slope, k,
                                 inexact=self.inexact and factor is None and self.mu == 0.0)
        if found is _REDO:
            self.direct_until_full = True
            return self.iterate(K, k, direct=True)
        if factor is not None and found is not None and found[0] == 1.0:
            self.direct_until_full = False
        return found

    def neutral_stop(self, K, factor, p, k):
        """The neutral-mode rule: True to stop (having taken the step without the mode where it
        lands at ``r <= rtol_stagnation``), when the energy still to gain without a nearly
        neutral mode is below the round-off of what the energy sums (its parts can be 10x |E|)."""
        opts, g = self.opts, self.g
        q = _without_neutral_mode(K, factor, p)
        if q is not None:
            log.debug("newton: decrement %.2e, without the nearly neutral mode %.2e",
                      -0.5 * (g @ p), -0.5 * (g @ q))
        scale = getattr(self.problem, "energy_scale", None)
        floor = self.flat_tol * max(1.0, abs(self.energy),
                                    scale(self.y) if scale is not None else 0.0)
        if q is None or not -0.5 * (g @ q) <= floor:
            return False
        y_q = self.y + q            # where the equilibrium is but for the mode
        e_q, g_q = self.problem.energy(y_q), self.problem.gradient(y_q)
        r_q = np.linalg.norm(g_q) / self.ref
        landed = r_q <= opts.rtol_stagnation and e_q <= self.energy + floor
        if landed:
            self.y, self.g, self.energy, self.res = y_q, g_q, e_q, r_q
            self.record(k, 1.0)
        if not (landed or self.res <= opts.rtol_stagnation):
            return False
        log.info("newton: stopped at residual %.2e after %d iterations: only a nearly neutral "
                 "mode is left to move along (the energy still to gain without it %.1e, below "
                 "its round-off %.1e)", self.res, len(self.history) - 1, -0.5 * (self.g @ q),
                 floor)
        return True

    def flat(self, change, gain, round_off):
        """The energy cannot tell this step from none: it changed by less than its round-off,
        or (unshifted) the quadratic model's ``gain`` is below that and the ``change`` within
        ``noise_ceiling`` of it -- round-off noise (the step is then taken on the residual)."""
        return change <= round_off or (self.mu == 0.0 and gain <= round_off
                                       and change <= self.opts.noise_ceiling * round_off)

    def line_search(self, K, factor, p, step, slope, k, inexact=False):
        """Backtrack along ``p`` (Armijo on the energy; by the residual where the energy is flat).

        A rejected full unshifted step is tried once without its nearly neutral mode (a wrinkle
        pattern's rotation may carry it far past where the energy is quadratic), then the step
        itself is backtracked.  Returns ``(alpha, y, energy, gradient, step, slope)`` of the
        accepted point, or None where no step descends above round-off at
        ``r <= rtol_stagnation`` (energy stagnation), or ``_REDO`` where an ``inexact`` step's
        full length is rejected; raises :class:`NewtonFailure` otherwise."""
        opts, y, energy = self.opts, self.y, self.energy
        alpha, full, dropped = 1.0, None, False
        while True:
            if alpha == 0.5 and self.mu == 0.0 and factor is not None and full is None:
                full = (p, step, slope)
                q = _without_neutral_mode(K, factor, p)
                if q is not None:
                    p, alpha, dropped = q, 1.0, True
                    step, slope = np.abs(q).max() / (1.0 + np.abs(y).max()), self.g @ q
            elif alpha == 0.5 and dropped:
                (p, step, slope), dropped = full, False
            y_try = y + alpha * p
            e_try = self.problem.energy(y_try)
            change, round_off = abs(e_try - energy), self.flat_tol * max(1.0, abs(energy))
            flat = self.flat(change, -alpha * slope, round_off)
            if not np.isfinite(e_try):       # NaN/Inf energy: never a candidate, backtrack
                if inexact:
                    return _REDO
                alpha *= 0.5
                if alpha < opts.min_alpha:
                    raise self.fail(f"the energy is not finite along the step at iteration {k} "
                                    f"(residual {self.res:.3e}); the load step is too large or "
                                    "the state unphysical: try a smaller step", "non-finite")
                continue
            if not flat and e_try <= energy + opts.armijo * alpha * slope:
                g_try = self.problem.gradient(y_try)
                if np.all(np.isfinite(g_try)):
                    return alpha, y_try, e_try, g_try, step, slope
            if flat:
                g_try = self.problem.gradient(y_try)
                gain = opts.neutral_step_gain if dropped else 1.0
                if np.linalg.norm(g_try) / self.ref < gain * self.res:
                    return alpha, y_try, e_try, g_try, step, slope
            if inexact:
                return _REDO
            alpha *= 0.5
            if alpha < opts.min_alpha:
                if self.mu == 0.0 and self.res <= opts.rtol_stagnation:
                    return None
                raise self.fail(f"line search failed at iteration {k} (residual "
                                f"{self.res:.3e}); try a smaller load step", "line-search")

    def accept(self, found, raised, k, chord=False):
        """Move to the line search's (or the ``chord`` step's) point, lower the shift (unless
        this iteration raised it: the lower one would be indefinite again), and return the
        stagnation rule that stops here, or None."""
        opts = self.opts
        alpha, y_try, e_try, g_try, step, slope = found
        decrement = -0.5 * slope    # the quadratic model's E(y) - E(y*): unshifted, the gap
        decrease = self.energy - e_try
        self.y, self.g, self.energy = y_try, g_try, e_try
        res_old, self.res = self.res, np.linalg.norm(g_try) / self.ref
        self.last_step = alpha * step
        self.chord_steps += chord
        self.record(k, alpha, chord)
        shift_used = mu = self.mu
        if not raised:
            mu = mu / opts.shift_lower if self.shift_rule == "decade" \
                else mu * min(opts.shift_raise, self.res / res_old)
            self.mu = mu if mu >= opts.mu_min else 0.0
        stagnating = shift_used == 0.0 and self.res <= opts.rtol_stagnation
        if stagnating and alpha == 1.0 and step <= opts.stol:
            return "step-stagnation"
        round_off = self.flat_tol * max(1.0, abs(self.energy))
        damped = stagnating and alpha < 1.0
        self.flat_steps = self.flat_steps + 1 if damped and decrease <= round_off else 0
        if damped and decrement <= round_off:
            return "energy-decrement"
        if damped and self.flat_steps >= opts.flat_steps_stop:
            return "flat-steps"
        return None


def newton(problem, y0, *, options=None, reuse_cache=None, **fields):
    r"""Minimize ``problem.energy`` from ``y0`` by damped, regularized Newton.

    Parameters
    ----------
    problem : object
        With ``energy(y) -> float``, ``gradient(y) -> (m,)``, ``hessian(y) -> sparse (m, m)``;
        optionally ``residual_scale`` (float), the reference norm ``R_ref``, and
        ``energy_scale(y)``, the size of the energy's parts (for the neutral-mode rule).
    y0 : ndarray, shape (m,)
        Initial free unknowns.
    options : femshell.options.NewtonOptions, optional
        The tuning rules (default: ``NewtonOptions()``).
    reuse_cache : dict, optional
        Shared across calls (e.g. the steps of a path) with ``reuse``: the factorization is
        kept in it under ``"factor"`` so that the next solve can start from it.
    **fields
        Fields of :class:`~femshell.options.NewtonOptions` replacing ``options``' (``rtol``,
        ``max_iter``, ``rtol_stagnation``, ``shift_rule``, ...).

    Returns
    -------
    NewtonResult
        With the ``stop_reason`` (module docstring).

    Raises
    ------
    NewtonFailure
        After ``max_iter`` steps, a failed line search or no positive-definite shift, with the
        last state, the history and the reason.
    """
    opts = newton_options(options, **fields)
    run = _Descent(problem, y0, opts, reuse_cache)
    reason = None
    try:
        for k in range(1, opts.max_iter + 1):
            if run.res <= opts.rtol:
                break
            # (a step's factor is kept into the next iteration only for its chord step, and
            # freed before any other is made: three alive at once overflow the shared
            # analysis' two slots -- a new analysis)
            found = run.chord()
            if found is not None:
                reason = run.accept(found, False, k, chord=True)
            else:
                found = run.iterate(problem.hessian(run.y), k)
                if found == "neutral-mode":
                    reason = "neutral-mode"
                    break
                reason = "no-descent" if found is None else run.accept(found, run.raised, k)
            if reason is not None:
                break
        else:
            if not run.res <= opts.rtol:                  # (NaN fails this too)
                raise run.fail(f"no convergence in {opts.max_iter} iterations (scaled "
                               f"residual {run.res:.3e} > rtol {opts.rtol:g})", "max-iter")
    finally:
        run.release()
    if reason not in (None, "neutral-mode", "step-stagnation") and not run.res <= opts.rtol:
        log.info("newton: stopped at residual %.2e (rtol %g): the energy is stationary to its "
                 "round-off along the damped step", run.res, opts.rtol)
    log.debug("newton: %d factorizations, %d reused-factor (GMRES) steps, %d CG iterations, "
              "%d chord steps", run.factorizations, run.reused, run.krylov, run.chord_steps)
    return NewtonResult(state=run.y, iterations=len(run.history) - 1, residual=run.res,
                        energy=run.energy, history=run.history,
                        factorizations=run.factorizations, krylov=run.krylov,
                        chord_steps=run.chord_steps,
                        stop_reason="converged" if reason is None or run.res <= opts.rtol
                        else reason)
