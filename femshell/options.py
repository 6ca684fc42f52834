"""Every tuning rule of the solvers in one place: frozen dataclasses, one comment per field,
validated on construction.

The defaults are the values the solvers were tuned to; a scene reaches the fields a user may
want to set through its ``[solver]`` and ``[wrinkling]`` sections (the generated key table in
``docs/user-guide.md``).  Each class belongs to one solver layer:

- :class:`NewtonOptions` -- damped Newton and its stopping rules (:mod:`femshell.solve.newton`);
- :class:`StepControl` -- the indentation step length (:mod:`femshell.solve.path`);
- :class:`FollowOptions` -- following the shell past the threshold (:mod:`femshell.wrinkling`);
- :class:`DynamicOptions` -- the dynamic-relaxation indentation (:mod:`femshell.solve.dynamic`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass


class OptionsError(ValueError):
    """An option out of its range; the message names the field, the value and the fix."""


def _require(ok: bool, owner: str, name: str, value, rule: str) -> None:
    """Raise :class:`OptionsError` naming ``owner.name = value`` and the rule it breaks."""
    if not ok:
        raise OptionsError(f"{owner}.{name} = {value!r}: must be {rule}")


_EPS = sys.float_info.epsilon         # machine epsilon of float64


# --------------------------------------------------------------------------------------------
# Newton
# --------------------------------------------------------------------------------------------

#: the shift rules :func:`femshell.solve.newton.newton` knows (see ``NewtonOptions.shift_rule``)
SHIFT_RULES = ("decade", "ser")
#: how Newton solves its linear systems (see ``NewtonOptions.linear``)
LINEAR_MODES = ("direct", "inexact")


@dataclass(frozen=True)
class NewtonOptions:
    """Damped, Levenberg–Marquardt-shifted Newton and its stopping rules
    (:func:`femshell.solve.newton.newton`; the rules in ``docs/method.md``, "Newton").

    Residuals are scaled, ``r = ‖R‖ / R_ref``; shifts ``μ`` are relative to ``diag |K|``;
    energies are in the model's energy unit.
    """

    # converged at r <= rtol: the tolerance a step is solved to
    rtol: float = 1e-9
    # stagnation: a full unshifted step below stol (1 + |y|_inf) is round-off, not progress
    stol: float = 1e-12
    # r accepted where a step stagnates at round-off (the energy cannot see further progress)
    rtol_stagnation: float = 1e-6
    # iterations before NewtonFailure: a non-equilibrium is never returned silently
    max_iter: int = 50
    # iterations after which the neutral-mode stop may end a step (a glide: only a wrinkle
    # pattern's rotation left to move along); below it a step converges by the other rules
    neutral_stop_after: int = 10
    # the neutral-mode stop is tried from r <= this x rtol_stagnation (its step may land below)
    neutral_try_above: float = 10.0
    # the step without the neutral mode must lower r by this factor (it moves little)
    neutral_step_gain: float = 0.5
    # energy round-off in machine epsilons (times max(1, |E|)): changes below it are flat
    round_off_eps: float = 1e3
    # an unshifted step whose model gain is below round-off and whose energy change is within
    # this x round-off is evaluation noise: the line search goes by the residual
    noise_ceiling: float = 100.0
    # damped steps in a row that gain less than round-off before the energy-stagnation stop
    flat_steps_stop: int = 3
    # first nonzero LM shift, raised until the shifted tangent is positive definite
    mu0: float = 1e-4
    # a shift lowered below this becomes 0 (plain Newton: quadratic convergence)
    mu_min: float = 1e-8
    # beyond this shift Newton fails: the tangent is not positive definite at any shift
    mu_max: float = 1e8
    # factor the shift is raised by until positive definite, and the most the SER rule raises it
    shift_raise: float = 10.0
    # factor the decade rule lowers the shift by after an accepted step
    shift_lower: float = 10.0
    # how the shift falls after an accepted step: "decade" or "ser" (switched evolution
    # relaxation, by the residual ratio); None: $FEMSHELL_SHIFT_RULE, else "decade"
    shift_rule: str | None = None
    # Armijo sufficient-decrease constant of the backtracking line search
    armijo: float = 1e-4
    # smallest line-search step before giving up (or stopping on energy stagnation)
    min_alpha: float = 2.0 ** -20
    # reuse the last unshifted factorization as a GMRES preconditioner (inexact Newton);
    # None: $FEMSHELL_REUSE == "1"
    reuse: bool | None = None
    # forcing term of a reused-factor (GMRES) step
    krylov_rtol: float = 1e-6
    # GMRES iterations a reused factorization may take before it is refactorized
    max_krylov: int = 3
    # a GMRES step whose true residual exceeds this x its forcing term is refused
    krylov_check: float = 10.0
    # the Newton system: "direct" (a fresh factorization per iteration) or "inexact" (CG
    # preconditioned by the last factorization, across iterations and steps; supersedes reuse)
    linear: str = "direct"
    # inexact: the largest (and the first) Eisenstat-Walker forcing term, CG's relative residual
    forcing_max: float = 1e-2
    # inexact: Eisenstat-Walker choice 2, eta = forcing_gamma (r_k / r_(k-1))^forcing_alpha
    forcing_gamma: float = 0.9
    # inexact: the exponent of that rule, in (1, 2] (2: as fast as Newton's quadratic rate)
    forcing_alpha: float = 2.0
    # inexact: CG iterations past which the factor counts as aged and is refactorized
    krylov_max_iter: int = 15
    # inexact: the kept factorizations in "double" or "single" precision (PARDISO's iparm(28);
    # the Krylov solve stays in double, the stability check's inertia is never single); single
    # also decides the shift loop's inertia, blind to eigenvalues below ~1e-7 (near the onset)
    factor_precision: str = "double"
    # direct: an iteration after an unshifted one first tries the chord step on that
    # iteration's factorization and keeps it where it cuts the residual to at most this
    # fraction (and descends, no longer than the step before); 0 (the default until measured
    # on the paper runs): a fresh factorization always
    chord_contraction: float = 0.0
    # a chain of chord steps goes on only while, at its measured rate, it reaches rtol in at
    # most this many more (else a fresh factorization: Newton's quadratic rate is cheaper)
    chord_run: int = 3

    def __post_init__(self):
        own = "NewtonOptions"
        for name in ("rtol", "stol", "rtol_stagnation", "round_off_eps", "mu0", "mu_min",
                     "mu_max", "min_alpha", "krylov_rtol"):
            _require(getattr(self, name) > 0, own, name, getattr(self, name), "> 0")
        _require(self.max_iter >= 0, own, "max_iter", self.max_iter, ">= 0")
        _require(self.neutral_stop_after >= 0, own, "neutral_stop_after",
                 self.neutral_stop_after, ">= 0")
        for name in ("neutral_try_above", "noise_ceiling", "krylov_check"):
            _require(getattr(self, name) >= 1, own, name, getattr(self, name), ">= 1")
        _require(0 < self.neutral_step_gain <= 1, own, "neutral_step_gain",
                 self.neutral_step_gain, "in (0, 1]")
        _require(self.flat_steps_stop >= 1, own, "flat_steps_stop", self.flat_steps_stop, ">= 1")
        _require(self.mu_min <= self.mu0 <= self.mu_max, own, "mu0", self.mu0,
                 f"in [mu_min, mu_max] = [{self.mu_min:g}, {self.mu_max:g}]")
        for name in ("shift_raise", "shift_lower"):
            _require(getattr(self, name) > 1, own, name, getattr(self, name), "> 1")
        _require(self.shift_rule is None or self.shift_rule in SHIFT_RULES, own, "shift_rule",
                 self.shift_rule, "None or one of " + ", ".join(map(repr, SHIFT_RULES)))
        _require(0 < self.armijo < 1, own, "armijo", self.armijo, "in (0, 1)")
        _require(self.min_alpha < 1, own, "min_alpha", self.min_alpha, "< 1")
        _require(self.max_krylov >= 1, own, "max_krylov", self.max_krylov, ">= 1")
        _require(self.linear in LINEAR_MODES, own, "linear", self.linear,
                 "one of " + ", ".join(map(repr, LINEAR_MODES)))
        _require(0 < self.forcing_max < 1, own, "forcing_max", self.forcing_max, "in (0, 1)")
        _require(0 < self.forcing_gamma <= 1, own, "forcing_gamma", self.forcing_gamma,
                 "in (0, 1]")
        _require(1 < self.forcing_alpha <= 2, own, "forcing_alpha", self.forcing_alpha,
                 "in (1, 2]")
        _require(isinstance(self.krylov_max_iter, int) and self.krylov_max_iter >= 1, own,
                 "krylov_max_iter", self.krylov_max_iter, "an integer >= 1")
        _require(self.factor_precision in ("double", "single"), own, "factor_precision",
                 self.factor_precision, "'double' or 'single'")
        _require(0 <= self.chord_contraction < 1, own, "chord_contraction",
                 self.chord_contraction, "in [0, 1) (0: no chord steps)")
        _require(isinstance(self.chord_run, int) and self.chord_run >= 1, own, "chord_run",
                 self.chord_run, "an integer >= 1")

    @property
    def energy_round_off(self) -> float:
        """Relative energy round-off ``round_off_eps * eps`` (times ``max(1, |E|)``)."""
        return self.round_off_eps * _EPS


# --------------------------------------------------------------------------------------------
# Step control
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StepControl:
    """The indentation step length (:func:`femshell.solve.path.indent`,
    :func:`femshell.solve.path.next_step`): lengths in ``δ`` (``δ_dim R / l_p²``), costs in
    Newton iterations (a step stopped on round-off stagnation counts its settled ones)."""

    # first indentation step
    initial_step: float = 0.25
    # below this the path stops with PathFailure: the step length cannot rescue it
    min_step: float = 1e-4
    # the largest step a fast convergence may grow to
    max_step: float = 1.0
    # a step that cost at most this many iterations is followed by a longer one (on the
    # wrinkled branch short steps still cost ~5: 4 keeps them short after a pattern change)
    fast_iterations: int = 4
    # a step that cost more than this many iterations is followed by a shorter one
    slow_iterations: int = 10
    # the next step after a fast one: this x the step taken (capped by max_step)
    growth: float = 1.5
    # the next step after a slow one: this x the step taken
    shrink: float = 0.7
    # a failed attempt is retried with this x its step
    failure_cut: float = 0.5
    # a step that would leave less than this x step before a target goes to the target
    sliver: float = 0.5
    # with a follower, a step's first attempt stops after this many iterations (a step not
    # converged by 40 did not by 100 either); its retries get max_iter
    first_attempt_max_iter: int = 40
    # after a branch switch the step is this x the depth the follower went back ...
    switch_fraction: float = 0.25
    # ... at least this x initial_step (and at most initial_step): short steps while the
    # wrinkles grow from ~0
    switch_floor: float = 0.1

    def __post_init__(self):
        own = "StepControl"
        for name in ("initial_step", "min_step", "max_step"):
            _require(getattr(self, name) > 0, own, name, getattr(self, name), "> 0")
        _require(self.min_step <= self.initial_step, own, "min_step", self.min_step,
                 f"<= initial_step = {self.initial_step!r}")
        _require(self.min_step <= self.max_step, own, "min_step", self.min_step,
                 f"<= max_step = {self.max_step!r}")
        _require(self.fast_iterations >= 0, own, "fast_iterations", self.fast_iterations, ">= 0")
        _require(self.slow_iterations >= self.fast_iterations, own, "slow_iterations",
                 self.slow_iterations, f">= fast_iterations = {self.fast_iterations}")
        _require(self.growth >= 1, own, "growth", self.growth, ">= 1")
        for name in ("shrink", "failure_cut", "sliver", "switch_fraction", "switch_floor"):
            value = getattr(self, name)
            _require(0 < value <= 1 if name == "shrink" else 0 < value < 1, own, name, value,
                     "in (0, 1]" if name == "shrink" else "in (0, 1)")
        _require(self.first_attempt_max_iter >= 1, own, "first_attempt_max_iter",
                 self.first_attempt_max_iter, ">= 1")


# --------------------------------------------------------------------------------------------
# Following past the threshold
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FollowOptions:
    """Tuning rules of the follower past the threshold (:mod:`femshell.wrinkling`).

    Every field is dimensionless unless its comment says otherwise; a scene sets the ones a user
    may want through ``[wrinkling]``.
    """

    # -- the branch and its stability ----------------------------------------------------------
    # asymmetry above which a state has left the axisymmetric branch (axisymmetry_defect);
    # round-off on the branch is ~1e-15, a wrinkled state ~1e-2: the tolerance sits between
    asymmetry_tol: float = 1e-8
    # growth of a locked harmonic (m = 0 mod the mesh's rotation order) over the discrete
    # axisymmetric branch's own imprint at the same depth above which a state has left the
    # branch (locked_harmonic_excess): the imprint is smooth in depth, a locked wrinkle is not
    imprint_factor: float = 8.0
    # |lambda_1| (Jacobi metric) below which a wrinkled state's single negative eigenvalue is the
    # pattern's neutral rotation, not a saddle: real instabilities near onset are ~1e-7
    neutral_eigenvalue: float = 1e-10
    # relative eigenvalue (x the largest computed) that counts as zero where the tangent is
    # singular: unstable on the axisymmetric branch, neutral on a wrinkled state
    singular_eigenvalue: float = 1e-10
    # lowest eigenpairs per eigen-solve (k): a cos / sin pair and the next one up
    eigenpairs: int = 4
    # -- plain Newton on the axisymmetric branch -----------------------------------------------
    # scaled-residual tolerance of plain Newton where the Newton options give none (newton's own)
    rtol: float = 1e-9
    # plain-Newton iterations of a bisection point (predictor O(w^3) close: 1-3 needed)
    bisection_max_iter: int = 20
    # plain-Newton iterations of a path step on the branch (a longer step: fail and shorten)
    step_max_iter: int = 10
    # residual growth (x the previous) at which plain Newton gives up: the predictor was too far
    divergence_factor: float = 10.0
    # plain Newton's chord steps: an iteration reuses the newest factorization at hand (its
    # previous iteration's, or the stability check's of the last converged state) when that
    # step cuts the residual to at most this fraction, else it refactorizes (a solve costs
    # ~1/15 of a factorization at 400k dofs; measured rates 0.01-0.12 near convergence)
    chord_contraction: float = 0.25
    # consecutive plain-Newton failures answered by a shorter step before damped Newton takes
    # over: damped Newton near a saddle slides off the branch
    plain_failures: int = 2
    # -- the onset -----------------------------------------------------------------------------
    # relative width of the follower's onset bracket ([wrinkling] onset_tol)
    onset_tol: float = 1e-3
    # relative bracket down to which the bisection goes on while more than one cos / sin pair is
    # unstable: the neutral curve delta_c(m) is flat, the first m to cross is the critical one
    pair_tol: float = 1e-7
    # where the onset bracket's trial depths go: "count" aims at the first cos / sin pair's
    # window by the negative-eigenvalue count N (N^2 grows linearly past the onset; midpoints
    # where that estimate is missing or stalls), "bisection" (the default: on the default scene
    # "count" took 8 trials for 11 but the same 24 factorizations) halves always
    onset_trials: str = "bisection"
    # -- the switch and the kicks --------------------------------------------------------------
    # perturbations per step before a saddle is kept and reported ([wrinkling] max_kicks)
    max_kicks: int = 3
    # the switch's amplitudes, x (amplitude delta_s), tried in turn: near onset the branch is
    # soft and damped Newton may stall from a small one; a larger starts further down the slope
    switch_amplitudes: tuple = (1.0, 3.0)
    # the amplitude-equation minimizer's factor (wrinkle_amplitude): the frozen-mode quartic is
    # too stiff, 2 covers a softening up to 4x and starts Newton just above the minimum
    slaving: float = 2.0
    # damped-Newton iterations of switch_branch (soft modes near onset: tens of iterations)
    switch_max_iter: int = 200
    # asymmetry above which switch_branch reports its result as wrinkled
    wrinkled_asymmetry: float = 1e-6
    # smallest depth (l_p^2 / R) a kick's amplitude scales with: a kick at delta ~ 0 is not zero
    min_kick_depth: float = 1e-3
    # relative energy rise (x max(1, |E|)) above which a kick's slide counts as having climbed
    energy_rise: float = 1e-12
    # -- the slide off a saddle ----------------------------------------------------------------
    # damped-Newton iterations per chunk of a slide at least (soft modes: the step's max_iter
    # is often too few)
    slide_chunk: int = 100
    # damped-Newton iterations a slide may take in all: a reorganizing pattern crawls for
    # hundreds of iterations while its energy falls
    slide_max_iterations: int = 300
    # a chunk made progress when its residual fell below this fraction of its second half's start
    slide_residual_drop: float = 0.5

    def __post_init__(self):
        own = "FollowOptions"
        for name in ("asymmetry_tol", "neutral_eigenvalue", "singular_eigenvalue", "rtol",
                     "onset_tol", "pair_tol", "slaving", "wrinkled_asymmetry", "min_kick_depth",
                     "energy_rise", "chord_contraction"):
            value = getattr(self, name)
            _require(isinstance(value, (int, float)) and value > 0, own, name, value,
                     "a positive number")
        for name in ("eigenpairs", "bisection_max_iter", "step_max_iter", "switch_max_iter",
                     "slide_chunk", "slide_max_iterations"):
            value = getattr(self, name)
            _require(isinstance(value, int) and value >= 1, own, name, value,
                     "an integer >= 1")
        for name in ("plain_failures", "max_kicks"):
            value = getattr(self, name)
            _require(isinstance(value, int) and value >= 0, own, name, value,
                     "an integer >= 0")
        _require(isinstance(self.imprint_factor, (int, float)) and self.imprint_factor >= 1,
                 own, "imprint_factor", self.imprint_factor, ">= 1")
        _require(self.eigenpairs >= 2, own, "eigenpairs", self.eigenpairs,
                 ">= 2 (a cos / sin pair)")
        _require(self.divergence_factor > 1, own, "divergence_factor", self.divergence_factor,
                 "> 1 (a growth of the residual)")
        _require(self.onset_tol < 1, own, "onset_tol", self.onset_tol, "< 1 (relative)")
        _require(self.chord_contraction < 1, own, "chord_contraction", self.chord_contraction,
                 "< 1 (a chord step must shrink the residual)")
        _require(self.pair_tol < 1, own, "pair_tol", self.pair_tol, "< 1 (relative)")
        _require(self.onset_trials in ("count", "bisection"), own, "onset_trials",
                 self.onset_trials, "one of 'count', 'bisection'")
        _require(0 < self.slide_residual_drop < 1, own, "slide_residual_drop",
                 self.slide_residual_drop, "in (0, 1)")
        _require(len(self.switch_amplitudes) >= 1 and all(a > 0 for a in self.switch_amplitudes),
                 own, "switch_amplitudes", self.switch_amplitudes,
                 "a non-empty tuple of positive factors")


#: The follower's defaults (a shared frozen instance, for keyword defaults).
FOLLOW_DEFAULTS = FollowOptions()


# --------------------------------------------------------------------------------------------
# Dynamic relaxation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DynamicOptions:
    """The dynamic-relaxation indentation (:func:`femshell.solve.dynamic.dynamic_indent`;
    ``docs/method.md``, "Dynamic relaxation"): backward Euler on ``M x'' + alpha M x' + R = 0``.

    Times are in the unit the lumped mass sets (areal density 1: ``omega^2`` is the tangent's
    eigenvalue per unit area); depths in ``delta``; energies in the model's energy unit.
    """

    # mass-proportional damping alpha: critical for a mode of frequency omega at alpha = 2 omega
    alpha: float = 2.0
    # first time step (and the step the ramp starts with)
    dt: float = 0.25
    # below this a failed step ends the path (PathFailure)
    dt_min: float = 1e-4
    # the largest step a fast convergence may grow to (= dt: the ramp keeps its time step)
    dt_max: float = 0.25
    # indentation rate d(delta)/dt of the ramp
    ramp_rate: float = 0.02
    # std of the seeded white noise added to the free W vertex values of the initial state
    noise: float = 0.0
    # seed of that noise
    seed: int = 0
    # depth the ramp starts from, reached quasi-statically (0: from the pressurized state)
    start_depth: float = 0.0
    # areal mass density of the lumped mass (value dofs; derivative dofs HRZ-scaled)
    density: float = 1.0
    # a held depth is relaxed when KE <= relax_tol x SE (then Newton polishes it)
    relax_tol: float = 1e-8
    # the longest a depth is held for its motion to relax (then polished as it is)
    max_hold_time: float = 200.0
    # KE / SE above this during the ramp is warned about: the ramp is not quasi-static
    ke_se_warn: float = 0.1
    # every this-many-th time step is reported (a steps.csv row), and each ramp's and hold's
    # last: a long path's rows cost a rewrite of steps.csv each
    record_every: int = 1
    # a time step's modified Newton converged at scaled dynamic residual <= step_rtol
    step_rtol: float = 1e-9
    # modified-Newton iterations before a time step fails (and is retried with dt x shrink)
    max_iter: int = 30
    # a residual ratio above this over one iteration refactorizes the iteration matrix
    refactor_ratio: float = 0.5
    # a step converged in at most this many iterations lets dt grow (x growth, up to dt_max)
    fast_iterations: int = 4
    # growth of dt after a fast step
    growth: float = 1.5
    # a failed step is retried with dt x shrink
    shrink: float = 0.5

    def __post_init__(self):
        own = "DynamicOptions"
        for name in ("dt", "dt_min", "dt_max", "ramp_rate", "density", "relax_tol",
                     "max_hold_time", "ke_se_warn", "step_rtol"):
            value = getattr(self, name)
            _require(isinstance(value, (int, float)) and value > 0, own, name, value,
                     "a positive number")
        for name in ("alpha", "noise", "start_depth"):
            value = getattr(self, name)
            _require(isinstance(value, (int, float)) and value >= 0, own, name, value,
                     "a number >= 0")
        _require(self.dt_min <= self.dt, own, "dt_min", self.dt_min, f"<= dt = {self.dt!r}")
        _require(self.dt <= self.dt_max, own, "dt_max", self.dt_max, f">= dt = {self.dt!r}")
        _require(isinstance(self.seed, int) and self.seed >= 0, own, "seed", self.seed,
                 "an integer >= 0")
        for name in ("max_iter", "record_every"):
            value = getattr(self, name)
            _require(isinstance(value, int) and value >= 1, own, name, value, "an integer >= 1")
        _require(isinstance(self.fast_iterations, int) and self.fast_iterations >= 0, own,
                 "fast_iterations", self.fast_iterations, "an integer >= 0")
        _require(0 < self.refactor_ratio < 1, own, "refactor_ratio", self.refactor_ratio,
                 "in (0, 1)")
        _require(self.growth >= 1, own, "growth", self.growth, ">= 1")
        _require(0 < self.shrink < 1, own, "shrink", self.shrink, "in (0, 1)")
