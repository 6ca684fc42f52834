"""Loading paths: pressurize the clamped cap (indentation follows).

The paper's protocol is "pressurize, then indent": the unstressed cap is inflated from zero to the
full pressure, then the indenter moves by ``delta`` relative to the inflated state.
"""

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from femshell.fem.model import EquilibriumProblem
from femshell.solve.newton import RTOL_STAGNATION, NewtonFailure, newton

__all__ = ["PressurizedState", "pressurize", "PathFailure", "indenter_dofs", "indent"]

log = logging.getLogger(__name__)


@dataclass
class PressurizedState:
    """Outcome of :func:`pressurize`.

    Attributes
    ----------
    state : ndarray, shape (n_dofs,)
        Global state ``x = [U ; W]`` at full pressure.
    free : ndarray, shape (m,)
        Its free unknowns ``y`` under the constraints used.
    steps : list of dict
        One record per load step: ``load_factor, energy, newton_iterations, residual, wall_s``.
    """

    state: np.ndarray
    free: np.ndarray
    steps: list = field(default_factory=list)


def pressurize(model, constraints, pressure_steps=2, y0=None, on_step=None, **newton_options):
    r"""Inflate the unstressed clamped cap from zero load to the full pressure.

    The load factor ``λ`` on the pressure work ``∫ W`` ramps ``1/n, 2/n, ..., 1``; each step is
    solved by damped Newton from the previous step's equilibrium.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    constraints : femshell.fem.model.Constraints
        Usually ``model.clamped_edge()``.
    pressure_steps : int or sequence of float, default 2
        Number of equal load steps, or the increasing load factors themselves (ending at 1).
        (Measured: one step from rest converges in 6 Newton iterations at tau = 188 and 1888 on
        a cap of radius 14.97; the default 2 is a margin.)
    y0 : ndarray, shape (m,), optional
        Initial free unknowns (default: the unstressed cap, ``y = 0``).
    on_step : callable, optional
        Called after each converged load step as ``on_step(record, x)`` (``x`` the global state),
        so that a caller can write each step as it completes.
    **newton_options
        Passed to :func:`femshell.solve.newton.newton` (``rtol``, ``max_iter``, ...).

    Returns
    -------
    PressurizedState

    Raises
    ------
    femshell.solve.newton.NewtonFailure
        If a load step does not converge.
    """
    if np.ndim(pressure_steps) == 0:
        n = int(pressure_steps)
        if n < 1:
            raise ValueError(f"pressure_steps={pressure_steps!r} must be >= 1 (or a list of load "
                             "factors ending at 1)")
        factors = np.arange(1, n + 1) / n
    else:
        factors = np.asarray(pressure_steps, dtype=float)
        if factors.size == 0 or np.any(np.diff(factors) <= 0) or factors[-1] != 1.0:
            raise ValueError(f"pressure_steps={list(factors)} must increase and end at 1.0")
    y = np.zeros(constraints.n_free) if y0 is None else np.array(y0, dtype=float)
    records = []
    for lam in factors:
        t0 = time.perf_counter()
        problem = EquilibriumProblem(model, constraints, load_factor=lam)
        result = newton(problem, y, **newton_options)
        y = result.state
        rec = dict(load_factor=float(lam), energy=result.energy,
                   newton_iterations=result.iterations, residual=result.residual,
                   wall_s=time.perf_counter() - t0)
        records.append(rec)
        if on_step is not None:
            on_step(rec, constraints.expand(y))
        log.info("pressurize: load %.4f  energy %.10g  newton %d  residual %.2e  %.2f s",
                 lam, rec["energy"], rec["newton_iterations"], rec["residual"], rec["wall_s"])
    return PressurizedState(state=constraints.expand(y), free=y, steps=records)


# --------------------------------------------------------------------------------------------
# Indentation
# --------------------------------------------------------------------------------------------


class PathFailure(RuntimeError):
    """The continuation cannot go on (step below ``min_step``); carries the last converged state."""

    def __init__(self, message, state, delta):
        super().__init__(message)
        self.state = state
        self.delta = delta


def indenter_dofs(model, kind="point", punch_radius=None):
    r"""Global dofs the indenter prescribes and the shift direction ``s`` of their values.

    Point: the ``W`` value at the pole vertex (the slope there stays free; it vanishes by
    symmetry).  Flat punch of radius ``a``: the deflection dofs of the punch disk -- vertex
    values, Morley's edge normal derivatives, Argyris' vertex gradients and Hessians and edge
    normal derivatives; at the rim only value and slope (the curvature jumps at a contact edge)
    -- so that under a rigid flat punch the shell keeps the shape of the pressurized state,
    shifted by ``-δ``: ``W = W_p - δ``, ``∇W = ∇W_p`` on ``ρ <= a``, as the 1D solver imposes.  The mesh has a ring at exactly ``a``,
    so the punch is a union of whole elements.  ``U`` stays free (frictionless contact).

    Returns
    -------
    dofs : ndarray of int
        Global indices into the state ``x``.
    s : ndarray, shape (n_dofs,)
        1 on the prescribed value dofs, 0 elsewhere: the prescribed values are ``x_p - δ s``.
    """
    from femshell.fem.mesh import pole_vertex, punch_vertices

    if kind == "point":
        vertices = np.atleast_1d(pole_vertex(model.mesh))
        dofs = model.vertex_deflection_dofs(vertices)
        values = dofs
    elif kind == "flat":
        if not punch_radius or punch_radius <= 0:
            raise ValueError(f"punch_radius={punch_radius!r}: a flat punch needs a radius > 0")
        basis, mesh = model.deflection_basis, model.mesh
        vertices = punch_vertices(mesh, punch_radius)
        r = np.linalg.norm(mesh.p[:, vertices], axis=0)
        on_rim = r >= punch_radius * (1 - 1e-9)
        interior, rim = vertices[~on_rim], vertices[on_rim]
        midpoints = 0.5 * (mesh.p[:, mesh.facets[0]] + mesh.p[:, mesh.facets[1]])
        facets = np.flatnonzero(np.linalg.norm(midpoints, axis=0) < punch_radius * (1 + 1e-9))
        # at the rim the shell is C1 but its curvature jumps (contact edge): the rim vertices
        # keep value and slope (Argyris: u, u_x, u_y), not the Hessian, which would lock
        dofs = model.n_inplane + np.concatenate([
            basis.nodal_dofs[:, interior].ravel(), basis.nodal_dofs[:3, rim].ravel(),
            basis.facet_dofs[:, facets].ravel()])
        values = model.vertex_deflection_dofs(vertices)
    else:
        raise ValueError(f"indenter kind {kind!r} is not 'point' or 'flat'")
    s = np.zeros(model.n_dofs)
    s[values] = 1.0
    return dofs, s


def tangent_predictor(model, constraints, x, tangent=None, neutral=False):
    r"""Linear response of the equilibrium ``x`` to new prescribed values.

    With ``R(x) = 0``, the admissible state ``x_g = x_D + Z y(x)`` (new prescribed values, old free
    unknowns) has the linearized residual ``K (x_g - x)``; the predictor is
    ``x_g + Z dy`` with ``(Zᵀ K Z) dy = -Zᵀ K (x_g - x)`` (the Euler step of the path).  Starting the
    first indentation step from the pressurized state this way avoids a spike at the indenter
    that the damped Newton would have to smooth out over many short steps.

    Parameters
    ----------
    model, constraints
        ``constraints`` prescribe the new values (its ``Z`` that of ``x``'s constraints).
    x : ndarray, shape (n_dofs,)
        The converged state.
    tangent : tuple ``(K, K_y, factor)``, optional
        The tangent at ``x``, its reduction and a factorization of that, already made (a
        stability check's): then the predictor costs one solve.
    neutral : bool, default False
        Remove from ``dy`` its component along a nearly neutral mode of ``K_y``
        (:func:`femshell.solve.stability.without_neutral_mode`: a wrinkle pattern's rotation).
        Measured on the default scene's wrinkled steps 4 -> 4.51 -> 5: from this predictor 7
        Newton iterations each, from the secant 10 and 16.
    """
    from femshell.solve.linalg import factorize

    K, K_y, factor = tangent if tangent is not None else (model.tangent(x), None, None)
    x_g = constraints.expand(constraints.restrict(x))
    rhs = -constraints.reduce_vector(K @ (x_g - x))
    if factor is None:
        K_y = model.reduce_tangent(K, constraints)
        try:
            factor = factorize(K_y)
        except np.linalg.LinAlgError:
            # a wrinkled state's tangent is (nearly) singular: rotating the pattern costs no
            # energy.  A small Levenberg-Marquardt shift (1e-8 diag K) pins that zero mode.
            factor = factorize((K_y + 1e-8 * sp.diags(np.abs(K_y.diagonal()))).tocsr())
    dy = factor.solve(rhs)
    if neutral:
        from femshell.solve.stability import without_neutral_mode

        q, _ = without_neutral_mode(K_y, factor, dy)
        dy = dy if q is None else q
    return x_g + constraints.Z @ dy


#: A step that converged in at most this many Newton iterations is followed by a 1.5x longer one.
#: On the wrinkled branch short steps still cost 5 (benchmarks/bench_wrinkled_steps.py, default cap
#: at delta = 6.376: h = 0.125 -> 5 iterations, 56 factorizations per unit delta; h = 0.25 -> 8, 40),
#: so after a pattern change the steps stay short (paper-tau188-d15: 0.08-0.13 from delta = 10.85 on,
#: most at 5 iterations).  5 instead of 4, measured on that run from delta = 11.26 to 15: 17 steps,
#: 125 Newton iterations, 142 factorizations instead of 27, 144, 171 -- but it ended in another
#: wrinkled minimum (energy 97.111 against 91.653, force 29.337 against 28.961 at delta = 15): the
#: step length picks the branch, so 4 stays until the two states are understood.  A step stopped on
#: round-off stagnation counts its settled iterations (:meth:`femshell.solve.newton.NewtonResult.settled`):
#: paper-tau944-d5 past delta = 3.82 settled after 1-2 iterations and crawled 6-8 more at residuals of
#: 2-8e-7 to the stagnation stop, so counted by all of them its step stayed at 0.0124 (0.0124 per
#: 155 s); counted by the settled ones it grew to 0.094 by delta = 4.06, and 3.890 -> 4.364 took 9
#: steps, 1885 s (0.25 per 1000 s against 0.08), a minimum at every step.
FAST_ITERATIONS = 4

#: With a follower, a step's first attempt gives up after this many Newton iterations (the scene's
#: [solver] max_iter, 100 in the paper scenes, still bounds the retries from the same state and the
#: follower's own slides off saddles).  Measured: the longest converged wrinkled steps took 31
#: (paper-tau188-d33 at delta = 5.51) and 32 with a kick (paper-tau944-d5 at 2.93); a step that
#: had not converged by 40 did not by 100 either (paper-tau944-d5, 3.27 -> 3.5: residual 7.2e-5
#: after 100 iterations, 24 min at 1.3M dofs, then halved) -- the 60 iterations past 40 are saved.
STEP_MAX_ITERATIONS = 40


def indent(model, constraints, pressurized_state, depths, kind="point", punch_radius=None,
           initial_step=0.25, min_step=1e-4, max_step=1.0, start=None, on_step=None,
           follower=None, on_pending=None, **newton_options):
    r"""Indent the pressurized cap by ``δ`` in adaptive steps, saving the states at ``depths``.

    Each step prescribes the indenter's ``W`` values ``x_p - δ s`` (``x_p`` the pressurized state),
    predicts the new state by the secant through the last two converged states, and solves by damped
    Newton. The step grows by 1.5x after a fast convergence (at most :data:`FAST_ITERATIONS` Newton
    iterations), shrinks by 0.7x after a slow one (> 10), and halves on a failure (a step stopped on
    round-off stagnation counts the iterations until its residual stayed below ``rtol_stagnation``,
    :meth:`femshell.solve.newton.NewtonResult.settled`); below ``min_step`` the path stops with
    :class:`PathFailure`. With a ``follower``, a step's first attempt stops after
    :data:`STEP_MAX_ITERATIONS` iterations and the retries from the same state get ``max_iter``.
    Each target depth is landed on exactly.

    Parameters
    ----------
    model, constraints
        The shell and its clamped-edge constraints.
    pressurized_state : ndarray, shape (n_dofs,)
        Equilibrium at full pressure, ``δ = 0``.
    depths : sequence of float
        Increasing indentation depths ``δ`` at which results are saved.
    kind, punch_radius
        Indenter (see :func:`indenter_dofs`).
    initial_step, min_step, max_step : float
        Step control in ``δ``.
    start : dict, optional
        Resume point: ``{"delta", "state", "previous_delta", "previous_state", "step"}``, and
        ``"pending"``: the last ``on_pending`` record from that state.
    on_step : callable, optional
        Called after each converged step as ``on_step(record, x)`` with the record
        (``stage, delta, force, energy, newton_iterations, settled_iterations, residual, wall_s,
        saved, next_step``;
        after failed attempts also ``failed_attempts`` and their ``failed_wall_s``, which
        ``wall_s`` -- the converged attempt's -- leaves out).
    follower : object, optional
        Follows the path past instabilities (:class:`femshell.wrinkling.BranchFollower`): its
        ``solve(cons, guess, retry=False, **newton_options)`` returns ``(x, iterations, residual,
        energy, settled)`` for each step, instead of damped Newton (``retry``: the attempt is a
        retry from the same state after a capped first attempt failed; ``settled``:
        :meth:`femshell.solve.newton.NewtonResult.settled`), and ``after_step(cons, delta, x)`` returns
        the state to keep -- ``x`` itself, or the minimum reached from it after perturbing a saddle
        -- and the columns it adds to the record (its ``energy`` and ``extra_iterations`` update the
        step's). After a perturbed step the next predictor is the tangent one (a secant through a
        branch switch would extrapolate the jump), unless its optional ``predict(delta_new, delta,
        x, cons)`` returns a predictor (None: the path's own).  A retry's ``solve`` also gets
        ``on_chunk(x, done, start_energy)`` (its checkpoints) and ``resume`` (see ``on_pending``).
    on_pending : callable, optional
        Work since the last converged step, for a resumed run not to lose it: called as
        ``on_pending(record)`` after a failed attempt (``record``: ``delta`` it started from, the
        halved ``step``, ``retry``: the next attempt is a retry, ``state``: its predictor when a
        failed slide left one (:attr:`femshell.wrinkling.BranchFollower.carried`), else None,
        ``failed_attempts``, ``failed_wall_s``) and at each checkpoint of a retry (also
        ``target``, the attempt's depth, ``state`` and ``done``, ``start_energy``: the
        slide's, ``attempt_s``: its time so far), and at each checkpoint of the follower's
        escape from a converged step's saddle (``after_step(..., on_chunk=)``: ``target``,
        ``step_state``, the step's solution, ``escape``: the follower's checkpoint with
        ``newton``, the step's ``iterations, residual, energy, settled``, and its arrays
        ``state``, ``kept_state``).  With ``start["pending"]`` = that record the path continues
        there (an escape's step is not solved again: ``after_step(..., resume=)``): the same
        attempts follow as without the interruption.

    Returns
    -------
    list of (record, x)
        The saved steps.
    """
    depths = [float(d) for d in depths]
    if any(b <= a for a, b in zip(depths, depths[1:])) or (depths and depths[0] <= 0):
        raise ValueError(f"depths={depths} must be positive and strictly increasing")
    dofs, s = indenter_dofs(model, kind, punch_radius)
    x_p = np.asarray(pressurized_state, dtype=float)
    base, shift = x_p[dofs], s[dofs]

    prescribed = constraints.with_prescribed(dofs, base)   # one Z for the whole path

    def admissible(delta):
        return prescribed.with_values(dofs, base - delta * shift)

    delta, x, step = 0.0, x_p, float(initial_step)
    prev = None  # (delta, x) of the step before
    if start is not None:
        delta, x, step = float(start["delta"]), start["state"], float(start["step"])
        if start.get("previous_state") is not None:
            prev = (float(start["previous_delta"]), start["previous_state"])
    targets = [d for d in depths if d > delta + 1e-12]
    saved = []
    predict = getattr(follower, "predict", None)
    capped = follower is not None and newton_options.get("max_iter", 50) > STEP_MAX_ITERATIONS
    retry_from = None                         # a capped attempt failed from this depth
    failed, failed_s = 0, 0.0                 # failed attempts since the last converged step
    pending = None if start is None else start.get("pending")
    if pending is not None:                   # resumed after a failed attempt / in a retry
        step, failed, failed_s = float(pending["step"]), int(pending["failed_attempts"]), \
            float(pending["failed_wall_s"])
        retry_from = delta if pending["retry"] else None
        log.info("resume: %s from delta = %g after %d failed attempt(s)%s",
                 "a retry" if pending["retry"] else "the halved step", delta, failed,
                 f", {int(pending['done'])} iterations into its slide" if pending.get("done")
                 else "")
    while targets:
        target = targets[0]
        d_new = min(delta + step, target)
        if target - d_new < 0.5 * step:       # do not leave a sliver before the target
            d_new = target
        resume, spent, escape = None, 0.0, None
        if pending is not None and pending.get("target") is not None:
            d_new = float(pending["target"])   # (not recomputed: the same float)
            spent = float(pending["attempt_s"])
            if pending.get("escape") is not None:   # the step converged; its saddle's escape ran
                escape = dict(pending["escape"], state=pending["state"],
                              kept_state=pending.get("kept_state"),
                              step_state=pending["step_state"])
            else:
                resume = dict(done=int(pending["done"]),
                              start_energy=float(pending["start_energy"]))
        cons = admissible(d_new)
        if escape is not None:
            guess = escape["step_state"]        # (not solved again)
        elif pending is not None and pending.get("state") is not None:
            guess = pending["state"]           # a checkpoint, or a failed slide's last state
        else:
            # the follower's predictor (near-threshold normal form), else the path's own
            guess = None if predict is None else predict(d_new, delta, x, cons)
        if guess is None and prev is None:     # tangent predictor from the converged state
            guess = tangent_predictor(model, cons, x)
        elif guess is None:                    # secant predictor in the global state
            guess = x + (x - prev[1]) * (d_new - delta) / (delta - prev[0])
        pending = None
        t0 = time.perf_counter() - spent       # (a resumed attempt: its time before, too)
        options = newton_options
        retry = capped and retry_from == delta   # the same state again, after a capped failure
        if capped and not retry:
            options = dict(newton_options, max_iter=STEP_MAX_ITERATIONS)
        if retry and resume is not None:
            options = dict(options, resume=resume)
        if retry and on_pending is not None:
            def checkpoint(xc, done, e0, delta=delta, step=step, d_new=d_new, t0=t0,
                           failed=failed, failed_s=failed_s):
                on_pending(dict(delta=delta, step=step, retry=True, target=d_new, state=xc,
                                done=done, start_energy=e0, attempt_s=time.perf_counter() - t0,
                                failed_attempts=failed, failed_wall_s=failed_s))

            options = dict(options, on_chunk=checkpoint)
        try:
            if escape is not None:             # solved before the interruption
                x_new = escape["step_state"]
                iterations, residual, energy, settled = (escape["newton"][k] for k in (
                    "iterations", "residual", "energy", "settled"))
            elif follower is None:
                result = newton(EquilibriumProblem(model, cons), cons.restrict(guess),
                                **newton_options)
                x_new, iterations = cons.expand(result.state), result.iterations
                residual, energy = result.residual, result.energy
                settled = result.settled(newton_options.get("rtol_stagnation", RTOL_STAGNATION))
            else:
                x_new, iterations, residual, energy, settled = follower.solve(
                    cons, guess, retry=retry, **options)
        except NewtonFailure as err:
            failed, failed_s = failed + 1, failed_s + time.perf_counter() - t0
            if capped and not retry:
                retry_from = delta             # the retries get the full max_iter
            step = 0.5 * (d_new - delta)
            log.warning("indent: step to delta = %.6g failed (%s); halving the step to %.3g",
                        d_new, err, step)
            if on_pending is not None:
                on_pending(dict(delta=delta, step=step, retry=retry_from == delta,
                                state=getattr(follower, "carried", None), failed_attempts=failed,
                                failed_wall_s=failed_s))
            if step < min_step:
                raise PathFailure(
                    f"indentation stopped at delta = {delta:.6g}: the step to {d_new:.6g} did not "
                    f"converge and the step {step:.3g} fell below min_step = {min_step:g}; every "
                    "converged step is saved. Try a smaller [solver] min_step or initial_step, "
                    "more [solver] max_iter, or a finer mesh", state=x, delta=delta) from err
            continue
        extra, kicked, switched = {}, False, None
        if follower is not None:
            kw = {} if escape is None else dict(resume=escape)
            if on_pending is not None:
                def escape_checkpoint(chunk, delta=delta, step=step, d_new=d_new, t0=t0,
                                      failed=failed, failed_s=failed_s, x_step=x_new,
                                      solved=dict(iterations=iterations, residual=residual,
                                                  energy=energy, settled=settled)):
                    chunk = dict(chunk)
                    on_pending(dict(delta=delta, step=step, retry=False, target=d_new,
                                    state=chunk.pop("state"), kept_state=chunk.pop("kept_state"),
                                    step_state=x_step, escape=dict(chunk, newton=solved),
                                    attempt_s=time.perf_counter() - t0, failed_attempts=failed,
                                    failed_wall_s=failed_s))

                kw["on_chunk"] = escape_checkpoint
            x_kept, extra = follower.after_step(cons, d_new, x_new, **kw)
            kicked = x_kept is not x_new
            x_new = x_kept
            energy = extra.pop("energy", energy)
            iterations_total = iterations + extra.pop("extra_iterations", 0)
            switched = extra.pop("switched_delta", None)
            if switched is not None:   # the follower left the branch at a shallower depth
                switched_from, d_new = d_new, switched
        else:
            iterations_total = iterations
        record = dict(stage="indent", delta=d_new, force=model.reaction_force(x_new, s),
                      energy=energy, newton_iterations=iterations_total,
                      settled_iterations=settled, residual=residual,
                      wall_s=time.perf_counter() - t0, saved=d_new == target, **extra)
        if failed:                     # their time is not in wall_s (the converged attempt's)
            record.update(failed_attempts=failed, failed_wall_s=failed_s)
            failed, failed_s = 0, 0.0
        # a step stopped on round-off stagnation is timed by the iterations it took to get there
        cost = iterations if residual <= newton_options.get("rtol", 1e-9) else settled
        grown = cost <= FAST_ITERATIONS
        slow = cost > 10
        taken = d_new - delta
        next_step = min(max_step, 1.5 * taken) if grown else (0.7 * taken if slow else taken)
        step = max(next_step if d_new != target else max(step, next_step), min_step)
        if switched is not None:       # short steps while the wrinkles grow from ~0
            step = max(min(initial_step, max(0.25 * (switched_from - switched),
                                             0.1 * initial_step)), min_step)
        record["next_step"] = step
        prev, delta, x = (None if kicked else (delta, x)), d_new, x_new
        log.info("indent: delta %.5g  force %.8g  newton %d  residual %.1e  %.2f s%s",
                 delta, record["force"], record["newton_iterations"], record["residual"],
                 record["wall_s"], "  (saved)" if record["saved"] else "")
        if on_step is not None:
            on_step(record, x)
        if record["saved"]:
            saved.append((record, x))
            targets.pop(0)
    return saved
