"""Stability along the axisymmetric path and the onset of wrinkling (its bracket, m_c).

Rule: a state is unstable when its reduced tangent has a negative eigenvalue (inertia) or it has
left the axisymmetric branch (``asymmetry > FollowOptions.asymmetry_tol``).  Why: a damped
Newton step past ``δ_c`` may slide off the saddle by itself onto a stable wrinkled state, whose
inertia alone would read as stable.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from femshell.fem.model import EquilibriumProblem
from femshell.options import FOLLOW_DEFAULTS, FollowOptions
from femshell.solve.linalg import factorize
from femshell.solve.newton import NewtonFailure, newton
from femshell.solve.path import indent, indenter_dofs
from femshell.solve.stability import lowest_eigenpairs
from femshell.wrinkling.diagnostics import axisymmetry_defect, wave_number

log = logging.getLogger(__name__)

#: Columns :class:`OnsetMonitor` adds to each step record (for ``steps.csv``).
STABILITY_COLUMNS = ("negative_eigenvalues", "lowest_eigenvalue", "lowest_wave_number",
                     "asymmetry", "branch", "stability_wall_s")

#: A state whose :func:`axisymmetry_defect` exceeds this has left the axisymmetric branch
#: (:attr:`FollowOptions.asymmetry_tol`).
ASYMMETRY_TOL = FOLLOW_DEFAULTS.asymmetry_tol

#: A wrinkled equilibrium's single negative eigenvalue this small in magnitude is the pattern's
#: neutral rotation, not a saddle (:attr:`FollowOptions.neutral_eigenvalue`).
NEUTRAL_EIGENVALUE = FOLLOW_DEFAULTS.neutral_eigenvalue


def indenter_constraints(model, constraints, x_p, kind, punch_radius):
    """``delta -> Constraints`` of the indented cap (as :func:`femshell.solve.path.indent`
    builds them): the indenter's dofs prescribed at ``x_p - delta * shift``."""
    dofs, s = indenter_dofs(model, kind, punch_radius)
    base, shift = np.asarray(x_p)[dofs], s[dofs]
    return lambda delta: constraints.with_prescribed(dofs, base - delta * shift)


def branch_asymmetry(model, x, reference=None, options: FollowOptions = FOLLOW_DEFAULTS):
    """:func:`axisymmetry_defect` of ``x`` with the follower's rules: against the axisymmetric
    ``reference`` at the same depth (None: the rotation average alone), locked wave numbers
    counting past ``options.imprint_factor`` times its imprint plus
    ``options.wrinkled_asymmetry``."""
    return axisymmetry_defect(model, x, reference=reference,
                              imprint_factor=options.imprint_factor,
                              imprint_floor=options.wrinkled_asymmetry)


def _inertia(K):
    """``(factor, negative, singular)`` of the reduced tangent ``K``: its factorization, the
    negative-eigenvalue count (None where the backend gives no inertia) and whether it raised
    as singular (then factor and count are None)."""
    try:
        factor = factorize(K)
        negative = None if factor.inertia is None else int(factor.inertia[1])
        return factor, negative, False
    except np.linalg.LinAlgError:        # a zero eigenvalue: at (or on) a bifurcation
        return None, None, True


def equilibrium_stability(model, cons, x, k, radii, eigen=True, keep=None, reference=None,
                          options: FollowOptions = FOLLOW_DEFAULTS):
    """Stability record of the equilibrium ``x`` (shape (n_dofs,)) under ``cons``, and
    ``(vals, modes)`` (the ``k`` lowest eigenpairs, modes global; ``[nan], None`` unless
    ``eigen`` or the inertia is missing).

    The record has ``negative_eigenvalues`` (inertia), ``lowest_eigenvalue`` (Jacobi metric),
    ``lowest_wave_number``, ``asymmetry`` and ``stability_wall_s``.  Without an inertia the
    count is that of the eigenvalues below zero; a singular tangent's zero eigenvalue
    (``|λ| <= singular_eigenvalue * max |λ|``) counts as unstable on the axisymmetric branch (a
    bifurcation point) but not on a wrinkled state, where rotating the pattern is neutral.

    ``keep``: a dict that receives the tangent ``"tangent"``, its reduction ``"K"`` and the
    reduction's ``"factor"`` (the one that gave the inertia; None where the factorization found
    the tangent singular), for a later :func:`femshell.solve.stability.nearest_eigenpair` or
    :func:`femshell.solve.path.tangent_predictor`.

    ``reference``: the discrete axisymmetric branch at this depth (e.g. the predictor a
    bisection point was solved from), against which :func:`axisymmetry_defect` also measures
    the wave numbers its rotation average cannot see; None: the rotation average alone."""
    t0 = time.perf_counter()
    tangent = model.tangent(x)
    K = model.reduce_tangent(tangent, cons)
    factor, negative, singular = _inertia(K)
    if keep is not None:
        # also when singular (factor None): a wrinkled state's tangent can be singular to
        # round-off (the pattern's rotation), and the next predictor still wants it
        keep.update(tangent=tangent, K=K, factor=factor)
    del factor                           # (else its PARDISO slot stays taken)
    vals, modes, m = np.array([np.nan]), None, -1
    if eigen or negative is None:
        vals, vecs = lowest_eigenpairs(K, k=k)   # shifted by -1e-6: K - σD is regular
        modes = cons.Z @ vecs
        m = wave_number(model, modes[:, 0], radii)
    asymmetry = branch_asymmetry(model, x, reference, options)
    if negative is None:                 # no inertia: the signs of the eigenvalues
        scale = np.abs(vals).max()
        wrinkled = asymmetry > options.asymmetry_tol
        zero = options.singular_eigenvalue
        threshold = (-zero if wrinkled else zero) * scale if singular else 0.0
        negative = int(np.sum(vals < threshold))
    rec = dict(negative_eigenvalues=int(negative), lowest_eigenvalue=float(vals[0]),
               lowest_wave_number=int(m), asymmetry=asymmetry,
               stability_wall_s=time.perf_counter() - t0)
    return rec, vals, modes


def axisymmetric_newton(model, constraints, x0, rtol=None, max_iter=None,
                        options: FollowOptions = FOLLOW_DEFAULTS, factor=None):
    r"""Plain (undamped, unshifted) Newton from an axisymmetric predictor to the nearby
    equilibrium, stable or not.

    Rule: solve with the indefinite tangent itself.  Why: damped Newton's Levenberg--Marquardt
    shift amplifies the round-off wrinkle components at a saddle by up to ``1/μ`` per
    iteration, while plain Newton from a good predictor converges quadratically to the
    axisymmetric saddle.  Use it from predictors O(step²) close (interpolation between
    converged states).  Each iteration first tries the chord step on the newest factorization
    at hand (:func:`_chord_or_newton`).

    Parameters
    ----------
    model, constraints
        Shell and constraints (with the indenter) of the depth solved for.
    x0 : ndarray, shape (n_dofs,)
        Predictor (global).
    rtol : float, default ``options.rtol``
        On the scaled residual ``‖R_y‖ / ‖Zᵀ load‖``, as :func:`femshell.solve.newton.newton`.
    max_iter : int, default ``options.bisection_max_iter``
    options : FollowOptions
        Also ``divergence_factor``: the residual growth that stops the iteration, and
        ``chord_contraction``.
    factor : Factor, optional
        A factorization of a nearby tangent reduced by constraints of the same free dofs (the
        stability check's of the last converged state) for the first chord step.  Consumed:
        freed once a fresh one replaces it, so that the shared solver's two PARDISO slots
        never run out (a third live factor costs a new symbolic analysis).

    Returns
    -------
    x : ndarray, shape (n_dofs,)
    iterations : int
        Newton iterations on fresh factorizations (``max_iter`` caps them; the chord steps
        between them, each shrinking the residual ``1 / chord_contraction``-fold, are at most
        ``CHORD_BUDGET * max_iter`` in all, and are in the failure's history).
    residual : float

    Raises
    ------
    femshell.solve.newton.NewtonFailure
        If the residual grows or ``max_iter`` is reached (the predictor was too far).
    """
    rtol = options.rtol if rtol is None else rtol
    max_iter = options.bisection_max_iter if max_iter is None else max_iter
    problem = EquilibriumProblem(model, constraints)
    y = constraints.restrict(x0)
    g = problem.gradient(y)
    res = np.linalg.norm(g) / problem.residual_scale
    history = [dict(iteration=0, residual=res)]
    fresh, it = 0, 0
    while res > rtol and fresh < max_iter and it < CHORD_BUDGET * max_iter:
        it += 1
        y, g, new, factor, refactorized = _chord_or_newton(problem, y, g, res, factor,
                                                           options.chord_contraction)
        fresh += refactorized
        history.append(dict(iteration=it, residual=new, chord=not refactorized))
        if new > options.divergence_factor * res and new > rtol:
            factor.free()
            raise NewtonFailure(f"axisymmetric_newton: residual grew from {res:.2e} to {new:.2e} "
                                f"at iteration {it}; the predictor is too far (smaller bracket)",
                                y, history)
        res = new
    if factor is not None:
        factor.free()
    if res <= rtol:
        return constraints.expand(y), fresh, res
    raise NewtonFailure(f"axisymmetric_newton: no convergence in {fresh} Newton iterations ({it} "
                        f"with chord steps; scaled residual {res:.2e} > rtol {rtol:g})", y,
                        history)


def _chord_or_newton(problem, y, g, res, factor, contraction):
    """One plain-Newton iteration from ``y`` (gradient ``g``, scaled residual ``res``):
    ``(y, g, res, factor, refactorized)`` after it.

    Rule: the chord step ``-F⁻¹ g`` on the kept factorization ``F`` where it cuts the residual
    to ``<= contraction * res``, else the Newton step on a fresh factorization of the tangent
    at ``y``, which is kept for the next iteration.  Why: near convergence the tangent barely
    changes, and a solve with an old factor costs a small fraction of a new factorization; a
    refused chord step costs one solve and one residual.  ``refactorized``: a Newton
    iteration, as the iteration cap and the step control count them.  A refused factor is
    freed before the fresh one is made."""
    scale = problem.residual_scale
    if factor is not None:
        y_c = y - factor.solve(g)
        g_c = problem.gradient(y_c)
        r_c = np.linalg.norm(g_c) / scale
        if r_c <= contraction * res:
            return y_c, g_c, r_c, factor, False
        factor.free()                   # its slot for the fresh one
    factor = factorize(problem.hessian(y))
    y = y - factor.solve(g)
    g = problem.gradient(y)
    return y, g, np.linalg.norm(g) / scale, factor, True


#: Iterations, chord steps included, that plain Newton may take: this x its ``max_iter``
CHORD_BUDGET = 3


class Bracketed(Exception):
    """Raised from :class:`OnsetMonitor` (``stop=True``) to stop
    :func:`~femshell.solve.path.indent` at the first unstable step."""


class OnsetMonitor:
    r"""``on_step`` callback for :func:`femshell.solve.path.indent`: stability at every
    converged step.

    Adds the :data:`STABILITY_COLUMNS` to each step record (in place, so the records the path
    returns and passes on carry them), keeps the last two stable axisymmetric steps and the
    first unstable one, and, with ``stop=True``, stops the path there (:class:`Bracketed`).

    A step is *unstable* when the reduced tangent has a negative eigenvalue, or when Newton has
    left the axisymmetric branch (``asymmetry > asymmetry_tol``): the continuation's damped
    Newton does so by itself once the axisymmetric state is a saddle and a step needs many
    iterations, and it then lands on a stable wrinkled state.

    Parameters
    ----------
    model, constraints
        The shell and its clamped-edge constraints (without the indenter).
    pressurized_state : ndarray, shape (n_dofs,)
        Equilibrium at ``δ = 0`` (the indenter's reference).
    kind, punch_radius
        Indenter, as in :func:`femshell.solve.path.indenter_dofs`.  Default point.
    k : int, default ``options.eigenpairs``
        Lowest eigenpairs computed per step (``eigen=True``).
    eigen : bool, default True
        Compute the lowest eigenpairs (cost: a shift-invert Lanczos, roughly the price of one
        to two more factorizations) as well as the inertia at each step.
    check_from : float, default 0
        Skip steps with ``δ < check_from`` (their records get no stability columns).
    radii : array_like, optional
        Rings for the wave number (:func:`azimuthal_power`).
    stop : bool, default True
        Stop the path at the first unstable step.
    asymmetry_tol : float, default ``options.asymmetry_tol``
    on_step : callable, optional
        Called after the stability check as ``on_step(record, x)`` (e.g. the runner's writer).
    options : FollowOptions

    Attributes
    ----------
    records : list of dict
        Every record seen (with the stability columns where checked).
    stable, previous_stable : tuple ``(delta, x)`` or None
        Last (and last but one) stable axisymmetric step before the first unstable one.
    unstable : tuple ``(delta, x)`` or None
        First unstable step.
    """

    def __init__(self, model, constraints, pressurized_state, kind="point", punch_radius=None,
                 k=None, eigen=True, check_from=0.0, radii=None, stop=True,
                 asymmetry_tol=None, on_step=None, options: FollowOptions = FOLLOW_DEFAULTS):
        self.model, self.options = model, options
        self.constraints_at = indenter_constraints(model, constraints, pressurized_state, kind,
                                                   punch_radius)
        self.k = int(options.eigenpairs if k is None else k)
        self.eigen, self.check_from = bool(eigen), float(check_from)
        self.radii, self.stop, self.on_step = radii, bool(stop), on_step
        self.asymmetry_tol = float(options.asymmetry_tol if asymmetry_tol is None
                                   else asymmetry_tol)
        self.records = []
        self.previous_stable = None
        self.stable = (0.0, np.asarray(pressurized_state, dtype=float))
        self.unstable = None

    def __call__(self, record, x):
        delta = float(record["delta"])
        if delta >= self.check_from:
            record.update(self._check(delta, x))
            if self.unstable is None:
                if record["negative_eigenvalues"] == 0 and record["branch"] == "axisymmetric":
                    self.previous_stable, self.stable = self.stable, (delta, x)
                else:
                    self.unstable = (delta, x)
        elif self.unstable is None:
            self.previous_stable, self.stable = self.stable, (delta, x)
        self.records.append(record)
        if self.on_step is not None:
            self.on_step(record, x)
        if self.stop and self.unstable is not None and self.unstable[0] == delta:
            raise Bracketed

    def _check(self, delta, x):
        """The stability columns of the step to ``delta`` with state ``x``, ``branch``
        included."""
        rec, _, _ = equilibrium_stability(self.model, self.constraints_at(delta), x, self.k,
                                          self.radii, self.eigen, options=self.options)
        rec["branch"] = ("axisymmetric" if rec["asymmetry"] <= self.asymmetry_tol
                         else "left axisymmetric")
        log.info("stability: delta %.6g  negative %d  lowest %.3e (m = %d)  asymmetry "
                 "%.1e  %.1f s", delta, rec["negative_eigenvalues"], rec["lowest_eigenvalue"],
                 rec["lowest_wave_number"], rec["asymmetry"], rec["stability_wall_s"])
        return rec


@dataclass
class Onset:
    r"""Onset of wrinkling located on the 2D axisymmetric path.

    Attributes
    ----------
    delta_c : float
        Critical depth, the midpoint of ``bracket`` (units of ``l_p²/R``).
    m_c : int
        Dominant azimuthal wave number of ``mode``.
    lowest_eigenvalue : float
        Lowest eigenvalue of the reduced tangent (Jacobi metric) at ``mode_delta``: negative at
        the unstable end, ~0⁺ at the stable end.
    bracket : tuple of float
        ``(δ_stable, δ_unstable)``: the last depth with a stable axisymmetric equilibrium and the
        first without one (a negative eigenvalue, or Newton left the branch);
        ``bracket[1] - bracket[0] <= tol * bracket[1]``, narrower where needed to isolate the
        first unstable ``cos / sin`` pair (``pair_tol`` of :func:`locate_onset`).
    mode : ndarray, shape (n_dofs,)
        Lowest eigenvector of the axisymmetric state at ``mode_delta`` as a global vector
        (constrained dofs zero): at ``bracket[1]`` if the axisymmetric state there was
        obtained, else at ``bracket[0]`` (where, just below ``δ_c``, the critical mode is the
        softest).
    mode_delta : float
    state : ndarray, shape (n_dofs,)
        Axisymmetric equilibrium at ``mode_delta``.
    negative : int
        Negative-eigenvalue count at ``mode_delta`` (2 for a ``cos / sin`` pair, 0 at the
        stable end).
    eigenvalues : ndarray, shape (k,)
        Lowest eigenvalues at ``mode_delta``; ``wave_numbers`` those of their modes.
    wave_numbers : ndarray of int, shape (k,)
    m_departure : int
        Where Newton left the axisymmetric branch inside the final bracket's unstable side: the
        wave number of the departure ``W - W_predictor`` (-1 if it never left).
    departure : tuple ``(x, x_predictor)`` or None
        Where the bracket's unstable end ``bracket[1]`` is a state that left the branch: that
        equilibrium (a wrinkled state just past the onset) and its axisymmetric predictor.
    locked : bool
        That state left the branch in a wave number ``m = 0 mod`` the mesh's rotation order
        only (:func:`femshell.wrinkling.diagnostics.locked_harmonic_excess`): the mesh's imprint
        makes that bifurcation imperfect, the wrinkle grows continuously out of the branch, and
        the bracket stops at ``tol``.
    steps : list of dict
        Stability records: the path steps (``stage = "indent"``) and the bisection points
        (``stage = "bisect"``), each with ``delta`` and the :data:`STABILITY_COLUMNS`, plus
        ``branch`` and ``newton_iterations``.
    wall_s : float
        Wall time of the search (path walk, if any, and bisection).
    """

    delta_c: float
    m_c: int
    lowest_eigenvalue: float
    bracket: tuple
    mode: np.ndarray = field(repr=False)
    mode_delta: float = float("nan")
    state: np.ndarray = field(repr=False, default=None)
    negative: int = 0
    eigenvalues: np.ndarray = field(repr=False, default=None)
    wave_numbers: np.ndarray = field(repr=False, default=None)
    m_departure: int = -1
    departure: tuple = field(repr=False, default=None)
    locked: bool = False
    steps: list = field(repr=False, default_factory=list)
    wall_s: float = 0.0

    def summary(self) -> dict:
        """JSON-ready scalars: ``delta_c, m_c, lowest_eigenvalue, bracket, mode_delta,
        negative, eigenvalues, wave_numbers, m_departure, wall_s``."""
        return dict(delta_c=self.delta_c, m_c=self.m_c, lowest_eigenvalue=self.lowest_eigenvalue,
                    bracket=list(self.bracket), mode_delta=self.mode_delta,
                    negative=self.negative, eigenvalues=[float(v) for v in self.eigenvalues],
                    wave_numbers=[int(m) for m in self.wave_numbers],
                    m_departure=self.m_departure, wall_s=self.wall_s)


class OnsetNotFound(RuntimeError):
    """No instability up to the deepest depth walked; carries the stability ``steps``."""

    def __init__(self, message, steps):
        super().__init__(message)
        self.steps = steps



def _bracket_predictor(d, lo, x_lo, previous, axi_hi):
    """Axisymmetric predictor at the trial depth ``d`` from the bracket's states.

    Rule: the quadratic through ``previous``, ``(lo, x_lo)`` and the axisymmetric unstable end
    ``axi_hi`` where all three exist, else the chord to ``axi_hi``, else the secant from
    ``previous``, else ``x_lo``.  Why: the branch is smooth, and the quadratic is O(w³) from a
    bracket of width w where the chord is O(w²), so Newton needs fewer iterations."""
    if axi_hi is not None and previous is not None:
        (p, x_p), h, x_h = previous, axi_hi[0], axi_hi[1]
        return (x_p * ((d - lo) * (d - h) / ((p - lo) * (p - h)))
                + x_lo * ((d - p) * (d - h) / ((lo - p) * (lo - h)))
                + x_h * ((d - p) * (d - lo) / ((h - p) * (h - lo))))
    if axi_hi is not None:
        return x_lo + (axi_hi[1] - x_lo) * (d - lo) / (axi_hi[0] - lo)
    if previous is not None:
        return x_lo + (x_lo - previous[1]) * (d - lo) / (lo - previous[0])
    return x_lo


def _bracket_open(lo, hi, negative_hi, tol, pair_tol):
    """Whether to bisect on: the bracket is wider than ``tol`` (relative), or, down to
    ``pair_tol``, its unstable end is not known to hold a single ``cos / sin`` pair
    (``negative_hi`` None where that end left the branch; 0 where it left in a locked wave
    number, which no narrower bracket isolates)."""
    if hi - lo > tol * hi:
        return True
    return (negative_hi is None or negative_hi > 2) and hi - lo > pair_tol * hi


def _count_line(points, p):
    """``(δ_c, c)`` of ``N^p = c (δ - δ_c)`` through the first two ``(depth, N)`` points."""
    (d1, n1), (d2, n2) = points[:2]
    c = (n2 ** p - n1 ** p) / (d2 - d1)
    return d1 - n1 ** p / c, c


def onset_by_count(counts):
    r"""``(δ_c, c, p)``: the onset depth, slope and exponent of the model ``N^p = c (δ - δ_c)``
    through the two shallowest unstable axisymmetric states whose negative-eigenvalue counts
    ``N`` grow; None without two such.

    ``counts``: ``(depth, N)`` pairs, ``N > 0``.  ``p = 2`` unless a third such state lies
    closer to the line with ``p = 1``.  Why: past the onset the unstable wave numbers fill the
    band where ``δ_c(m) < δ``; near its minimum the neutral curve is a parabola in ``m``, so the
    band's width, and ``N`` (two per ``m``, a ``cos / sin`` pair), grow as ``(δ - δ_c)^{1/2}``;
    far from it the curve is nearly linear in ``m`` and ``N`` grows linearly."""
    points = []
    for d, n in sorted(counts):
        if not points or n > points[-1][1]:
            points.append((d, n))
    if len(points) < 2:
        return None
    p = 2
    if len(points) >= 3:
        d3, n3 = points[2]
        misfit = {q: abs(c * (d3 - r) - n3 ** q) / n3 ** q
                  for q in (2, 1) for r, c in [_count_line(points, q)]}
        p = min(misfit, key=misfit.get)
    return (*_count_line(points, p), p)


#: The count the guided trial aims at: one ``cos / sin`` pair unstable
PAIR_COUNT = 2

#: Guided trials in a row that may each leave more than half the bracket before a bisection
STALLS = 2

#: A guided trial this fraction of the bracket or less from an end is a midpoint instead
EDGE_MARGIN = 0.01


class OnsetBracket:
    """The onset's depth bracket ``(lo, hi)`` being narrowed, and where its trials go.

    ``lo`` is stable and axisymmetric, ``hi`` unstable; ``negative_hi`` is ``hi``'s
    negative-eigenvalue count (None where unknown or where ``hi`` left the branch; 0 where it
    left in a locked wave number), ``counts`` the ``(depth, N)`` of the unstable axisymmetric
    depths seen.  :meth:`trial` gives the next depth, :meth:`stable`, :meth:`unstable` and
    :meth:`departed` take its outcome; :meth:`is_open` says whether to go on
    (:func:`_bracket_open`: ``tol`` and ``pair_tol`` relative).

    Trial rule (``rule = "count"``, while fewer than :data:`STALLS` guided trials in a row left
    more than half the bracket): where ``hi`` holds one ``cos / sin`` pair (``negative_hi`` 1 or
    2), ``tol / 2`` below it, to close the bracket from below; else where the count model
    (:func:`onset_by_count`) puts ``N = 2``, if that lies inside the bracket by more than
    :data:`EDGE_MARGIN` of its width; else (and with ``rule = "bisection"``) the midpoint.
    Why: the narrowing stops in the first pair's window, a bracket of width ``~2^p / c``, which
    the model hits from brackets 100x wider; where ``N^p`` is convex in depth the model's onset
    lies above the true one, and the guided trials close in from the unstable side."""

    def __init__(self, lo, hi, tol, pair_tol, rule=FOLLOW_DEFAULTS.onset_trials, counts=()):
        self.lo, self.hi, self.tol, self.pair_tol, self.rule = lo, hi, tol, pair_tol, rule
        self.negative_hi, self.counts = None, list(counts)
        self.stalls, self.guided, self._width = 0, False, hi - lo

    def is_open(self):
        return _bracket_open(self.lo, self.hi, self.negative_hi, self.tol, self.pair_tol)

    def trial(self):
        """The next trial depth (module rule above)."""
        lo, hi, tol = self.lo, self.hi, self.tol
        self._width, self.guided = hi - lo, False
        trial = None
        if self.rule == "count" and self.stalls < STALLS:
            if self.negative_hi is not None and 0 < self.negative_hi <= 2:
                trial = hi - 0.5 * tol * hi
            else:
                model = onset_by_count(self.counts)
                if model is not None:
                    delta_c, c, p = model
                    trial = delta_c + PAIR_COUNT ** p / c
        margin = EDGE_MARGIN * (hi - lo)
        if trial is not None and lo + margin < trial < hi - margin:
            self.guided = True
            return trial
        return 0.5 * (lo + hi)

    def _moved(self):
        left_over = self.hi - self.lo > 0.5 * self._width
        self.stalls = self.stalls + 1 if self.guided and left_over else 0

    def stable(self, depth):
        self.lo = depth
        self._moved()

    def unstable(self, depth, negative):
        self.hi, self.negative_hi = depth, int(negative)
        self.counts.append((depth, int(negative)))
        self._moved()

    def departed(self, depth, locked):
        self.hi, self.negative_hi = depth, 0 if locked else None
        self._moved()


def _bisection_point(model, cons, delta, guess, newton_options, asymmetry_tol, options,
                     factor=None):
    """``(x, iterations, residual)`` at one trial depth: plain Newton from ``guess`` (its first
    chord step on ``factor``, the last point's stability factorization), damped Newton as a
    fallback.  A damped Newton that failed after sliding off the branch counts as solved: that
    it slid off is the answer (sliding off a saddle along soft modes is slow)."""
    try:
        return axisymmetric_newton(model, cons, guess, rtol=newton_options["rtol"],
                                   options=options, factor=factor)
    except NewtonFailure:
        log.info("onset bisection: plain Newton failed at delta %.8g; damped Newton", delta)
    try:
        result = newton(EquilibriumProblem(model, cons), cons.restrict(guess), **newton_options)
    except NewtonFailure as err:
        x, iterations = cons.expand(err.state), len(err.history) - 1
        if branch_asymmetry(model, x, guess, options) <= asymmetry_tol:
            raise
        return x, iterations, float(err.history[-1]["residual"])
    return cons.expand(result.state), result.iterations, result.residual


def _bisection_record(model, cons, delta, solved, guess, k, radii, asymmetry_tol, options,
                      keep=None):
    """The stability record (``stage = "bisect"``) of a solved trial depth, whether its state
    left the axisymmetric branch and whether only in a locked wave number: measured against its
    axisymmetric predictor ``guess`` (the branch at that depth; :func:`axisymmetry_defect`), so
    that every ``m`` counts.  ``keep``: receives the inertia's factorization (as
    :func:`equilibrium_stability`'s)."""
    x, iterations, residual = solved
    rec, _, _ = equilibrium_stability(model, cons, x, k, radii, eigen=False, keep=keep,
                                      reference=guess, options=options)
    left = rec["asymmetry"] > asymmetry_tol
    locked = left and axisymmetry_defect(model, x) <= asymmetry_tol
    rec = dict(stage="bisect", delta=delta,
               newton_iterations=iterations, residual=residual,
               branch="left axisymmetric" if left else "axisymmetric", **rec)
    log.info("onset bisection: delta %.8g  negative %d  newton %d  asymmetry %.1e%s",
             delta, rec["negative_eigenvalues"], rec["newton_iterations"], rec["asymmetry"],
             "  (left in a locked wave number)" if locked else "")
    return rec, left, locked


def _onset_of_bracket(model, at, bracket, axi_hi, departure, steps, k, radii, t0, options):
    """The :class:`Onset` of the final bracket ``((lo, x_lo), hi)``: the eigenpairs of the
    axisymmetric state at the unstable end if it was obtained, else at the stable end."""
    (lo, x_lo), hi = bracket
    if axi_hi is not None and axi_hi[0] == hi:
        mode_delta, x_mode = axi_hi
    else:
        mode_delta, x_mode = lo, x_lo
    rec, vals, modes = equilibrium_stability(model, at(mode_delta), x_mode, k, radii, eigen=True,
                                             options=options)
    waves = np.array([wave_number(model, modes[:, j], radii) for j in range(modes.shape[1])])
    m_departure = -1 if departure is None else wave_number(model, departure[1] - departure[2],
                                                           radii)
    at_hi = departure is not None and departure[0] == hi
    locked = at_hi and departure[3]      # then the wrinkle that grew is the critical one
    onset = Onset(delta_c=0.5 * (lo + hi), m_c=m_departure if locked else int(waves[0]),
                  lowest_eigenvalue=float(vals[0]), bracket=(lo, hi), mode=modes[:, 0],
                  mode_delta=mode_delta, state=x_mode, negative=rec["negative_eigenvalues"],
                  eigenvalues=vals, wave_numbers=waves, m_departure=m_departure,
                  departure=departure[1:3] if at_hi else None, locked=locked,
                  steps=steps, wall_s=time.perf_counter() - t0)
    log.info("onset: delta_c = %.6g in [%.8g, %.8g], m_c = %d (mode at delta %.8g, lowest "
             "eigenvalue %.3e, %d negative), departure m = %d", onset.delta_c, lo, hi,
             onset.m_c, mode_delta, onset.lowest_eigenvalue, onset.negative, onset.m_departure)
    return onset


def locate_onset(model, constraints, pressurized_state, stable, unstable, previous=None,
                 kind="point", punch_radius=None, tol=1e-4, k=None, radii=None,
                 asymmetry_tol=None, pair_tol=None, newton_options=None,
                 options: FollowOptions = FOLLOW_DEFAULTS, negative_unstable=None):
    r"""Narrow the depth bracket between a stable axisymmetric equilibrium and an unstable
    state to the onset (trial depths by :class:`OnsetBracket`).

    Parameters
    ----------
    model, constraints, pressurized_state, kind, punch_radius
        As in :func:`find_onset`.
    stable : tuple ``(delta, x)``
        A stable axisymmetric equilibrium (``x`` shape (n_dofs,)).
    unstable : tuple ``(delta, x)``
        A deeper unstable one -- axisymmetric with a negative eigenvalue, or a state Newton
        reached after leaving the branch (then only its depth is used).
    previous : tuple ``(delta, x)``, optional
        An axisymmetric equilibrium shallower than ``stable``, for the predictor
        (:func:`_bracket_predictor`).
    tol : float, default 1e-4
        Stop when ``bracket[1] - bracket[0] <= tol * bracket[1]``.
    k : int, default ``options.eigenpairs``
        Eigenpairs computed at the end.
    radii : array_like, optional
        Rings for the wave number.
    asymmetry_tol : float, default ``options.asymmetry_tol``
    pair_tol : float, default ``options.pair_tol``
        Past ``tol``, the bisection goes on while the unstable end has more than one
        ``cos / sin`` pair of negative eigenvalues (more than 2), down to a relative bracket
        ``pair_tol``: the neutral curve ``δ_c(m)`` is so flat that several ``m`` cross within
        ``tol``, and the first to cross is the critical one.  ``pair_tol >= tol`` switches
        this off.
    newton_options : dict, optional
        For :func:`femshell.solve.newton.newton` (default ``rtol = options.rtol``).
    options : FollowOptions
        Also ``onset_trials``: where the trial depths go (:class:`OnsetBracket`).
    negative_unstable : int, optional
        The negative-eigenvalue count of ``unstable`` where it is axisymmetric (its stability
        check's), a first point of the count model.

    Returns
    -------
    Onset
        ``steps`` holds the bisection points (``stage = "bisect"``).

    Notes
    -----
    Each trial depth is solved from an axisymmetric predictor, so Newton takes a few
    iterations; a trial is unstable if its tangent has a negative eigenvalue or Newton left the
    branch anyway.  The eigenpairs are computed once, at the end.
    """
    t0 = time.perf_counter()
    (lo, x_lo), (hi, x_hi) = stable, unstable
    if not lo < hi:
        raise ValueError(f"stable depth {lo!r} must be below unstable depth {hi!r}")
    if not tol > 0:
        raise ValueError(f"tol={tol!r} must be positive (relative bracket width, e.g. 1e-4)")
    k = options.eigenpairs if k is None else k
    asymmetry_tol = options.asymmetry_tol if asymmetry_tol is None else asymmetry_tol
    pair_tol = options.pair_tol if pair_tol is None else pair_tol
    at = indenter_constraints(model, constraints, pressurized_state, kind, punch_radius)
    newton_kw = dict(rtol=options.rtol)
    newton_kw.update(newton_options or {})
    if previous is not None and not previous[0] < lo:
        previous = None
    # (a path step's state: the rotation average only, see locked_harmonic_excess)
    axi_hi = (hi, x_hi) if axisymmetry_defect(model, x_hi) <= asymmetry_tol else None
    departure, steps, kept = None, [], {}
    bracket = OnsetBracket(lo, hi, tol, pair_tol, options.onset_trials, counts=[
        (hi, int(negative_unstable))] if axi_hi is not None and negative_unstable else [])
    while bracket.is_open():
        mid = bracket.trial()
        log.debug("onset bracket [%.8g, %.8g], %s trial at %.8g (counts %s, stalls %d)",
                  lo, bracket.hi, "guided" if bracket.guided else "midpoint", mid,
                  bracket.counts, bracket.stalls)
        cons = at(mid)
        guess = _bracket_predictor(mid, lo, x_lo, previous, axi_hi)
        solved = _bisection_point(model, cons, mid, guess, newton_kw, asymmetry_tol, options,
                                  factor=kept.pop("factor", None))
        kept = {}            # (the last point's factor released before this point's inertia)
        rec, left, locked = _bisection_record(model, cons, mid, solved, guess, k, radii,
                                              asymmetry_tol, options, keep=kept)
        steps.append(rec)
        if rec["negative_eigenvalues"] == 0 and not left:
            previous, (lo, x_lo) = (lo, x_lo), (mid, solved[0])
            bracket.stable(mid)
        elif left:
            departure = (mid, solved[0], guess, locked)
            bracket.departed(mid, locked)
        else:
            axi_hi = (mid, solved[0])
            bracket.unstable(mid, rec["negative_eigenvalues"])
    kept.clear()
    return _onset_of_bracket(model, at, ((lo, x_lo), bracket.hi), axi_hi, departure, steps, k,
                             radii, t0, options)


def find_onset(model, constraints, pressurized_state, delta_max, kind="point", punch_radius=None,
               tol=1e-4, k=None, eigen=True, check_from=0.0, radii=None, on_step=None,
               asymmetry_tol=None, pair_tol=None, newton_options=None,
               options: FollowOptions = FOLLOW_DEFAULTS, **indent_options):
    r"""Walk the axisymmetric path, check stability at every step, and bisect for ``δ_c``.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    constraints : femshell.fem.model.Constraints
        Clamped-edge constraints (the indenter is added per depth).
    pressurized_state : ndarray, shape (n_dofs,)
        Equilibrium at full pressure, ``δ = 0`` (:func:`femshell.solve.path.pressurize`).
    delta_max : float
        Deepest depth walked (e.g. 1.1 x the 1D NT ``δ_c``).
    kind, punch_radius
        Indenter (default point).
    tol : float, default 1e-4
        Relative width of the final bracket (see ``pair_tol`` in :func:`locate_onset`).
    pair_tol : float, default ``options.pair_tol``
        Bisect on, past ``tol``, until a single ``cos / sin`` pair is unstable.
    k, eigen, check_from, radii, asymmetry_tol
        Stability checks along the path (:class:`OnsetMonitor`).
    on_step : callable, optional
        ``on_step(record, x)`` after each path step's stability check (records carry the
        :data:`STABILITY_COLUMNS` and ``branch``).
    newton_options : dict, optional
        For Newton in the path and the bisection (e.g. ``rtol``).
    options : FollowOptions
    **indent_options
        For :func:`femshell.solve.path.indent` (``initial_step``, ``max_step``, ``start``, ...).

    Returns
    -------
    Onset
        ``steps``: the path steps' records, then the bisection points'.

    Raises
    ------
    OnsetNotFound
        If every step up to ``delta_max`` is stable and axisymmetric.
    femshell.solve.path.PathFailure
        If the path itself stops.
    """
    t0 = time.perf_counter()
    newton_options = dict(newton_options or {})
    monitor = OnsetMonitor(model, constraints, pressurized_state, kind, punch_radius, k=k,
                           eigen=eigen, check_from=check_from, radii=radii, stop=True,
                           asymmetry_tol=asymmetry_tol, on_step=on_step, options=options)
    try:
        indent(model, constraints, pressurized_state, [delta_max], kind=kind,
               punch_radius=punch_radius, on_step=monitor, **indent_options, **newton_options)
    except Bracketed:
        pass
    path_steps = [dict(r) for r in monitor.records]
    if monitor.unstable is None:
        last = path_steps[-1] if path_steps else {}
        raise OnsetNotFound(
            f"no instability up to delta_max = {delta_max:g} (lowest eigenvalue there "
            f"{last.get('lowest_eigenvalue', float('nan')):.3e}, m = "
            f"{last.get('lowest_wave_number', -1)}); raise delta_max, or refine the mesh "
            "radially: a coarse one smears the hoop compression and is too stable", path_steps)
    onset = locate_onset(model, constraints, pressurized_state, monitor.stable, monitor.unstable,
                         previous=monitor.previous_stable, kind=kind, punch_radius=punch_radius,
                         tol=tol, k=monitor.k, radii=radii,
                         asymmetry_tol=monitor.asymmetry_tol, pair_tol=pair_tol,
                         newton_options=newton_options, options=options,
                         negative_unstable=path_steps[-1].get("negative_eigenvalues"))
    onset.steps = path_steps + onset.steps
    onset.wall_s = time.perf_counter() - t0
    return onset
