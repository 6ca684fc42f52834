"""Past the onset without following: a scene that asks for stability but not for
``[wrinkling] follow`` stops at the onset, located and reported, instead of halving steps that
cannot converge.

Rule: every converged indentation step is checked by the inertia of its reduced tangent; a step
that lands on an unstable state, or that fails to converge from a stable one while the
axisymmetric equilibrium at its depth (plain Newton, which stays on the branch) is unstable,
has crossed a bifurcation.  Why: past the onset damped Newton slides off the axisymmetric saddle
and never settles within a step's iterations, so halving the step only crawls towards the onset
(docs/method.md, "Past the onset without following").
"""

from __future__ import annotations

import logging

import numpy as np

from femshell.fem.model import EquilibriumProblem
from femshell.solve.newton import RTOL_STAGNATION, NewtonFailure, newton
from femshell.solve.path import indenter_dofs
from femshell.wrinkling.onset import (ASYMMETRY_TOL, axisymmetric_newton, locate_onset,
                                      equilibrium_stability)

log = logging.getLogger(__name__)


class OnsetCrossed(RuntimeError):
    """The indentation path crossed the wrinkling threshold of a scene that does not follow
    the shell past it.

    Attributes
    ----------
    stable, previous : tuple ``(delta, x)``
        The last converged stable step and the one before it (``x`` shape (n_dofs,)).
    unstable : tuple ``(delta, x)``
        The first depth found unstable: a converged step with negative eigenvalues, or the
        axisymmetric equilibrium (else the failed iterate) at the depth of a failed step.
    negative : int
        Negative eigenvalues of the reduced tangent there.
    """

    def __init__(self, stable, previous, unstable, negative):
        self.stable, self.previous, self.unstable = stable, previous, unstable
        self.negative = int(negative)
        super().__init__(f"the axisymmetric branch is unstable at delta = {unstable[0]:.6g} "
                         f"({self.negative} negative eigenvalues; stable at "
                         f"delta = {stable[0]:.6g})")


class StabilityGuard:
    """The ``follower`` of :func:`femshell.solve.path.indent` for ``[outputs] stability``
    without ``[wrinkling] follow``: plain damped Newton on each step, as the path's own, plus
    the inertia check that raises :class:`OnsetCrossed` at the threshold.

    Parameters
    ----------
    model, constraints, pressurized_state, kind, punch_radius
        As for :func:`femshell.solve.path.indent`.
    k : int, default 2
        Lowest eigenpairs of each step's reduced tangent (steps.csv ``lowest_eigenvalue``).
    """

    def __init__(self, model, constraints, pressurized_state, kind="point", punch_radius=None,
                 k=2):
        self.model, self.k = model, int(k)
        x_p = np.asarray(pressurized_state, dtype=float)
        dofs, s = indenter_dofs(model, kind, punch_radius)
        self._dofs, self._base, self._shift = dofs, x_p[dofs], s[dofs]
        self.stable, self.previous = (0.0, x_p), None

    def depth(self, cons) -> float:
        """The indentation depth ``delta`` that ``cons`` prescribes (least squares over the
        indenter's dofs: exact for the pole vertex and for a flat punch)."""
        drop = self._base - cons.x_D[self._dofs]
        return float(drop @ self._shift / (self._shift @ self._shift))

    def solve(self, cons, guess, retry=False, **newton_options):
        """Damped Newton from ``guess``; on failure, :class:`OnsetCrossed` if the depth is past
        a bifurcation, else the :class:`~femshell.solve.newton.NewtonFailure` itself."""
        newton_options.pop("on_chunk", None)
        newton_options.pop("resume", None)
        try:
            result = newton(EquilibriumProblem(self.model, cons), cons.restrict(guess),
                            **newton_options)
        except NewtonFailure as err:
            self._check_failed_step(cons, guess, err)
            raise
        settled = result.settled(newton_options.get("rtol_stagnation", RTOL_STAGNATION))
        return (cons.expand(result.state), result.iterations, result.residual, result.energy,
                settled, result.stop_reason)

    def after_step(self, cons, delta, x, **_checkpoints):
        """The stability columns of a converged step; :class:`OnsetCrossed` if it is unstable
        or has left the axisymmetric branch (damped Newton can slide off a saddle by itself,
        also onto a stable wrinkled state whose m is a multiple of the mesh's rotation order:
        that departure is measured against :meth:`branch_predictor`)."""
        rec, _, _ = equilibrium_stability(self.model, cons, x, self.k, None,
                                          reference=self.branch_predictor(delta))
        if rec["negative_eigenvalues"] > 0 or rec["asymmetry"] > ASYMMETRY_TOL:
            raise OnsetCrossed(self.stable, self.previous, (delta, x), rec["negative_eigenvalues"])
        self.previous, self.stable = self.stable, (delta, x)
        return x, rec

    def branch_predictor(self, delta):
        """The axisymmetric branch at ``delta`` extrapolated linearly from the last two stable
        steps (None before there are two): the reference that carries the mesh's own imprint,
        so a converged step whose locked harmonics grew far past it has left the branch."""
        if self.previous is None:
            return None
        (d1, x1), (d0, x0) = self.stable, self.previous
        return x1 + (delta - d1) / (d1 - d0) * (x1 - x0)

    def _check_failed_step(self, cons, guess, err):
        delta = self.depth(cons)
        try:       # the axisymmetric equilibrium at this depth, stable or not
            x, _, _ = axisymmetric_newton(self.model, cons, guess)
        except NewtonFailure:
            x = cons.expand(err.state)
        rec, _, _ = equilibrium_stability(self.model, cons, x, self.k, None, eigen=False)
        if rec["negative_eigenvalues"] > 0:
            log.warning("indent: the step to delta = %.6g failed past a bifurcation (%d "
                        "negative eigenvalues there)", delta, rec["negative_eigenvalues"])
            raise OnsetCrossed(self.stable, self.previous, (delta, x),
                               rec["negative_eigenvalues"]) from err


def onset_of_crossing(model, constraints, pressurized_state, crossed, kind="point",
                      punch_radius=None, tol=1e-3, newton_options=None) -> dict:
    """Bisect the onset inside the bracket an :class:`OnsetCrossed` gives; the JSON-ready
    record that ``summary.json`` keeps under ``onset`` (as the follower's: ``delta_c, m_c,
    bracket, ..., located``)."""
    try:
        onset = locate_onset(model, constraints, pressurized_state, crossed.stable,
                             crossed.unstable, previous=crossed.previous, kind=kind,
                             punch_radius=punch_radius, tol=tol, newton_options=newton_options)
    except NewtonFailure as err:       # a bracket point did not converge: the steps' bracket
        return dict(delta_c=0.5 * (crossed.stable[0] + crossed.unstable[0]), m_c=-1,
                    bracket=[crossed.stable[0], crossed.unstable[0]], located=False,
                    error=str(err))
    return dict(onset.summary(), located=True, steps=[dict(r) for r in onset.steps])
