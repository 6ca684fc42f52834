"""Every tuning rule of the solvers in one place: frozen dataclasses, one comment per field,
validated on construction.

The defaults are the values the solvers were tuned to; a scene reaches the fields a user may
want to set through its ``[solver]`` and ``[wrinkling]`` sections (the generated key table in
``docs/user-guide.md``).  Each class belongs to one solver layer:

- :class:`NewtonOptions` -- damped Newton and its stopping rules (:mod:`femshell.solve.newton`);
- :class:`StepControl` -- the indentation step length (:mod:`femshell.solve.path`);
- :class:`FollowOptions` -- following the shell past the threshold (:mod:`femshell.wrinkling`).
"""

from __future__ import annotations

from dataclasses import dataclass


class OptionsError(ValueError):
    """An option out of its range; the message names the field, the value and the fix."""


def _require(ok: bool, owner: str, name: str, value, rule: str) -> None:
    """Raise :class:`OptionsError` naming ``owner.name = value`` and the rule it breaks."""
    if not ok:
        raise OptionsError(f"{owner}.{name} = {value!r}: must be {rule}")


# --------------------------------------------------------------------------------------------
# Newton
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Step control
# --------------------------------------------------------------------------------------------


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
    # consecutive plain-Newton failures answered by a shorter step before damped Newton takes
    # over: damped Newton near a saddle slides off the branch
    plain_failures: int = 2
    # -- the onset -----------------------------------------------------------------------------
    # relative width of the follower's onset bracket ([wrinkling] onset_tol)
    onset_tol: float = 1e-3
    # relative bracket down to which the bisection goes on while more than one cos / sin pair is
    # unstable: the neutral curve delta_c(m) is flat, the first m to cross is the critical one
    pair_tol: float = 1e-7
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
                     "energy_rise"):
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
        _require(self.eigenpairs >= 2, own, "eigenpairs", self.eigenpairs,
                 ">= 2 (a cos / sin pair)")
        _require(self.divergence_factor > 1, own, "divergence_factor", self.divergence_factor,
                 "> 1 (a growth of the residual)")
        _require(self.onset_tol < 1, own, "onset_tol", self.onset_tol, "< 1 (relative)")
        _require(self.pair_tol < 1, own, "pair_tol", self.pair_tol, "< 1 (relative)")
        _require(0 < self.slide_residual_drop < 1, own, "slide_residual_drop",
                 self.slide_residual_drop, "in (0, 1)")
        _require(len(self.switch_amplitudes) >= 1 and all(a > 0 for a in self.switch_amplitudes),
                 own, "switch_amplitudes", self.switch_amplitudes,
                 "a non-empty tuple of positive factors")


#: The follower's defaults (a shared frozen instance, for keyword defaults).
FOLLOW_DEFAULTS = FollowOptions()
