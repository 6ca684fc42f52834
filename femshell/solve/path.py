"""Loading paths: pressurize the clamped cap (indentation follows).

The paper's protocol is "pressurize, then indent": the unstressed cap is inflated from zero to the
full pressure, then the indenter moves by ``delta`` relative to the inflated state.
"""

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from femshell.fem.model import EquilibriumProblem
from femshell.options import NewtonOptions, StepControl
from femshell.solve.newton import NewtonFailure, newton
from femshell.solve.newton import newton_options as newton_options_of
from femshell.solve.pending import PendingAttempt

__all__ = ["PathFailure", "PendingAttempt", "PressurizedState", "indent", "indenter_dofs",
           "next_step", "pressurize", "step_control", "tangent_predictor"]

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
        (One step from rest converges in a few iterations; the default 2 is a margin.)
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
    shifted by ``-δ``: ``W = W_p - δ``, ``∇W = ∇W_p`` on ``ρ <= a``, as the 1D solver imposes.
    The mesh has a ring at exactly ``a``, so the punch is a union of whole elements.  ``U`` stays free (frictionless contact).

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
    ``x_g + Z dy`` with ``(Zᵀ K Z) dy = -Zᵀ K (x_g - x)`` (the Euler step of the path).  Starting
    the first indentation step from the pressurized state this way avoids a spike at the
    indenter that the damped Newton would have to smooth out over many short steps.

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
        (:func:`femshell.solve.stability.without_neutral_mode`: a wrinkle pattern's rotation),
        which would carry the predictor far past where the state is linear in ``δ``.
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


_CONTROL = StepControl()
_NEWTON_FIELDS = {f.name for f in dataclasses.fields(NewtonOptions)}
#: :attr:`femshell.options.StepControl.fast_iterations`'s default
FAST_ITERATIONS = _CONTROL.fast_iterations
#: :attr:`femshell.options.StepControl.first_attempt_max_iter`'s default
STEP_MAX_ITERATIONS = _CONTROL.first_attempt_max_iter


def next_step(taken, planned, iterations, settled, converged, on_target, control,
              switched_back=None):
    r"""The step length after a converged step, from what the step cost.

    Parameters
    ----------
    taken : float
        The step just taken in ``δ``.
    planned : float
        The step that was planned (``taken`` may be shorter: it landed on a target depth).
    iterations, settled : int
        Its Newton iterations, and those until its residual stayed below ``rtol_stagnation``
        (:meth:`femshell.solve.newton.NewtonResult.settled`).
    converged : bool
        Its residual reached ``rtol``: then it costs ``iterations``, else (a step stopped on
        round-off stagnation) ``settled`` -- the rest only wandered at the round-off floor.
    on_target : bool
        It landed on a target depth: the next step keeps at least ``planned``.
    control : femshell.options.StepControl
    switched_back : float, optional
        How far the follower went back to leave the branch (a branch switch): the next step is
        then short, ``switch_fraction`` of that, in ``[switch_floor, 1] x initial_step``, while
        the wrinkles grow from ~0.

    Returns
    -------
    float
        ``growth x taken`` (at most ``max_step``) after a fast step (cost <= ``fast_iterations``),
        ``shrink x taken`` after a slow one (cost > ``slow_iterations``), else ``taken``; at
        least ``min_step``.
    """
    cost = iterations if converged else settled
    if cost <= control.fast_iterations:
        step = min(control.max_step, control.growth * taken)
    else:
        step = control.shrink * taken if cost > control.slow_iterations else taken
    step = max(step if not on_target else max(planned, step), control.min_step)
    if switched_back is not None:
        step = max(min(control.initial_step, max(control.switch_fraction * switched_back,
                                                 control.switch_floor * control.initial_step)),
                   control.min_step)
    return step


def step_control(control=None, initial_step=None, min_step=None, max_step=None) -> StepControl:
    """``control`` (default :class:`~femshell.options.StepControl`) with the step lengths given
    replaced."""
    given = dict(initial_step=initial_step, min_step=min_step, max_step=max_step)
    given = {k: float(v) for k, v in given.items() if v is not None}
    control = _CONTROL if control is None else control
    return dataclasses.replace(control, **given) if given else control


def _resume_point(start):
    """Where ``indent``'s ``start`` record resumes: ``(delta, x, step, prev, pending, path)`` --
    the converged depth and state, the next step, the ``(delta, x)`` before (None: the next
    predictor is the tangent one), the :class:`PendingAttempt` since then (or None), and the
    path's count of failed attempts since then (``retry_from``: the depth whose capped first
    attempt failed)."""
    delta, x, step = float(start["delta"]), start["state"], float(start["step"])
    prev = None
    if start.get("previous_state") is not None:
        prev = (float(start["previous_delta"]), start["previous_state"])
    pending = start.get("pending")
    path = dict(retry_from=None, failed=0, failed_s=0.0)
    if pending is None:
        return delta, x, step, prev, None, path
    pending = PendingAttempt.from_record(pending)   # resumed after a failed attempt / in a retry
    path.update(failed=pending.failed_attempts, failed_s=pending.failed_wall_s,
                retry_from=delta if pending.retry else None)
    log.info("resume: %s from delta = %g after %d failed attempt(s)%s",
             "a retry" if pending.retry else "the halved step", delta, pending.failed_attempts,
             f", {pending.done} iterations into its slide" if pending.done else "")
    return delta, x, pending.step, prev, pending, path


@dataclass
class _Attempt:
    """One attempt at a step from the converged ``delta`` to ``d_new``: its planned ``step``,
    the failed attempts before it (``failed``, ``failed_s``), and when it resumes an
    interrupted one, the slide's ``resume`` or the escape's checkpoint ``escape``."""

    delta: float
    step: float
    d_new: float
    failed: int
    failed_s: float
    spent: float = 0.0
    resume: dict | None = None
    escape: dict | None = None
    t0: float = 0.0
    retry: bool = False

    def pending(self, **fields) -> PendingAttempt:
        """The pending record of this attempt (``fields``: the checkpoint's)."""
        return PendingAttempt(delta=self.delta, step=self.step, failed_attempts=self.failed,
                              failed_wall_s=self.failed_s, **fields)


def _planned(delta, step, target, pending, control):
    """The attempt from ``delta`` by ``step`` towards ``target`` (not leaving a sliver before
    it), or the interrupted one ``pending`` records (its target: the same float)."""
    d_new = min(delta + step, target)
    if target - d_new < control.sliver * step:       # do not leave a sliver before the target
        d_new = target
    attempt = _Attempt(delta, step, d_new, 0, 0.0)
    if pending is not None and pending.target is not None:
        attempt.d_new, attempt.spent = float(pending.target), float(pending.attempt_s)
        if pending.escape is not None:   # the step converged; its saddle's escape ran
            attempt.escape = dict(pending.escape, state=pending.state,
                                  kept_state=pending.kept_state, step_state=pending.step_state)
        else:
            attempt.resume = dict(done=int(pending.done),
                                  start_energy=float(pending.start_energy))
    return attempt


def _predictor(model, cons, attempt, x, prev, pending, predict):
    """The attempt's initial guess: an escape's solved step, a pending state (a checkpoint, a
    failed slide's last state), the follower's ``predict`` (near-threshold normal form), else
    the tangent predictor from the converged state ``x`` when there is no ``prev``-ious one,
    else the secant through the two."""
    if attempt.escape is not None:
        return attempt.escape["step_state"]       # (not solved again)
    if pending is not None and pending.state is not None:
        return pending.state
    d_new, delta = attempt.d_new, attempt.delta
    guess = None if predict is None else predict(d_new, delta, x, cons)
    if guess is None and prev is None:
        guess = tangent_predictor(model, cons, x)
    elif guess is None:
        guess = x + (x - prev[1]) * (d_new - delta) / (delta - prev[0])
    return guess


def _attempt_options(newton_options, attempt, capped, control, on_pending):
    """The Newton options of an attempt: with a follower, a first attempt's ``max_iter`` capped
    at ``first_attempt_max_iter``; a retry gets the full ``max_iter``, its slide's ``resume``
    point and checkpoints (``on_chunk``: a retry's :class:`PendingAttempt`)."""
    options = newton_options
    if capped and not attempt.retry:
        options = dict(newton_options, max_iter=control.first_attempt_max_iter)
    if attempt.retry and attempt.resume is not None:
        options = dict(options, resume=attempt.resume)
    if attempt.retry and on_pending is not None:
        def checkpoint(xc, done, e0):
            on_pending(attempt.pending(retry=True, target=attempt.d_new, state=xc, done=done,
                                       start_energy=e0,
                                       attempt_s=time.perf_counter() - attempt.t0))

        options = dict(options, on_chunk=checkpoint)
    return options


def _solved(model, cons, guess, attempt, follower, options, newton_options, opts):
    """Solve the attempt: ``(x, iterations, residual, energy, settled, stop_reason)``, by the
    follower (``stop_reason`` if its ``solve`` returns one, else None), by damped Newton, or --
    for an interrupted escape -- from the numbers of the solve before the interruption."""
    if attempt.escape is not None:
        solved = attempt.escape["newton"]
        return (attempt.escape["step_state"], *(solved[k] for k in (
            "iterations", "residual", "energy", "settled")), solved.get("stop_reason"))
    if follower is not None:
        out = tuple(follower.solve(cons, guess, retry=attempt.retry, **options))
        return out if len(out) == 6 else (*out, None)
    result = newton(EquilibriumProblem(model, cons), cons.restrict(guess), **newton_options)
    return (cons.expand(result.state), result.iterations, result.residual, result.energy,
            result.settled(opts.rtol_stagnation), result.stop_reason)


def _followed(follower, cons, attempt, solved, on_pending):
    """The follower's ``after_step`` on the attempt's solution: ``(x_kept, columns, kicked,
    energy, iterations, switched)`` -- the state to keep, the record's columns, whether a
    saddle was perturbed, the step's energy and iterations with the escape's, the depth of a
    branch switch (or None).  Its escape checkpoints go to ``on_pending``."""
    x_new, iterations, residual, energy, settled, stop_reason = solved
    kw = {} if attempt.escape is None else dict(resume=attempt.escape)
    if on_pending is not None:
        newton_numbers = dict(iterations=iterations, residual=residual, energy=energy,
                              settled=settled, stop_reason=stop_reason)

        def escape_checkpoint(chunk):
            chunk = dict(chunk)
            on_pending(attempt.pending(retry=False, target=attempt.d_new,
                                       state=chunk.pop("state"), kept_state=chunk.pop("kept_state"),
                                       step_state=x_new, escape=dict(chunk, newton=newton_numbers),
                                       attempt_s=time.perf_counter() - attempt.t0))

        kw["on_chunk"] = escape_checkpoint
    x_kept, extra = follower.after_step(cons, attempt.d_new, x_new, **kw)
    energy = extra.pop("energy", energy)
    iterations = iterations + extra.pop("extra_iterations", 0)
    switched = extra.pop("switched_delta", None)
    return x_kept, extra, x_kept is not x_new, energy, iterations, switched


def indent(model, constraints, pressurized_state, depths, kind="point", punch_radius=None,
           initial_step=None, min_step=None, max_step=None, start=None, on_step=None,
           follower=None, on_pending=None, control=None, **newton_options):
    r"""Indent the pressurized cap by ``δ`` in adaptive steps, saving the states at ``depths``.

    Each step prescribes the indenter's ``W`` values ``x_p - δ s`` (``x_p`` the pressurized state),
    predicts the new state (:func:`_predictor`: tangent, then secant) and solves by damped
    Newton.  The next step's length follows from what the step cost (:func:`next_step`); a
    failed attempt is retried with ``failure_cut`` of its step, and below ``min_step`` the path
    stops with :class:`PathFailure`.  With a ``follower``, a step's first attempt stops after
    ``first_attempt_max_iter`` iterations and the retries from the same state get ``max_iter``.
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
    initial_step, min_step, max_step : float, optional
        Step lengths in ``δ``, replacing ``control``'s.
    start : dict, optional
        Resume point: ``{"delta", "state", "previous_delta", "previous_state", "step"}``, and
        ``"pending"``: the last ``on_pending`` record from that state (a
        :class:`~femshell.solve.pending.PendingAttempt` or a dict of its fields).
    on_step : callable, optional
        Called after each converged step as ``on_step(record, x)`` with the record
        (``stage, delta, force, energy, newton_iterations, settled_iterations, residual,
        stop_reason, wall_s, saved, next_step``; after failed attempts also
        ``failed_attempts`` and their ``failed_wall_s``, which ``wall_s`` -- the converged
        attempt's -- leaves out).  ``stop_reason``: the Newton rule that ended the step
        (:attr:`femshell.solve.newton.NewtonResult.stop_reason`), None where the follower
        does not say.
    follower : object, optional
        Follows the path past instabilities (:class:`femshell.wrinkling.BranchFollower`): its
        ``solve(cons, guess, retry=False, **newton_options)`` returns ``(x, iterations, residual,
        energy, settled)``, optionally with a sixth, the ``stop_reason``, for each step, instead
        of damped Newton (``retry``: the attempt is a retry from the same state after a capped
        first attempt failed; ``settled``: :meth:`femshell.solve.newton.NewtonResult.settled`),
        and ``after_step(cons, delta, x)`` returns the state to keep -- ``x`` itself, or the
        minimum reached from it after perturbing a saddle -- and the columns it adds to the
        record (its ``energy`` and ``extra_iterations`` update the step's; ``switched_delta``:
        it left the branch at that shallower depth). After a perturbed step the next predictor is
        the tangent one (a secant through a branch switch would extrapolate the jump), unless
        its optional ``predict(delta_new, delta, x, cons)`` returns a predictor (None: the
        path's own).  A retry's ``solve`` also gets ``on_chunk(x, done, start_energy)`` (its
        checkpoints) and ``resume`` (see ``on_pending``).
    on_pending : callable, optional
        Work since the last converged step, for a resumed run not to lose it: called with a
        :class:`~femshell.solve.pending.PendingAttempt` after a failed attempt, at each
        checkpoint of a retry, and at each checkpoint of the follower's escape from a converged
        step's saddle (``after_step(..., on_chunk=)``).  With ``start["pending"]`` = that record
        the path continues there (an escape's step is not solved again:
        ``after_step(..., resume=)``): the same attempts follow as without the interruption.
    control : femshell.options.StepControl, optional
        The step-length rules (default ``StepControl()``).
    **newton_options
        Fields of :class:`femshell.options.NewtonOptions` for each step's solve.

    Returns
    -------
    list of (record, x)
        The saved steps.
    """
    depths = [float(d) for d in depths]
    if any(b <= a for a, b in zip(depths, depths[1:])) or (depths and depths[0] <= 0):
        raise ValueError(f"depths={depths} must be positive and strictly increasing")
    control = step_control(control, initial_step, min_step, max_step)
    opts = newton_options_of(newton_options.get("options"), **{
        k: v for k, v in newton_options.items() if k in _NEWTON_FIELDS})
    dofs, s = indenter_dofs(model, kind, punch_radius)
    x_p = np.asarray(pressurized_state, dtype=float)
    base, shift = x_p[dofs], s[dofs]
    prescribed = constraints.with_prescribed(dofs, base)   # one Z for the whole path
    start = dict(delta=0.0, state=x_p, step=control.initial_step) if start is None else start
    delta, x, step, prev, pending, path = _resume_point(start)
    capped = follower is not None and opts.max_iter > control.first_attempt_max_iter
    targets = [d for d in depths if d > delta + 1e-12]
    saved, predict = [], getattr(follower, "predict", None)
    while targets:
        target = targets[0]
        attempt = _planned(delta, step, target, pending, control)
        attempt.failed, attempt.failed_s = path["failed"], path["failed_s"]
        cons = prescribed.with_values(dofs, base - attempt.d_new * shift)
        guess = _predictor(model, cons, attempt, x, prev, pending, predict)
        pending = None
        attempt.t0 = time.perf_counter() - attempt.spent   # (a resumed attempt: its time before)
        attempt.retry = capped and path["retry_from"] == delta   # again, after a capped failure
        options = _attempt_options(newton_options, attempt, capped, control, on_pending)
        try:
            solved = _solved(model, cons, guess, attempt, follower, options, newton_options, opts)
        except NewtonFailure as err:
            step = _failed_attempt(attempt, err, path, capped, follower, on_pending, control, x)
            continue
        x_new, iterations, residual, energy, settled, stop_reason = solved
        extra, kicked, switched, d_new, total = {}, False, None, attempt.d_new, iterations
        if follower is not None:
            x_new, extra, kicked, energy, total, switched = _followed(
                follower, cons, attempt, solved, on_pending)
        if switched is not None:   # the follower left the branch at a shallower depth
            d_new = switched
        record = dict(stage="indent", delta=d_new, force=model.reaction_force(x_new, s),
                      energy=energy, newton_iterations=total, settled_iterations=settled,
                      residual=residual, stop_reason=stop_reason,
                      wall_s=time.perf_counter() - attempt.t0, saved=d_new == target, **extra)
        if path["failed"]:             # their time is not in wall_s (the converged attempt's)
            record.update(failed_attempts=path["failed"], failed_wall_s=path["failed_s"])
            path.update(failed=0, failed_s=0.0)
        step = next_step(d_new - delta, step, iterations, settled, residual <= opts.rtol,
                         d_new == target, control, switched_back=None if switched is None
                         else attempt.d_new - switched)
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


def _failed_attempt(attempt, err, path, capped, follower, on_pending, control, x):
    """After a failed attempt: count it, mark a capped first attempt's depth for the retries,
    cut the step (``failure_cut``), keep the pending record; returns the new step, or raises
    :class:`PathFailure` below ``min_step``."""
    delta, d_new = attempt.delta, attempt.d_new
    path["failed"] += 1
    path["failed_s"] = path["failed_s"] + time.perf_counter() - attempt.t0
    if capped and not attempt.retry:
        path["retry_from"] = delta             # the retries get the full max_iter
    step = control.failure_cut * (d_new - delta)
    log.warning("indent: step to delta = %.6g failed (%s); halving the step to %.3g",
                d_new, err, step)
    if on_pending is not None:
        on_pending(PendingAttempt(delta=delta, step=step, retry=path["retry_from"] == delta,
                                  state=getattr(follower, "carried", None),
                                  failed_attempts=path["failed"], failed_wall_s=path["failed_s"]))
    if step < control.min_step:
        raise PathFailure(
            f"indentation stopped at delta = {delta:.6g}: the step to {d_new:.6g} did not "
            f"converge and the step {step:.3g} fell below min_step = {control.min_step:g}; every "
            "converged step is saved. Try a smaller [solver] min_step or initial_step, "
            "more [solver] max_iter, or a finer mesh", state=x, delta=delta) from err
    return step
