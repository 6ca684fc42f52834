"""Following the indentation path past the threshold: slides, kicks, the follower.

Rules: plain Newton while on the axisymmetric branch; stability at every step; the onset
bisected and the branch left just past it; a fresh perturbation whenever a step lands on a
saddle, then a slide down that goes on while the energy falls.  Why: each stage keeps the path
on the branch the physics selects -- the axisymmetric saddle until ``δ_c``, the wrinkled minimum
past it.
"""

from __future__ import annotations

import logging

import numpy as np

from femshell.fem.model import EquilibriumProblem
from femshell.options import FOLLOW_DEFAULTS, FollowOptions
from femshell.solve.newton import ENERGY_ROUND_OFF, RTOL_STAGNATION, NewtonFailure, newton
from femshell.solve.stability import lowest_eigenpairs, nearest_eigenpair
from femshell.wrinkling.diagnostics import wave_number
from femshell.wrinkling.onset import (axisymmetric_newton, equilibrium_stability,
                                      indenter_constraints, locate_onset)
from femshell.wrinkling.switch import imperfection, wrinkle_amplitude

log = logging.getLogger(__name__)

#: Damped-Newton iterations one slide off a perturbed saddle may take in all
#: (:attr:`FollowOptions.slide_max_iterations`).
SLIDE_MAX_ITERATIONS = FOLLOW_DEFAULTS.slide_max_iterations


def slide(problem, y0, max_iter=None, max_total=None, done=0, start_energy=None, on_chunk=None,
          options: FollowOptions = FOLLOW_DEFAULTS, **newton_options):
    r"""Damped Newton from a perturbed saddle ``y0`` down to the nearby equilibrium, in chunks
    of ``max_iter`` iterations, up to ``max_total``.

    Rule: a chunk that ends without convergence is continued from its last state when it still
    made progress (:func:`_chunk_progress`).  Why: a pattern that reorganizes (wrinkles
    nucleating or gliding in) crawls along soft modes for hundreds of iterations at a nearly
    constant residual while its energy steadily falls; the chunks let it, and stop it once it
    only crawls at round-off.

    Parameters
    ----------
    problem : femshell.fem.model.EquilibriumProblem
    y0 : ndarray, shape (m,)
        The perturbed saddle (free unknowns).
    max_iter : int, default ``options.slide_chunk``
        Iterations per chunk (``[solver] max_iter``).
    max_total : int, default ``options.slide_max_iterations``
    done, start_energy : optional
        A slide resumed from a checkpoint: the iterations already made and the energy it started
        from (the checkpoint's ``on_chunk`` arguments); the same iterations follow as without
        the interruption.
    on_chunk : callable, optional
        Called as ``on_chunk(y, done, start_energy)`` before a chunk is continued (a checkpoint).
    options : FollowOptions
    **newton_options
        For :func:`femshell.solve.newton.newton` (``rtol``, ...).

    Returns
    -------
    femshell.solve.newton.NewtonResult
        ``iterations`` and ``history`` over all chunks.

    Raises
    ------
    NewtonFailure
        A chunk failed otherwise (line search), stopped progressing, or ``max_total`` was
        reached; with the last state and the whole history (since ``done``), and ``descended``:
        ``max_total`` was reached with the energy below ``start_energy``.
    """
    max_total = options.slide_max_iterations if max_total is None else int(max_total)
    max_iter = options.slide_chunk if max_iter is None else max_iter
    max_iter = max(1, min(int(max_iter), max_total))
    y, done, history = np.asarray(y0, dtype=float), int(done), []
    while True:
        chunk = min(max_iter, max_total - done)
        try:
            result = newton(problem, y, max_iter=chunk, **newton_options)
        except NewtonFailure as err:
            h = err.history
            done += len(h) - 1
            history += h if not history else h[1:]
            if start_energy is None:
                start_energy = h[0]["energy"]
            _go_on_or_raise(err, chunk, done, max_total, start_energy, history, options)
            y = err.state
            if on_chunk is not None:
                on_chunk(y, done, start_energy)
            continue
        if done:
            result.history = history + result.history[1:]
            result.iterations += done
        return result


def _go_on_or_raise(err, chunk, done, max_total, start_energy, history, options):
    """The verdict on a chunk of :func:`slide` that ended in ``err`` after ``done`` iterations
    in all: return to go on, or raise the slide's :class:`NewtonFailure` -- it failed otherwise
    than by running out of ``chunk`` (line search), made no progress, or used up
    ``max_total`` (``descended``: with the energy below ``start_energy``)."""
    h = err.history
    if len(h) - 1 < chunk:       # failed otherwise (line search): not a cut chunk
        raise NewtonFailure(str(err), err.state, history) from err
    drop, span, progress = _chunk_progress(h, options)
    if done >= max_total or not progress:
        why = "" if progress else ", no progress in the last chunk"
        failure = NewtonFailure(f"{err}; {done} iterations in all{why}", err.state, history)
        failure.descended = done >= max_total and h[-1]["energy"] < start_energy
        raise failure from err
    log.info("follow: slide not converged after %d iterations (residual %.2e) but the "
             "energy still falls (%.2e over the last %d): going on", done,
             h[-1]["residual"], drop, span)


def _chunk_progress(h, options):
    """``(drop, span, progress)`` of a chunk's history ``h``: the energy drop over its second
    half, that half's iterations, and whether that drop exceeds its round-off
    (``ENERGY_ROUND_OFF |E|`` per iteration) or the scaled residual fell to
    ``options.slide_residual_drop`` of the half's start."""
    half = h[(len(h) - 1) // 2:]
    drop = half[0]["energy"] - half[-1]["energy"]
    round_off = ENERGY_ROUND_OFF * max(1.0, abs(half[-1]["energy"]))
    progress = (drop > round_off * (len(half) - 1)
                or half[-1]["residual"] <= options.slide_residual_drop * half[0]["residual"])
    return drop, len(half) - 1, progress


def kick_seed(seed, delta, kick):
    """A reproducible seed per (scene seed, depth, kick): the same on a resumed run."""
    state = np.random.SeedSequence([int(seed), int(round(delta * 1e6)), int(kick)])
    return int(state.generate_state(1)[0])


class BranchFollower:
    r"""Follow the indentation path past the wrinkling threshold (``follower`` of
    :func:`femshell.solve.path.indent`).

    The strategy:

    1. **On the axisymmetric branch** each step is solved by plain Newton
       (:func:`axisymmetric_newton`, damped Newton only as a fallback), which stays on the branch
       to round-off even past ``δ_c``; damped Newton's Levenberg--Marquardt shift would instead
       slide off a saddle slowly, over tens of iterations.
    2. **Stability at every step**: the inertia of the reduced tangent (and its lowest
       eigenvalue with ``eigen=True``) and the :func:`axisymmetry_defect` of the state.
    3. **Onset**: at the first unstable step (a negative eigenvalue, or Newton left the branch)
       the onset is located by bisection (:func:`locate_onset`, ``locate=True``) between the last
       stable step and this one; ``on_onset(onset)`` is called with the :class:`Onset`.
    4. **Saddles**: whenever a converged step has a negative eigenvalue, a fresh imperfection
       (:func:`imperfection`: the lowest eigenmode(s), or seeded noise; ``max |δW| =
       amplitude · δ``) is added and damped Newton slides down to the nearby equilibrium
       (:func:`slide`: past ``max_iter`` while the energy still falls), up to ``max_kicks``
       times; a state still unstable after that is kept and reported (``minimum = False``).
       So the first kick switches to the wrinkled branch, and later ones let the pattern change
       its wave number when the current one loses stability.
    5. **Steps through a reorganization**: past the switch, a step's retry from the same state
       (after the capped first attempt failed) is a :func:`slide` too (see :meth:`solve`).

    Parameters
    ----------
    model, constraints
        The shell and its clamped-edge constraints (without the indenter).
    pressurized_state : ndarray, shape (n_dofs,)
        Equilibrium at ``δ = 0``.
    kind, punch_radius
        Indenter (:func:`femshell.solve.path.indenter_dofs`).
    imperfection : {"mode", "random"}, default "mode"
    amplitude : float, default 1e-2
        ``max |δW|`` of a perturbation relative to ``δ``.
    seed : int, default 0
        Seeds every perturbation (through :func:`kick_seed`: reproducible per depth).
    locate : bool, default True
        Bisect for the onset.
    tol : float, default ``options.onset_tol``
        Relative width of the onset bracket.
    max_kicks : int, default ``options.max_kicks``
    eigen : bool, default False
        Lowest eigenvalue (and its wave number) at every step, besides the inertia.
    k : int, default ``options.eigenpairs``
        Eigenpairs per eigen-solve.
    radii : array_like, optional
        Rings for wave numbers.
    axisymmetric : bool, default True
        Whether the path is still on the axisymmetric branch (False when resuming past a
        switch).
    stable, previous_stable : tuple ``(delta, x)``, optional
        The last two stable axisymmetric steps (default: the pressurized state).
    onset : dict, optional
        An onset already located (resume): no new bisection.
    on_onset : callable, optional
    newton_options : dict, optional
        For the bisection and the perturbed solves (``rtol``, ``max_iter``).
    options : FollowOptions
        Every other tuning rule.

    Attributes
    ----------
    onset : dict or None
        :meth:`Onset.summary` plus ``steps`` (the bisection points' records).
    """

    #: the tuning rules (a class default too, for a follower restored without ``__init__``)
    options: FollowOptions = FOLLOW_DEFAULTS
    _chord = None

    def __init__(self, model, constraints, pressurized_state, kind="point", punch_radius=None,
                 imperfection="mode", amplitude=1e-2, seed=0, locate=True, tol=None,
                 max_kicks=None, eigen=False, k=None, radii=None, axisymmetric=True, stable=None,
                 previous_stable=None, onset=None, on_onset=None, newton_options=None,
                 options: FollowOptions = FOLLOW_DEFAULTS):
        if imperfection not in ("mode", "random"):
            raise ValueError(f"imperfection={imperfection!r} is not 'mode' or 'random'")
        self.options = options
        self.model, self.constraints = model, constraints
        self.x_p = np.asarray(pressurized_state, dtype=float)
        self.kind, self.punch_radius = kind, punch_radius
        self.imperfection, self.amplitude, self.seed = imperfection, float(amplitude), int(seed)
        self.locate = bool(locate)
        self.tol = float(options.onset_tol if tol is None else tol)
        self.max_kicks = int(options.max_kicks if max_kicks is None else max_kicks)
        self.eigen, self.radii = bool(eigen), radii
        self.k = int(options.eigenpairs if k is None else k)
        self.axisymmetric = bool(axisymmetric)
        self.stable = stable if stable is not None else (0.0, self.x_p)
        self.previous_stable = previous_stable
        self.onset, self.on_onset = onset, on_onset
        self.newton_options = dict(newton_options or {})
        self._plain_failures = 0
        self._normal_form = None      # set by the switch at the onset, for the next predictor
        self._tangent = {}            # the last check's factorization (see _neutral)
        self._chord = None            # the same, for the next plain-Newton step's chord
        self.carried = None           # a retry slide's last state, for the halved retry

    # -- the step's predictor and solve ------------------------------------------------------

    def predict(self, delta_new, delta, x, cons=None):
        r"""Predictor of the path's next step to ``delta_new`` from the state ``x`` at ``delta``
        (None: the path's own, the secant).

        Rules, in turn:

        - a failed retry slide's last state (:attr:`carried`), once: the halved retry slides on
          from where the reorganization got to;
        - first step after the switch at the onset: the normal form
          (:meth:`_normal_form_predictor`), since the tangent predictor extrapolates the
          wrinkle amplitude's square root linearly and overshoots;
        - otherwise the tangent predictor (:func:`femshell.solve.path.tangent_predictor`) with
          the factorization of the stability check just made at ``x`` -- one solve -- and, on
          the wrinkled branch, without the pattern's rotation mode.  Why: the secant through the
          last two states lags where the pattern reorganizes.
        """
        kept, self._tangent = self._tangent, {}
        carried, self.carried = self.carried, None
        self._chord = kept.get("factor") if self.axisymmetric else None
        if carried is not None:
            log.info("follow: the halved retry to delta %.6g starts where the failed retry's "
                     "slide ended", delta_new)
            return carried
        guess = self._normal_form_predictor(delta_new, delta, x)
        if guess is not None:
            return guess
        if cons is None or kept.get("x") is not x:
            return None
        from femshell.solve.path import tangent_predictor

        return tangent_predictor(self.model, cons, x,
                                 tangent=(kept["tangent"], kept["K"], kept["factor"]),
                                 neutral=not self.axisymmetric)

    def _normal_form_predictor(self, delta_new, delta, x):
        r"""The first step after the switch at the onset (None otherwise; forgotten once the
        path has moved on): near a supercritical pitchfork the wrinkle amplitude grows as
        ``(δ - δ_c)^½``,

        ``x(δ) ≈ x_axi(δ) + ((δ - δ_c) / (δ_s - δ_c))^½ (x_s - x_axi(δ_s))``,

        ``x_s`` the wrinkled state at the switch depth ``δ_s``, ``x_axi`` the axisymmetric
        branch (linear through the switch's axisymmetric state and the last stable step)."""
        form = self._normal_form
        if form is not None and delta != form["delta_s"]:   # the path has moved on
            form = self._normal_form = None
        if form is None or not delta_new > form["delta_c"]:
            return None
        ratio = np.sqrt((delta_new - form["delta_c"]) / (form["delta_s"] - form["delta_c"]))
        x_axi = form["x_axi"] + form["slope"] * (delta_new - form["delta_s"])
        log.info("follow: normal-form predictor at delta %.6g (wrinkle amplitude x %.3g)",
                 delta_new, ratio)
        return x_axi + ratio * (x - form["x_axi"])

    def solve(self, cons, guess, retry=False, resume=None, on_chunk=None, **newton_options):
        """``(x, iterations, residual, energy, settled, stop_reason)`` of the step (``settled``:
        :meth:`femshell.solve.newton.NewtonResult.settled` at ``rtol_stagnation``).

        Rules: plain Newton while on the axisymmetric branch (:meth:`_solve_on_branch`; damped
        Newton if it fails again), damped Newton past the switch.  Past the switch, a ``retry``
        (from the same state, after the first attempt failed within
        :data:`femshell.solve.path.STEP_MAX_ITERATIONS`; :func:`femshell.solve.path.indent`
        says so) is a :func:`slide`: it goes on past ``max_iter`` while the energy still falls.
        Why: a shorter step does not remove a secondary bifurcation; halving it again and again
        only makes the path crawl while the pattern reorganizes.

        A retry slide that used up all ``slide_max_iterations`` and left the energy below its
        start's is not thrown away: its last state is the :meth:`predict`-ion of the halved
        retry, which slides on from there (the pattern's reorganization goes on at the
        shallower depth); it is kept in :attr:`carried` until then.

        A retry slide's checkpoints: ``on_chunk(x, done, start_energy)`` after each of its chunks
        (:func:`slide`); ``resume = {"done", "start_energy"}`` continues one from such a state
        ``guess``."""
        problem = EquilibriumProblem(self.model, cons)
        if self.axisymmetric:
            solved = self._solve_on_branch(problem, cons, guess, newton_options)
            if solved is not None:
                return solved
        if retry:
            chunk = None if on_chunk is None else (
                lambda y, done, e0: on_chunk(cons.expand(y), done, e0))
            try:
                result = slide(problem, cons.restrict(guess), on_chunk=chunk, options=self.options,
                               **dict(resume or {}), **newton_options)
            except NewtonFailure as err:
                if getattr(err, "descended", False):
                    self.carried = cons.expand(err.state)
                raise
        else:
            result = newton(problem, cons.restrict(guess), **newton_options)
        settled = result.settled(newton_options.get("rtol_stagnation", RTOL_STAGNATION))
        return (cons.expand(result.state), result.iterations, result.residual, result.energy,
                settled, result.stop_reason)

    def _solve_on_branch(self, problem, cons, guess, newton_options):
        """The step by plain Newton (``step_max_iter`` iterations), or None once it failed more
        than ``plain_failures`` times in a row (damped Newton then).  Raises
        :class:`NewtonFailure` on the first failures: a shorter step first, since damped Newton
        near a saddle slides off the branch over tens of iterations."""
        rtol = newton_options.get("rtol", self.options.rtol)
        factor, self._chord = self._chord, None
        try:
            x, iterations, residual = axisymmetric_newton(
                self.model, cons, guess, rtol=rtol, max_iter=self.options.step_max_iter,
                options=self.options, factor=factor)
        except NewtonFailure as err:
            self._plain_failures += 1
            if self._plain_failures <= self.options.plain_failures:
                raise NewtonFailure(f"plain Newton on the axisymmetric branch: {err}",
                                    err.state, err.history) from err
            log.info("follow: plain Newton failed again (%s); damped Newton", err)
            return None
        self._plain_failures = 0
        return x, iterations, residual, problem.energy(cons.restrict(x)), iterations, "converged"

    # -- after each converged step -----------------------------------------------------------

    def _check(self, cons, x, reference=None):
        """The step's stability columns, ``branch`` included; the check's factorization is kept
        (``_tangent``) for the neutral-mode test and the next predictor.  ``reference``: the
        axisymmetric state at this depth, where known (the switch), for the asymmetry."""
        self._tangent, self._chord = {}, None
        rec, _, _ = equilibrium_stability(self.model, cons, x, self.k, self.radii, self.eigen,
                                          keep=self._tangent, reference=reference,
                                          options=self.options)
        # once left, the path is off the branch even when the asymmetry measure cannot see it
        # (modes with m = 0 mod the mesh's rotation order)
        on_branch = self.axisymmetric and rec["asymmetry"] <= self.options.asymmetry_tol
        rec["branch"] = "axisymmetric" if on_branch else "left axisymmetric"
        self._tangent["x"] = x
        return rec

    def after_step(self, cons, delta, x, resume=None, on_chunk=None):
        """Stability of the step's equilibrium ``x`` at depth ``delta``; the onset at the first
        unstable step; perturbations off a saddle.  Returns ``(x_kept, columns)``.

        Off the axisymmetric branch a kick's slide off a saddle may run for an hour:
        ``on_chunk(record)`` is called at each of its checkpoints (:func:`slide`) with
        ``record`` = the slide's ``state``, the saddle it started from, ``kept_state`` (None:
        ``x`` itself), the ``kicks`` so far, the slide's ``done`` and ``start_energy``, the
        escape's ``energy``, ``saddle_energy``, ``extra`` iterations and the kick's
        ``imperfection`` ({kind, wave_number}); ``resume`` = such a record goes on from there:
        the same kicks and iterations follow as without the interruption."""
        if resume is not None:
            return self._escape(cons, delta, x, None, resume=resume, on_chunk=on_chunk)
        if self.axisymmetric:
            on_chunk = None     # (the onset's bisection and switch are not checkpointed)
        rec = self._check(cons, x)
        unstable = rec["negative_eigenvalues"] > 0 or rec["branch"] != "axisymmetric"
        if self.axisymmetric and not unstable:
            self.previous_stable, self.stable = self.stable, (delta, x)
            return x, dict(rec, kicks=0, minimum=True, perturbed=False)
        if self.axisymmetric:
            switched = self._leave_branch(delta, x, rec)
            if switched is not None:
                return switched
        return self._escape(cons, delta, x, rec, on_chunk=on_chunk)

    def _leave_branch(self, delta, x, rec):
        """At the first unstable step: off the branch from now on; with ``locate`` the onset
        bisected and, from an axisymmetric step, the switch just past it
        (:meth:`_switch_at_onset`).  Returns the switch's ``(x, columns)`` or None."""
        self.axisymmetric = False
        self._tangent, self._chord = {}, None    # the bisection, the switch: their own
        if not self.locate or self.onset is not None:
            return None
        onset = self._locate(delta, x, rec["negative_eigenvalues"])
        if onset is None or rec["branch"] != "axisymmetric":
            return None
        return self._switch_at_onset(delta, onset)

    def _slide_options(self):
        """Newton options for sliding down from a perturbed saddle: at least ``slide_chunk``
        iterations per chunk of :func:`slide` (soft modes)."""
        options = dict(self.newton_options)
        chunk = self.options.slide_chunk
        options["max_iter"] = max(options.get("max_iter", chunk), chunk)
        return options

    def _switch_at_onset(self, delta, onset):
        """Leave the branch just past ``δ_c``: perturb the axisymmetric state at the bracket's
        unstable end (one ``cos / sin`` pair unstable, the wrinkled branch near) and return the
        wrinkled equilibrium there, with ``switched_delta`` in the columns.  Why that shallower
        depth: carrying the near-threshold wrinkles to the step's depth in one solve is slow
        (the LM shift stays large while the wrinkles grow); the path continues from it in short
        steps.  None if that fails (the step's saddle is then perturbed)."""
        if getattr(onset, "departure", None) is not None:
            return self._switched_by_departure(onset)
        d_s = onset.mode_delta
        if d_s != onset.bracket[1] or onset.negative == 0:
            return None
        cons_s = indenter_constraints(self.model, self.constraints, self.x_p, self.kind,
                                      self.punch_radius)(d_s)
        problem = EquilibriumProblem(self.model, cons_s)
        e_axi = problem.energy(cons_s.restrict(onset.state))
        slid = self._slide_off_onset(problem, cons_s, onset)
        if slid is None:
            log.warning("follow: perturbing the step's saddle at delta %g instead", delta)
            return None
        result, imp = slid
        return self._switched(cons_s, d_s, onset, cons_s.expand(result.state), onset.state,
                              dict(imp, iterations=result.iterations, energy=result.energy,
                                   e_axi=e_axi))

    def _switched_by_departure(self, onset):
        """The switch where the bisection's Newton already left the branch at the bracket's
        unstable end (:attr:`Onset.departure`): that equilibrium is the wrinkled state just past
        the onset.  Why: where the wave number is locked to the mesh's rotation the bifurcation
        is imperfect -- no axisymmetric saddle to perturb, the wrinkle grows out of the branch
        continuously -- and a slide from the branch would only find it again.  The energy drop
        is NaN: no axisymmetric equilibrium at that depth to compare with."""
        d_s = onset.bracket[1]
        x_w, x_axi = onset.departure
        cons_s = indenter_constraints(self.model, self.constraints, self.x_p, self.kind,
                                      self.punch_radius)(d_s)
        log.info("follow: the bisection left the branch at delta %.6g (m = %d%s): the switch "
                 "starts there", d_s, onset.m_departure,
                 ", locked to the mesh's rotation" if onset.locked else "")
        return self._switched(cons_s, d_s, onset, x_w, x_axi,
                              dict(kind="departure", wave_number=onset.m_departure,
                                   iterations=0, energy=float("nan"), e_axi=float("nan")))

    def _switched(self, cons_s, d_s, onset, x_w, x_axi, imp):
        """``(x, columns)`` from the wrinkled equilibrium ``x_w`` the switch reached at depth
        ``d_s``, escaped from any saddle, with the normal-form predictor set up about the
        axisymmetric ``x_axi`` there; ``imp``: the imperfection record with the switch's Newton
        ``iterations``, its ``energy`` and the axisymmetric state's, ``e_axi``."""
        rec = self._check(cons_s, x_w, reference=x_axi)
        log.info("follow: left the branch at delta %.6g (%s, m = %d; newton %d): energy drop "
                 "%.3e, negative %d, asymmetry %.1e", d_s, imp["kind"], imp["wave_number"],
                 imp["iterations"], imp["e_axi"] - imp["energy"], rec["negative_eigenvalues"],
                 rec["asymmetry"])
        x_kept, out = self._escape(cons_s, d_s, x_w, rec)
        if x_kept is x_w and onset.delta_c < d_s and self.stable[0] < d_s:
            self._normal_form = dict(delta_c=onset.delta_c, delta_s=d_s, x_axi=x_axi,
                                     slope=(x_axi - self.stable[1]) / (d_s - self.stable[0]))
        out["energy_drop"] = float(imp["e_axi"] - out["energy"])
        out["extra_iterations"] += imp["iterations"]
        out.update(perturbed=True, imperfection=imp["kind"],
                   imperfection_wave_number=int(imp["wave_number"]), switched_delta=float(d_s))
        out.setdefault("wave_number", wave_number(self.model, x_kept, self.radii))
        return x_kept, out

    def _switch_amplitudes(self, problem, cons_s, onset):
        """The switch's amplitudes (units of ``W``), tried in turn: ``switch_amplitudes`` x
        ``amplitude δ_s``, preceded by the amplitude equation's (:func:`wrinkle_amplitude`)
        where that is smaller.  Why the larger ones: so close to the onset the wrinkled branch
        is very soft and damped Newton may stall at round-off from a small perturbation; a
        larger one starts further down the slope."""
        d_s = onset.mode_delta
        amplitudes = [f * self.amplitude * d_s for f in self.options.switch_amplitudes]
        if self.imperfection == "mode":
            a_w = wrinkle_amplitude(self.model, cons_s, onset.state, onset.mode, problem,
                                    options=self.options)
            if a_w is not None and a_w < amplitudes[0]:
                amplitudes.insert(0, a_w)
        return amplitudes

    def _slide_off_onset(self, problem, cons_s, onset):
        """Damped Newton from the onset's axisymmetric state perturbed by each of
        :meth:`_switch_amplitudes` in turn: ``(result, imperfection record)`` of the first that
        converges, None if none does."""
        d_s, options = onset.mode_delta, self._slide_options()
        for amplitude in self._switch_amplitudes(problem, cons_s, onset):
            dx, imp = imperfection(self.model, cons_s, onset.state, self.imperfection,
                                   amplitude, seed=kick_seed(self.seed, d_s, 0),
                                   mode=onset.mode if self.imperfection == "mode" else None,
                                   radii=self.radii)
            try:
                return newton(problem, cons_s.restrict(onset.state + dx), **options), imp
            except NewtonFailure as err:
                log.warning("follow: switching to the wrinkled branch at delta %g with amplitude "
                            "%.3g failed (%s)", d_s, imp["amplitude"], err)
        return None

    def _locate(self, delta, x, negative=None):
        """The onset bisected between the last stable step and ``(delta, x)`` (``negative``
        eigenvalues); recorded in :attr:`onset` (a bracket of the steps, ``located = False``, if
        a bisection point did not converge: reported, the path goes on)."""
        try:
            onset = locate_onset(self.model, self.constraints, self.x_p, self.stable, (delta, x),
                                 previous=self.previous_stable, kind=self.kind,
                                 punch_radius=self.punch_radius, tol=self.tol, k=self.k,
                                 radii=self.radii,
                                 newton_options=dict(rtol=self.newton_options.get(
                                     "rtol", self.options.rtol)), options=self.options,
                                 negative_unstable=negative)
        except NewtonFailure as err:
            log.warning("follow: onset bisection stopped (%s); the bracket is the steps' "
                        "(%g, %g)", err, self.stable[0], delta)
            self.onset = dict(delta_c=0.5 * (self.stable[0] + delta), m_c=-1,
                              bracket=[self.stable[0], delta], located=False, error=str(err))
            return None
        self.onset = dict(onset.summary(), located=True,
                          steps=[{k: v for k, v in r.items()} for r in onset.steps])
        if self.on_onset is not None:
            self.on_onset(onset)
        return onset

    def _escape(self, cons, delta, x, rec, resume=None, on_chunk=None):
        """Perturb a saddle and slide down, up to ``max_kicks`` times, while the state is a
        saddle that is not neutral (``resume``, ``on_chunk``: see :meth:`after_step`).  A slide
        that fails or ends higher in energy keeps the state it started from."""
        problem = EquilibriumProblem(self.model, cons)
        options = self._slide_options()
        if resume is None:
            e0 = e = problem.energy(cons.restrict(x))
            kicks, extra, x_kept, last = 0, 0, x, None
            neutral = self._neutral(cons, x, rec)
        else:                        # in a kick's slide: its saddle was not neutral
            e0, e = float(resume["saddle_energy"]), float(resume["energy"])
            kicks, extra = int(resume["kicks"]) - 1, int(resume["extra"])
            x_kept = x if resume.get("kept_state") is None else resume["kept_state"]
            last, neutral = dict(resume["imperfection"]), False
            rec = self._check(cons, x_kept)
            log.info("resume: delta %g, kick %d's slide from its checkpoint after %d "
                     "iterations", delta, kicks + 1, int(resume["done"]))
        while rec["negative_eigenvalues"] > 0 and not neutral and kicks < self.max_kicks:
            kicks += 1
            self._tangent = {}       # the saddle's factorization: not needed past here
            if resume is None:
                y0, last, at = self._kick(cons, delta, x_kept, kicks)
            else:
                y0 = cons.restrict(resume["state"])
                at = dict(done=int(resume["done"]), start_energy=float(resume["start_energy"]))
                resume = None
            chunk = None
            if on_chunk is not None:
                def chunk(y, done, start_energy, kicks=kicks, x_kept=x_kept, e=e, extra=extra,
                          last=last):
                    on_chunk(dict(state=cons.expand(y), kept_state=None if x_kept is x
                                  else x_kept, kicks=kicks, done=done,
                                  start_energy=start_energy, energy=e, saddle_energy=e0,
                                  extra=extra, imperfection=dict(
                                      kind=last["kind"], wave_number=int(last["wave_number"]))))
            try:
                result = slide(problem, y0, on_chunk=chunk, **at, **options,
                               options=self.options)
            except NewtonFailure as err:
                log.warning("follow: damped Newton from the perturbed saddle at delta %g did "
                            "not converge (%s); keeping the saddle", delta, err)
                extra += at.get("done", 0) + len(err.history) - 1
                break
            extra += result.iterations
            if self._climbed(delta, result.energy, e):
                break
            x_kept, e = cons.expand(result.state), result.energy
            rec = self._check(cons, x_kept)
            neutral = self._neutral(cons, x_kept, rec)
            log.info("follow: delta %g kick %d (%s, m = %d): newton %d, energy drop %.3e, "
                     "negative %d, asymmetry %.1e", delta, kicks, last["kind"],
                     last["wave_number"], result.iterations, e0 - e,
                     rec["negative_eigenvalues"], rec["asymmetry"])
        return x_kept, self._escape_columns(delta, x, x_kept, rec, neutral,
                                            dict(kicks=kicks, extra=extra, e0=e0, e=e,
                                                 last=last))

    def _kick(self, cons, delta, x_kept, kicks):
        """The ``kicks``-th perturbation of the saddle ``x_kept``: ``(y0, imperfection record,
        {})`` -- the perturbed free unknowns, ``max |δW| = amplitude · max(δ, min_kick_depth)``,
        seeded per depth and kick (:func:`kick_seed`)."""
        dx, last = imperfection(self.model, cons, x_kept, self.imperfection,
                                self.amplitude * max(delta, self.options.min_kick_depth),
                                seed=kick_seed(self.seed, delta, kicks), radii=self.radii)
        return cons.restrict(x_kept + dx), last, {}

    def _climbed(self, delta, energy, e):
        """Whether a kick's slide ended higher in energy than ``e`` (beyond ``energy_rise``
        relative): then the saddle is kept -- a slide must descend."""
        if energy > e + self.options.energy_rise * max(1.0, abs(e)):
            log.warning("follow: the perturbed solve at delta %g ended higher in energy "
                        "(%.12g > %.12g); keeping the saddle", delta, energy, e)
            return True
        return False

    def _escape_columns(self, delta, x, x_kept, rec, neutral, tally):
        """The step's columns after the escape from ``x``: the stability ``rec`` of ``x_kept``,
        ``kicks``, ``minimum``, ``neutral``, ``extra_iterations``, ``energy`` and, where
        perturbed, the energy drop, the last imperfection and the kept state's wave number
        (``tally``: the escape's ``kicks, extra, e0, e, last``)."""
        kicks, e0, e, last = tally["kicks"], tally["e0"], tally["e"], tally["last"]
        out = dict(rec, kicks=kicks, minimum=rec["negative_eigenvalues"] == 0 or neutral,
                   neutral=neutral, extra_iterations=tally["extra"], energy=float(e))
        if kicks:
            out["energy_drop"] = float(e0 - e)
        if rec["negative_eigenvalues"] > 0 and not neutral:
            log.warning("follow: the equilibrium at delta %g is a saddle (%d negative "
                        "eigenvalues) after %d perturbations", delta,
                        rec["negative_eigenvalues"], kicks)
        if last is not None:
            out["imperfection"] = last["kind"]
            out["imperfection_wave_number"] = int(last["wave_number"])
        out["perturbed"] = x_kept is not x
        if x_kept is not x:
            out["wave_number"] = wave_number(self.model, x_kept, self.radii)
        return out

    def _neutral(self, cons, x, rec):
        """Whether the single negative eigenvalue of the wrinkled equilibrium ``x`` is neutral
        (``|λ₁| <= neutral_eigenvalue``: the pattern's rotation, no saddle to escape); writes
        ``lowest_eigenvalue`` and ``lowest_wave_number`` into ``rec``.  Only for a wrinkled
        state with exactly one negative eigenvalue (a kick from a neutral one only returns to
        the same energy).

        Rule: inverse iteration with the stability check's own factorization
        (:func:`femshell.solve.stability.nearest_eigenpair`) gives the eigenvalue nearest zero,
        ``ρ``, within a bound ``β``.  Neutral when ``ρ + β < 0`` -- some negative eigenvalue
        lies in ``[ρ - β, ρ + β]``, so it is *the* negative one -- and ``ρ - β >=
        -neutral_eigenvalue``.  (A saddle beside a neutral rotation whose eigenvalue rounds
        positive is thereby not mistaken for neutral.)  Why: two solves instead of a
        shift-invert Lanczos (one more factorization and ~13 solves).  Where ``β`` stays too
        large, or the backend gives no factorization, the Lanczos of :func:`lowest_eigenpairs`
        decides (:meth:`_neutral_by_lanczos`).
        """
        if rec["negative_eigenvalues"] != 1 or rec["asymmetry"] <= self.options.asymmetry_tol:
            return False
        rho, bound, vector = np.nan, np.inf, None
        tangent = self._tangent
        if tangent.get("factor") is not None and tangent.get("x") is x:
            rho, vector, bound = nearest_eigenpair(tangent["K"], tangent["factor"])
        if bound < abs(rho):          # certified sign
            m = wave_number(self.model, cons.Z @ vector, self.radii)
            neutral = rho + bound < 0 and rho - bound >= -self.options.neutral_eigenvalue
            detail = f"bound {bound:.1e}"
        else:
            lanczos = self._neutral_by_lanczos(cons, x)
            if lanczos is None:
                return False
            rho, m, neutral, detail = lanczos
        rec.update(lowest_eigenvalue=float(rho), lowest_wave_number=int(m))
        if neutral:
            log.info("follow: the single negative eigenvalue %.2e (m = %d; %s) is the "
                     "wrinkle pattern's rotation against the mesh, neutral: no kick",
                     rho, m, detail)
        return neutral

    def _neutral_by_lanczos(self, cons, x):
        """``(ρ, m, neutral, detail)`` from the two lowest eigenpairs of the tangent at ``x``
        (``|ρ| <= neutral_eigenvalue``), or None where the eigen-solve fails (then: kick)."""
        tangent = self._tangent
        K = tangent["K"] if tangent.get("x") is x else self.model.reduce_tangent(
            self.model.tangent(x), cons)
        try:
            vals, vecs = lowest_eigenpairs(K, k=2)   # (a shift nearer 0 than -1e-6 trips
            # PARDISO's pivot perturbation, 1e-8: the shifted near-zero pivot ~ |shift|)
        except (np.linalg.LinAlgError, ArithmeticError, RuntimeError) as err:
            log.warning("follow: no eigenvalue for the neutral-mode check (%s); kicking", err)
            return None
        rho, m = float(vals[0]), wave_number(self.model, cons.Z @ vecs[:, 0], self.radii)
        return rho, m, abs(rho) <= self.options.neutral_eigenvalue, f"next {vals[1]:.2e}"
