r"""Onset of wrinkling along the axisymmetric path, and the switch to the wrinkled branch.

The indented cap first deforms axisymmetrically.  At the critical depth ``δ_c`` the axisymmetric
equilibrium stops being a minimum of the energy (paper, section 3: the near-threshold (NT)
analysis, whose 1D counterpart is :mod:`femshell.near_threshold`); past it the shell wrinkles
with ``m_c`` wrinkles around the pole.  This module does the same in 2D:

1. **Stability along the path** (:class:`OnsetMonitor`, an ``on_step`` for
   :func:`femshell.path.indent`): at each converged step the reduced tangent ``K_y = Zᵀ K Z`` is
   factorized and its negative eigenvalues counted (inertia, Sylvester's law).  Wrinkling modes
   come in degenerate ``cos mθ / sin mθ`` pairs, so a determinant changes sign twice at once and
   a sign test misses them; the count goes from 0 to 2.
2. **Bisection** (:func:`locate_onset`): between the last stable and the first unstable step,
   each trial depth is solved by *plain* Newton (:func:`axisymmetric_newton`; damped Newton
   only as a fallback) from the linear interpolation of the two bracketing axisymmetric states
   (or the secant through the last two stable ones), and classified by its inertia, until the
   bracket is below ``tol`` (relative).  ``m_c`` is the dominant azimuthal wave number of the
   lowest eigenvector at the unstable end of the final bracket (just past ``δ_c``).
3. **Branch switching** (:func:`switch_branch`): past ``δ_c``, an imperfection -- the critical
   mode or a seeded random field (:func:`imperfection`) -- is added to the axisymmetric state,
   and damped Newton (whose Levenberg--Marquardt shift keeps every step a descent step) slides
   down to the wrinkled equilibrium.
4. **Following the path** (:class:`BranchFollower`, the ``follower`` of
   :func:`femshell.path.indent` that ``[wrinkling] follow = true`` runs): all of the above along
   one continuation -- plain Newton on the branch, inertia at every step, the onset bisected, the
   switch just past ``δ_c``, a fresh perturbation whenever a later step lands on a saddle.

Does Newton stay on the axisymmetric branch past ``δ_c``?
--------------------------------------------------------
The polar mesh is invariant under rotation by one first-ring sector (:func:`mesh_rotation`;
``2π / 8``), and so are the assembled operators up to round-off: an axisymmetric predictor has
wrinkle components (``m`` not a multiple of 8) at round-off only, and plain Newton from it
stays on the axisymmetric branch (measured: asymmetry <= 2e-13 at every bisection point,
:func:`axisymmetry_defect`).  Damped Newton does not always: each iteration at a saddle is
Levenberg--Marquardt shifted (``μ ≥ 1e-4`` relative to ``diag K``) and amplifies the unstable
components by up to ``1 / μ``; a continuation step that needs many iterations past ``δ_c``
therefore slides off the saddle by itself onto the wrinkled branch (measured at ``tau = 60``,
cap 6: the step from ``δ = 3.36`` to ``3.96`` took 35 iterations and ended wrinkled, ``m = 12``,
asymmetry 1.4e-2, a minimum).  So a step (or bisection point) counts as unstable
when its tangent has a negative eigenvalue *or* its state has left the branch
(``asymmetry > ASYMMETRY_TOL``); the axisymmetric states used are always checked.  Blind spot:
wrinkles with ``m = 0 mod 8`` (16, 24) are mesh-invariant and invisible to the measure (on the
default cap with 512 sectors the path's damped Newton reached, at ``δ = 2.998``, a state with a
lowest eigenvalue 7e-12 of an ``m = 24`` mode, asymmetry 2.6e-9, and the next tangent was
singular).

Per-step records
----------------
:class:`OnsetMonitor` adds to each step record of :func:`~femshell.path.indent` (so that a
runner writes them to ``steps.csv``): ``negative_eigenvalues`` (inertia count),
``lowest_eigenvalue`` (Jacobi metric, see :func:`femshell.stability.lowest_eigenpairs`; NaN
where only the inertia was computed), ``lowest_wave_number`` (of the lowest mode; -1 where not
computed), ``asymmetry``, ``branch`` ("axisymmetric" or "left axisymmetric") and
``stability_wall_s``.

Cost: per checked step one extra factorization (inertia) and, with ``eigen=True``, a
shift-invert Lanczos; per bisection point a plain-Newton solve (1-3 iterations) and one
factorization.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .linalg import factorize
from .model import EquilibriumProblem
from .newton import ENERGY_ROUND_OFF, RTOL_STAGNATION, NewtonFailure, newton
from .path import indent, indenter_dofs
from .stability import lowest_eigenpairs, nearest_eigenpair

__all__ = ["Onset", "OnsetNotFound", "OnsetMonitor", "find_onset", "locate_onset",
           "azimuthal_power", "wave_number", "mesh_rotation", "axisymmetry_defect", "imperfection",
           "switch_branch", "wrinkle_amplitude", "axisymmetric_newton", "BranchFollower",
           "STABILITY_COLUMNS", "ASYMMETRY_TOL", "NEUTRAL_EIGENVALUE", "slide",
           "SLIDE_MAX_ITERATIONS"]

log = logging.getLogger(__name__)

#: Columns :class:`OnsetMonitor` adds to each step record (for ``steps.csv``).
STABILITY_COLUMNS = ("negative_eigenvalues", "lowest_eigenvalue", "lowest_wave_number",
                     "asymmetry", "branch", "stability_wall_s")

#: Default rings (l_p) on which wave numbers are read: the near-threshold wrinkles live in the
#: hoop-compressive band ``0.5 < ρ < 1.5`` (default cap, ``δ ≈ 3``); wider, since the spectrum
#: is weighted by the field's amplitude on each ring.
DEFAULT_RADII = np.linspace(0.2, 3.0, 57)

#: Damped-Newton iterations one slide off a perturbed saddle may take in all
#: (:func:`slide`): it goes on past ``[solver] max_iter`` in chunks of that many while each
#: chunk still lowers the energy.  Measured at tau = 944 (1.30M dofs), delta = 3.3725: the
#: slide from the m = 39 saddle ran its first 100 iterations at a residual of 5e-6 - 2e-4 while
#: the energy kept falling (1.2e-6 below the saddle by iteration 91, 6e-8 per iteration and
#: speeding up: the pattern reorganizing), and was abandoned there before this rule; with it
#: the slide went on (energy 2.8e-7 and 1.8e-6 lower over the second halves of the first two
#: chunks) and stopped at iteration 224, residual 4.7e-9, on a minimum 2.3e-5 below the saddle.
SLIDE_MAX_ITERATIONS = 300


# --------------------------------------------------------------------------------------------
# Diagnostics of a field on the polar mesh
# --------------------------------------------------------------------------------------------


def azimuthal_power(points, values, radii=None, n_theta=1024):
    r"""Azimuthal Fourier power of a nodal field, summed over rings (amplitude-weighted).

    Unlike :func:`femshell.stability.azimuthal_spectrum` the rings are *not* normalized, so rings
    where the field is negligible (outside the wrinkled band) do not add their round-off.

    Parameters
    ----------
    points : ndarray, shape (2, n)
        Vertex coordinates (l_p).
    values : ndarray, shape (n,)
        Nodal values (e.g. a mode's deflection).
    radii : array_like, shape (n_rings,), optional
        Ring radii (l_p), sampled at the nearest vertex; default :data:`DEFAULT_RADII`, clipped
        to the mesh.
    n_theta : int, default 1024
        Samples per ring.

    Returns
    -------
    ndarray, shape (n_theta // 2 + 1,)
        ``Σ_rings |ĉ_m|²`` for ``m = 0, 1, ...`` (units of ``values²``).
    """
    from .wrinkles import nearest_node_sampler, sample_rings

    points = np.asarray(points)
    r_max = float(np.max(np.hypot(points[0], points[1])))
    radii = DEFAULT_RADII if radii is None else np.asarray(radii, dtype=float)
    radii = radii[radii < r_max]
    if radii.size == 0:
        raise ValueError(f"no ring radius below the mesh radius {r_max:g}; pass radii inside it")
    rings = sample_rings(nearest_node_sampler(points, values), radii, n_theta)
    return np.sum(np.abs(np.fft.rfft(rings, axis=1) / n_theta) ** 2, axis=0)


def wave_number(model, x, radii=None, m_min=1, n_theta=1024):
    """Dominant azimuthal wave number ``m >= m_min`` of the deflection of ``x`` (shape (n_dofs,)),
    a state or a mode; the axisymmetric part (``m = 0``) never counts."""
    power = azimuthal_power(model.mesh.p, model.nodal_deflection(x), radii, n_theta)
    return int(m_min + np.argmax(power[m_min:]))


def mesh_rotation(mesh, max_order=64):
    r"""The mesh's rotational symmetry: the largest order ``n`` such that the rotation by
    ``2π / n`` maps the mesh onto itself (vertices and triangles), and that vertex permutation.

    A :func:`femshell.mesh.polar_mesh` is invariant under rotation by one first-ring sector
    (measured: ``n = first_sectors``, 8 by default); its discrete "axisymmetric" states are
    invariant under that rotation only: they carry discretization harmonics ``m = 0 mod n``
    (e.g. ``m = 32`` from the alternating diagonals of a 64-sector ring), measured at ~1e-3 of
    ``W`` relative to the ring means on a level -1 mesh.

    Returns
    -------
    n : int
        Symmetry order (1 if none).
    perm : ndarray of int, shape (n_vertices,)
        ``perm[i]`` is the vertex at the rotation of vertex ``i`` by ``2π / n``.
    """
    from scipy.spatial import cKDTree

    p = mesh.p
    tree = cKDTree(p.T)
    scale = max(1.0, float(np.max(np.abs(p))))
    triangles = {tuple(t) for t in np.sort(mesh.t, axis=0).T}
    for n in range(max_order, 1, -1):
        c, s = np.cos(2 * np.pi / n), np.sin(2 * np.pi / n)
        rotated = np.array([[c, -s], [s, c]]) @ p
        dist, perm = tree.query(rotated.T)
        if dist.max() > 1e-9 * scale:
            continue
        mapped = np.sort(perm[mesh.t], axis=0).T
        if all(tuple(t) in triangles for t in mapped):
            return n, perm
    return 1, np.arange(p.shape[1])


def axisymmetry_defect(model, x, rotation=None):
    r"""How far the deflection of ``x`` is from the mesh-symmetric (discrete axisymmetric) states.

    ``max |W - W̄| / max |W|`` where ``W̄`` is the average of the vertex values of ``W`` over the
    rotations of :func:`mesh_rotation` (order ``n``).  Round-off (~1e-13) on the axisymmetric
    branch, O(wrinkle amplitude / max |W|) on a wrinkled state -- except for wrinkles with
    ``m = 0 mod n`` (``m = 16, 24`` at ``n = 8``), which the average keeps.

    Parameters
    ----------
    model : femshell.model.ShellModel
    x : ndarray, shape (n_dofs,)
    rotation : tuple ``(n, perm)``, optional
        :func:`mesh_rotation` of the model's mesh (computed and cached on the model if omitted).

    Returns
    -------
    float
    """
    if rotation is None:
        rotation = getattr(model, "_wrinkling_rotation", None)
        if rotation is None:
            rotation = mesh_rotation(model.mesh)
            model._wrinkling_rotation = rotation
    n, perm = rotation
    w = model.nodal_deflection(x)
    mean, idx = np.zeros_like(w), np.arange(w.size)
    for _ in range(n):
        mean += w[idx]
        idx = perm[idx]
    mean /= n
    scale = np.max(np.abs(w))
    return float(np.max(np.abs(w - mean)) / scale) if scale > 0 else 0.0


# --------------------------------------------------------------------------------------------
# Stability along the path
# --------------------------------------------------------------------------------------------


def _indenter_constraints(model, constraints, x_p, kind, punch_radius):
    """``delta -> Constraints`` of the indented cap (as :func:`femshell.path.indent` builds)."""
    dofs, s = indenter_dofs(model, kind, punch_radius)
    base, shift = np.asarray(x_p)[dofs], s[dofs]
    return lambda delta: constraints.with_prescribed(dofs, base - delta * shift)


def _stability(model, cons, x, k, radii, eigen=True, keep=None):
    """Stability record of the equilibrium ``x`` under ``cons``, and ``(vals, modes)``.

    ``keep``: a dict that receives the tangent ``"tangent"``, its reduction ``"K"`` and the
    reduction's ``"factor"`` (the one that gave the inertia; None where the factorization found
    the tangent singular), for a later :func:`femshell.stability.nearest_eigenpair` or
    :func:`femshell.path.tangent_predictor`."""
    t0 = time.perf_counter()
    tangent = model.tangent(x)
    K = model.reduce_tangent(tangent, cons)
    try:
        factor = factorize(K)
        negative = None if factor.inertia is None else int(factor.inertia[1])
        singular = False
    except np.linalg.LinAlgError:        # a zero eigenvalue: at (or on) a bifurcation
        factor, negative, singular = None, None, True
    if keep is not None:
        # also when singular (factor None): a wrinkled state's tangent can be singular to
        # round-off (the pattern's rotation; paper-tau944-d5 at delta = 2.5, m = 54, lowest
        # eigenvalue 3e-14), and the next predictor still wants it
        keep.update(tangent=tangent, K=K, factor=factor)
    del factor                           # (else its PARDISO slot stays taken)
    vals, modes, m = np.array([np.nan]), None, -1
    if eigen or negative is None:
        vals, vecs = lowest_eigenpairs(K, k=k)   # shifted by -1e-6: K - σD is regular
        modes = cons.Z @ vecs
        m = wave_number(model, modes[:, 0], radii)
    asymmetry = axisymmetry_defect(model, x)
    if negative is None:                 # no inertia: signs of the eigenvalues.  A zero one, of
        # a singular tangent, counts as unstable on the axisymmetric branch (a bifurcation
        # point) but not on a wrinkled state, where rotating the pattern is a neutral mode
        scale = np.abs(vals).max()
        wrinkled = asymmetry > ASYMMETRY_TOL
        threshold = (-1e-10 if wrinkled else 1e-10) * scale if singular else 0.0
        negative = int(np.sum(vals < threshold))
    rec = dict(negative_eigenvalues=int(negative), lowest_eigenvalue=float(vals[0]),
               lowest_wave_number=int(m), asymmetry=asymmetry,
               stability_wall_s=time.perf_counter() - t0)
    return rec, vals, modes


def axisymmetric_newton(model, constraints, x0, rtol=1e-9, max_iter=20):
    r"""Plain (undamped, unshifted) Newton from an axisymmetric predictor to the nearby
    equilibrium, stable or not.

    Unlike :func:`femshell.newton.newton`, whose Levenberg--Marquardt shift amplifies the
    round-off wrinkle components at a saddle by up to ``1/μ`` per iteration, plain Newton solves
    with the indefinite tangent itself, so a good predictor converges quadratically to the
    axisymmetric saddle.  Use it from predictors O(step²) close (interpolation between
    converged states).

    Parameters
    ----------
    model, constraints
        Shell and constraints (with the indenter) of the depth solved for.
    x0 : ndarray, shape (n_dofs,)
        Predictor (global).
    rtol : float, default 1e-9
        On the scaled residual ``‖R_y‖ / ‖Zᵀ load‖``, as :func:`femshell.newton.newton`.
    max_iter : int, default 20

    Returns
    -------
    x : ndarray, shape (n_dofs,)
    iterations : int
    residual : float

    Raises
    ------
    femshell.newton.NewtonFailure
        If the residual grows or ``max_iter`` is reached (the predictor was too far).
    """
    from .linalg import factorize

    problem = EquilibriumProblem(model, constraints)
    y = constraints.restrict(x0)
    g = problem.gradient(y)
    res = np.linalg.norm(g) / problem.residual_scale
    history = [dict(iteration=0, residual=res)]
    for it in range(1, max_iter + 1):
        if res <= rtol:
            return constraints.expand(y), it - 1, res
        y = y - factorize(problem.hessian(y)).solve(g)
        g = problem.gradient(y)
        new = np.linalg.norm(g) / problem.residual_scale
        history.append(dict(iteration=it, residual=new))
        if new > 10 * res and new > rtol:
            raise NewtonFailure(f"axisymmetric_newton: residual grew from {res:.2e} to {new:.2e} "
                                f"at iteration {it}; the predictor is too far (smaller bracket)",
                                y, history)
        res = new
    if res <= rtol:
        return constraints.expand(y), max_iter, res
    raise NewtonFailure(f"axisymmetric_newton: no convergence in {max_iter} iterations (scaled "
                        f"residual {res:.2e} > rtol {rtol:g})", y, history)


class _Bracketed(Exception):
    """Raised from :class:`OnsetMonitor` to stop :func:`~femshell.path.indent` at the first
    unstable step."""


#: A state whose :func:`axisymmetry_defect` exceeds this has left the axisymmetric branch
#: (measured: ~1e-15 on the branch, ~1e-2 on a wrinkled state).
ASYMMETRY_TOL = 1e-8

#: A wrinkled equilibrium whose tangent has a single negative eigenvalue this small in magnitude
#: (``K φ = λ D φ``, ``D = diag |K|``, dimensionless) is not a saddle: the mode is the wrinkle
#: pattern's rotation against the mesh, neutral up to the mesh's discrete symmetry (measured on
#: the default scene at δ = 2.863: λ₁ = -3.2e-14 with the state's own m = 20, next 6.0e-7;
#: a perturbation along it came back to the same energy, to 0.0, after 7 Newton iterations).
#: Real instabilities near the onset are ~1e-7 and come in cos / sin pairs.
NEUTRAL_EIGENVALUE = 1e-10


class OnsetMonitor:
    r"""``on_step`` callback for :func:`femshell.path.indent`: stability at every converged step.

    Adds the :data:`STABILITY_COLUMNS` to each step record (in place, so the records the path
    returns and passes on carry them), keeps the last two stable axisymmetric steps and the
    first unstable one, and, with ``stop=True``, stops the path there.

    A step is *unstable* when the reduced tangent has a negative eigenvalue, or when Newton has
    left the axisymmetric branch (``asymmetry > asymmetry_tol``): the continuation's damped
    Newton does so by itself once the axisymmetric state is a saddle and a step needs many
    iterations (measured at tau = 60: the round-off wrinkle components grow by ~1/mu per
    Levenberg--Marquardt iteration), and it then lands on a stable wrinkled state.

    Parameters
    ----------
    model, constraints
        The shell and its clamped-edge constraints (without the indenter).
    pressurized_state : ndarray, shape (n_dofs,)
        Equilibrium at ``δ = 0`` (the indenter's reference).
    kind, punch_radius
        Indenter, as in :func:`femshell.path.indenter_dofs`.  Default point.
    k : int, default 4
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
    asymmetry_tol : float, default :data:`ASYMMETRY_TOL`
    on_step : callable, optional
        Called after the stability check as ``on_step(record, x)`` (e.g. the runner's writer).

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
                 k=4, eigen=True, check_from=0.0, radii=None, stop=True,
                 asymmetry_tol=ASYMMETRY_TOL, on_step=None):
        self.model = model
        self.constraints_at = _indenter_constraints(model, constraints, pressurized_state, kind,
                                                    punch_radius)
        self.k, self.eigen, self.check_from = int(k), bool(eigen), float(check_from)
        self.radii, self.stop, self.on_step = radii, bool(stop), on_step
        self.asymmetry_tol = float(asymmetry_tol)
        self.records = []
        self.previous_stable = None
        self.stable = (0.0, np.asarray(pressurized_state, dtype=float))
        self.unstable = None

    def __call__(self, record, x):
        delta = float(record["delta"])
        if delta >= self.check_from:
            rec, vals, modes = _stability(self.model, self.constraints_at(delta), x, self.k,
                                          self.radii, self.eigen)
            rec["branch"] = ("axisymmetric" if rec["asymmetry"] <= self.asymmetry_tol
                             else "left axisymmetric")
            record.update(rec)
            log.info("stability: delta %.6g  negative %d  lowest %.3e (m = %d)  asymmetry "
                     "%.1e  %.1f s", delta, rec["negative_eigenvalues"], rec["lowest_eigenvalue"],
                     rec["lowest_wave_number"], rec["asymmetry"], rec["stability_wall_s"])
            if self.unstable is None:
                if rec["negative_eigenvalues"] == 0 and rec["branch"] == "axisymmetric":
                    self.previous_stable, self.stable = self.stable, (delta, x)
                else:
                    self.unstable = (delta, x)
        elif self.unstable is None:
            self.previous_stable, self.stable = self.stable, (delta, x)
        self.records.append(record)
        if self.on_step is not None:
            self.on_step(record, x)
        if self.stop and self.unstable is not None and self.unstable[0] == delta:
            raise _Bracketed


# --------------------------------------------------------------------------------------------
# The onset
# --------------------------------------------------------------------------------------------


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


def locate_onset(model, constraints, pressurized_state, stable, unstable, previous=None,
                 kind="point", punch_radius=None, tol=1e-4, k=4, radii=None,
                 asymmetry_tol=ASYMMETRY_TOL, pair_tol=1e-7, newton_options=None):
    r"""Bisect the depth between a stable axisymmetric equilibrium and an unstable state.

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
        An axisymmetric equilibrium shallower than ``stable``: with it the predictor is the
        secant through the two, when ``unstable`` is not axisymmetric.
    tol : float, default 1e-4
        Stop when ``bracket[1] - bracket[0] <= tol * bracket[1]``.
    k : int, default 4
        Eigenpairs computed at the end.
    radii : array_like, optional
        Rings for the wave number.
    asymmetry_tol : float, default :data:`ASYMMETRY_TOL`
    pair_tol : float, default 1e-7
        Past ``tol``, the bisection goes on while the unstable end has more than one
        ``cos / sin`` pair of negative eigenvalues (more than 2), down to a relative bracket
        ``pair_tol``: the neutral curve ``δ_c(m)`` is so flat (1D: ``δ_c(17, 18, 19)`` within
        7e-4 relative) that several ``m`` cross within ``tol``, and the first to cross is the
        critical one.  ``pair_tol >= tol`` switches this off.
    newton_options : dict, optional
        For :func:`femshell.newton.newton` (default ``rtol=1e-9``).

    Returns
    -------
    Onset
        ``steps`` holds the bisection points (``stage = "bisect"``).

    Notes
    -----
    Each trial depth is solved from an axisymmetric predictor (interpolation between the
    bracketing axisymmetric states, or the secant), so Newton takes a few iterations; a trial
    is unstable if its tangent has a negative eigenvalue or Newton left the branch anyway.
    The eigenpairs are computed once, at the end.
    """
    t0 = time.perf_counter()
    (lo, x_lo), (hi, x_hi) = stable, unstable
    if not lo < hi:
        raise ValueError(f"stable depth {lo!r} must be below unstable depth {hi!r}")
    if not tol > 0:
        raise ValueError(f"tol={tol!r} must be positive (relative bracket width, e.g. 1e-4)")
    at = _indenter_constraints(model, constraints, pressurized_state, kind, punch_radius)
    options = dict(rtol=1e-9)
    options.update(newton_options or {})
    axi_hi = (hi, x_hi) if axisymmetry_defect(model, x_hi) <= asymmetry_tol else None
    if previous is not None and not previous[0] < lo:
        previous = None
    departure = None

    def predictor(d):
        if axi_hi is not None and previous is not None:
            # quadratic through three axisymmetric equilibria (the branch is smooth): O(w³)
            # from a bracket of width w where the chord is O(w²) -- measured on the default
            # scene: 12 Newton iterations over the 11 bisection points instead of 17 (the last
            # three none: the predictor met rtol), the same bracket and m_c
            (p, x_p), h, x_h = previous, axi_hi[0], axi_hi[1]
            return (x_p * ((d - lo) * (d - h) / ((p - lo) * (p - h)))
                    + x_lo * ((d - p) * (d - h) / ((lo - p) * (lo - h)))
                    + x_h * ((d - p) * (d - lo) / ((h - p) * (h - lo))))
        if axi_hi is not None:
            return x_lo + (axi_hi[1] - x_lo) * (d - lo) / (axi_hi[0] - lo)
        if previous is not None:
            return x_lo + (x_lo - previous[1]) * (d - lo) / (lo - previous[0])
        return x_lo

    steps = []
    negative_hi = None                     # count at the unstable end, if axisymmetric

    def bracketing():
        if hi - lo > tol * hi:
            return True
        return (negative_hi is None or negative_hi > 2) and hi - lo > pair_tol * hi

    while bracketing():
        mid = 0.5 * (lo + hi)
        cons = at(mid)
        guess = predictor(mid)
        result = None
        try:
            x, iterations, residual = axisymmetric_newton(model, cons, guess,
                                                          rtol=options["rtol"])
        except NewtonFailure:
            log.info("onset bisection: plain Newton failed at delta %.8g; damped Newton", mid)
            try:
                result = newton(EquilibriumProblem(model, cons), cons.restrict(guess), **options)
            except NewtonFailure as err:
                # sliding off a saddle toward a wrinkled state can be slow (soft modes); that
                # it slid off is the answer, if it did
                x, iterations = cons.expand(err.state), len(err.history) - 1
                if axisymmetry_defect(model, x) <= asymmetry_tol:
                    raise
                residual = float(err.history[-1]["residual"])
            else:
                x, iterations, residual = (cons.expand(result.state), result.iterations,
                                           result.residual)
        rec, _, _ = _stability(model, cons, x, k, radii, eigen=False)
        left = rec["asymmetry"] > asymmetry_tol
        rec = dict(stage="bisect", delta=mid,
                   newton_iterations=iterations, residual=residual,
                   branch="left axisymmetric" if left else "axisymmetric", **rec)
        steps.append(rec)
        log.info("onset bisection: delta %.8g  negative %d  newton %d  asymmetry %.1e",
                 mid, rec["negative_eigenvalues"], rec["newton_iterations"], rec["asymmetry"])
        if rec["negative_eigenvalues"] == 0 and not left:
            previous, (lo, x_lo) = (lo, x_lo), (mid, x)
        else:
            hi = mid
            if left:
                departure, negative_hi = (mid, x - guess), None
            else:
                axi_hi, negative_hi = (mid, x), rec["negative_eigenvalues"]
    if axi_hi is not None and axi_hi[0] == hi:
        mode_delta, x_mode = axi_hi
    else:
        mode_delta, x_mode = lo, x_lo
    rec, vals, modes = _stability(model, at(mode_delta), x_mode, k, radii, eigen=True)
    waves = np.array([wave_number(model, modes[:, j], radii) for j in range(modes.shape[1])])
    onset = Onset(delta_c=0.5 * (lo + hi), m_c=int(waves[0]), lowest_eigenvalue=float(vals[0]),
                  bracket=(lo, hi), mode=modes[:, 0], mode_delta=mode_delta, state=x_mode,
                  negative=rec["negative_eigenvalues"], eigenvalues=vals, wave_numbers=waves,
                  m_departure=-1 if departure is None else wave_number(model, departure[1],
                                                                        radii),
                  steps=steps, wall_s=time.perf_counter() - t0)
    log.info("onset: delta_c = %.6g in [%.8g, %.8g], m_c = %d (mode at delta %.8g, lowest "
             "eigenvalue %.3e, %d negative), departure m = %d", onset.delta_c, lo, hi,
             onset.m_c, mode_delta, onset.lowest_eigenvalue, onset.negative, onset.m_departure)
    return onset


def find_onset(model, constraints, pressurized_state, delta_max, kind="point", punch_radius=None,
               tol=1e-4, k=4, eigen=True, check_from=0.0, radii=None, on_step=None,
               asymmetry_tol=ASYMMETRY_TOL, pair_tol=1e-7, newton_options=None,
               **indent_options):
    r"""Walk the axisymmetric path, check stability at every step, and bisect for ``δ_c``.

    Parameters
    ----------
    model : femshell.model.ShellModel
    constraints : femshell.model.Constraints
        Clamped-edge constraints (the indenter is added per depth).
    pressurized_state : ndarray, shape (n_dofs,)
        Equilibrium at full pressure, ``δ = 0`` (:func:`femshell.path.pressurize`).
    delta_max : float
        Deepest depth walked (e.g. 1.1 x the 1D NT ``δ_c``).
    kind, punch_radius
        Indenter (default point).
    tol : float, default 1e-4
        Relative width of the final bracket (see ``pair_tol`` in :func:`locate_onset`).
    pair_tol : float, default 1e-7
        Bisect on, past ``tol``, until a single ``cos / sin`` pair is unstable.
    k, eigen, check_from, radii, asymmetry_tol
        Stability checks along the path (:class:`OnsetMonitor`).
    on_step : callable, optional
        ``on_step(record, x)`` after each path step's stability check (records carry the
        :data:`STABILITY_COLUMNS` and ``branch``).
    newton_options : dict, optional
        For Newton in the path and the bisection (e.g. ``rtol``).
    **indent_options
        For :func:`femshell.path.indent` (``initial_step``, ``max_step``, ``start``, ...).

    Returns
    -------
    Onset
        ``steps``: the path steps' records, then the bisection points'.

    Raises
    ------
    OnsetNotFound
        If every step up to ``delta_max`` is stable and axisymmetric.
    femshell.path.PathFailure
        If the path itself stops.
    """
    t0 = time.perf_counter()
    newton_options = dict(newton_options or {})
    monitor = OnsetMonitor(model, constraints, pressurized_state, kind, punch_radius, k=k,
                           eigen=eigen, check_from=check_from, radii=radii, stop=True,
                           asymmetry_tol=asymmetry_tol, on_step=on_step)
    try:
        indent(model, constraints, pressurized_state, [delta_max], kind=kind,
               punch_radius=punch_radius, on_step=monitor, **indent_options, **newton_options)
    except _Bracketed:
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
                         tol=tol, k=k, radii=radii, asymmetry_tol=asymmetry_tol,
                         pair_tol=pair_tol, newton_options=newton_options)
    onset.steps = path_steps + onset.steps
    onset.wall_s = time.perf_counter() - t0
    return onset


# --------------------------------------------------------------------------------------------
# Branch switching
# --------------------------------------------------------------------------------------------


def imperfection(model, constraints, x, kind="mode", amplitude=1e-2, seed=0, mode=None,
                 radii=None):
    r"""A reproducible perturbation of the state ``x`` off the axisymmetric branch.

    Parameters
    ----------
    model : femshell.model.ShellModel
    constraints : femshell.model.Constraints
        Constraints of ``x`` (clamped edge and indenter); the perturbation is admissible: zero
        on every constrained dof.
    x : ndarray, shape (n_dofs,)
        The (axisymmetric) equilibrium to perturb.
    kind : {"mode", "random"}
        ``"mode"``: the lowest eigenvector of the reduced tangent at ``x`` (or ``mode`` if
        given); with a degenerate ``cos / sin`` pair, the two lowest are combined as
        ``cos φ φ₁ + sin φ φ₂`` with ``φ`` drawn from ``seed``.  ``"random"``: independent
        standard-normal values on the free vertex-value dofs of ``W`` (the derivative dofs are
        left at 0), i.e. white noise over all wave numbers.
    amplitude : float, default 1e-2
        Largest vertex deflection of the perturbation, ``max |δW|`` (units of ``W``; e.g.
        ``1e-2 δ``).
    seed : int, default 0
        Seed of :func:`numpy.random.default_rng`.
    mode : ndarray, shape (n_dofs,), optional
        A mode to inject (kind "mode"), e.g. :attr:`Onset.mode`.
    radii : array_like, optional
        Rings for the wave number of the perturbation.

    Returns
    -------
    dx : ndarray, shape (n_dofs,)
    record : dict
        ``kind, amplitude, seed, wave_number`` (of ``dx``) and, for a computed mode, its
        ``eigenvalue``: everything needed to reproduce ``dx``.
    """
    if kind not in ("mode", "random"):
        raise ValueError(f"imperfection kind {kind!r} is not 'mode' or 'random'")
    if not amplitude > 0:
        raise ValueError(f"amplitude={amplitude!r} must be positive (max |dW| of the "
                         "perturbation, e.g. 1e-2 * delta)")
    rng = np.random.default_rng(seed)
    record = dict(kind=kind, amplitude=float(amplitude), seed=int(seed))
    if kind == "mode":
        if mode is None:
            K = model.reduce_tangent(model.tangent(x), constraints)
            vals, vecs = lowest_eigenpairs(K, k=4)
            record["eigenvalue"] = float(vals[0])
            dx = constraints.Z @ vecs[:, 0]
            if abs(vals[1] - vals[0]) <= 1e-6 * abs(vals[0]):   # degenerate pair: a phase
                phi = rng.uniform(0, 2 * np.pi)
                dx = np.cos(phi) * dx + np.sin(phi) * (constraints.Z @ vecs[:, 1])
                record["phase"] = float(phi)
        else:
            dx = np.asarray(mode, dtype=float).copy()
            if dx.shape != (model.n_dofs,):
                raise ValueError(f"mode has shape {dx.shape}, expected ({model.n_dofs},) (a "
                                 "global vector, e.g. Onset.mode)")
            dx = constraints.Z @ constraints.restrict(constraints.x_D + dx)   # admissible part
            record["source"] = "given"
    else:
        values = np.zeros(model.n_dofs)
        vertex = model.vertex_deflection_dofs(np.arange(model.mesh.p.shape[1]))
        values[vertex] = rng.standard_normal(vertex.size)
        dx = constraints.Z @ constraints.restrict(constraints.x_D + values)
    w = model.nodal_deflection(dx)
    scale = np.max(np.abs(w))
    if scale == 0:
        raise ValueError("the perturbation has no deflection; pass a mode with a W component")
    dx *= amplitude / scale
    record["wave_number"] = wave_number(model, dx, radii)
    return dx, record


def wrinkle_amplitude(model, constraints, x, mode, problem=None, slaving=2.0):
    r"""The wrinkle amplitude ``max |δW|`` to inject along ``mode`` just past the onset: the
    minimizer of the amplitude equation, times ``slaving``; None where it has no minimum.

    Along ``x + a φ`` (``φ`` the critical mode scaled to ``max |δW| = 1``) the energy of a
    supercritical pitchfork is ``ΔE(a) = α a² + β a⁴`` (no cubic term: rotating a ``cos mθ``
    pattern by ``π / m`` flips its sign), minimal at ``a* = (-α / 2β)^½``.  ``α = ½ φᵀ K φ`` is
    exact (the tangent at ``x``); ``β`` is fitted from the energy at ``a = 2 a*`` (twice, starting
    from ``a = 1e-2``), where the ``a⁶`` terms that spoil a fit at the usual ``1e-2 δ`` are small.
    The frozen-mode ``β`` is too stiff: the axisymmetric state adjusts to ``O(a²)`` and softens
    the quartic, so the equilibrium lies further out; ``slaving = 2`` covers a softening of up to
    4x and starts Newton just above the minimum, where it converges fastest.  Measured on the
    default scene at ``δ = 2.72607`` (``λ₁ = -1.9e-7``): ``a* = 3.7e-4``, the equilibrium
    ``max |W - W_axi| = 6.0e-4``; damped Newton took 14 iterations from ``1e-2 δ = 0.027``
    (the scene's ``amplitude``), 7 from ``a*`` and 4 from ``2 a*``, to the same state (energy
    drop 1.3938e-9, m = 20).

    Parameters
    ----------
    model, constraints
        The shell and the constraints at this depth.
    x : ndarray, shape (n_dofs,)
        The axisymmetric equilibrium just past the onset (one unstable ``cos / sin`` pair).
    mode : ndarray, shape (n_dofs,)
        The critical mode (global, e.g. :attr:`Onset.mode`).
    problem : femshell.model.EquilibriumProblem, optional
    slaving : float, default 2

    Returns
    -------
    float or None
        ``slaving * a*`` in units of ``W``, or None if ``α >= 0`` or the fitted ``β <= 0``.
    """
    problem = problem or EquilibriumProblem(model, constraints)
    phi, _ = imperfection(model, constraints, x, "mode", 1.0, mode=mode)
    y, p = constraints.restrict(x), constraints.restrict(constraints.x_D + phi)
    alpha = 0.5 * p @ (model.reduce_tangent(model.tangent(x), constraints) @ p)
    if not alpha < 0:
        return None
    e0, a = problem.energy(y), 1e-2
    for _ in range(2):
        beta = (problem.energy(y + a * p) - e0 - alpha * a * a) / a ** 4
        if not beta > 0:
            return None
        a = 2.0 * np.sqrt(-alpha / (2.0 * beta))
    return float(slaving * np.sqrt(-alpha / (2.0 * beta)))


def switch_branch(model, constraints, x_axisym, mode_or_seed="mode", amplitude=1e-2, k=4,
                  radii=None, **newton_options):
    r"""Leave the axisymmetric branch past ``δ_c``: perturb, then damped Newton to equilibrium.

    Parameters
    ----------
    model : femshell.model.ShellModel
    constraints : femshell.model.Constraints
        Constraints at this depth (clamped edge and indenter), which ``x_axisym`` satisfies.
    x_axisym : ndarray, shape (n_dofs,)
        Axisymmetric equilibrium past ``δ_c`` (unstable).
    mode_or_seed : ndarray or int or "mode"
        ndarray, shape (n_dofs,): inject this mode (e.g. :attr:`Onset.mode`); int: a random
        imperfection with this seed; ``"mode"``: the lowest eigenmode at ``x_axisym``.
    amplitude : float, default 1e-2
        ``max |δW|`` of the imperfection (units of ``W``; ``1e-2 δ`` is a good choice).
    k : int, default 4
        Eigenpairs for the stability check of the result.
    radii : array_like, optional
        Rings for wave numbers.
    **newton_options
        For :func:`femshell.newton.newton` (default ``rtol=1e-9, max_iter=200``: near onset
        the wrinkled state has soft modes and damped Newton takes tens of iterations).

    Returns
    -------
    x_wrinkled : ndarray, shape (n_dofs,)
        The equilibrium reached.
    info : dict
        ``imperfection`` (the :func:`imperfection` record), ``newton_iterations``,
        ``residual``, ``energy_axisymmetric``, ``energy``, ``energy_drop`` (axisymmetric minus
        wrinkled, > 0 when wrinkling lowers the energy), ``negative_eigenvalues``,
        ``lowest_eigenvalue``, ``minimum`` (no negative eigenvalue: a stable wrinkled state),
        ``wave_number`` (of ``W - W_axisym``), ``wrinkle_amplitude`` (``max |W - W_axisym|``),
        ``asymmetry`` (:func:`axisymmetry_defect`), ``wrinkled`` (``asymmetry > 1e-6``: the
        solution left the axisymmetric branch), ``wall_s``.

    Raises
    ------
    femshell.newton.NewtonFailure
        If Newton does not converge from the perturbed state.
    """
    t0 = time.perf_counter()
    x_axisym = np.asarray(x_axisym, dtype=float)
    if isinstance(mode_or_seed, str):
        if mode_or_seed != "mode":
            raise ValueError(f"mode_or_seed={mode_or_seed!r}: pass 'mode', a mode vector or an "
                             "int seed")
        dx, rec = imperfection(model, constraints, x_axisym, "mode", amplitude, radii=radii)
    elif np.ndim(mode_or_seed) == 0:
        dx, rec = imperfection(model, constraints, x_axisym, "random", amplitude,
                               seed=int(mode_or_seed), radii=radii)
    else:
        dx, rec = imperfection(model, constraints, x_axisym, "mode", amplitude,
                               mode=mode_or_seed, radii=radii)
    options = dict(rtol=1e-9, max_iter=200)
    options.update(newton_options)
    problem = EquilibriumProblem(model, constraints)
    e_axi = problem.energy(constraints.restrict(x_axisym))
    result = newton(problem, constraints.restrict(x_axisym + dx), **options)
    x = constraints.expand(result.state)
    stab, _, _ = _stability(model, constraints, x, k, radii, eigen=True)
    dw = x - x_axisym
    info = dict(imperfection=rec, newton_iterations=result.iterations, residual=result.residual,
                energy_axisymmetric=float(e_axi), energy=float(result.energy),
                energy_drop=float(e_axi - result.energy),
                negative_eigenvalues=stab["negative_eigenvalues"],
                lowest_eigenvalue=stab["lowest_eigenvalue"],
                minimum=stab["negative_eigenvalues"] == 0,
                wave_number=wave_number(model, dw, radii),
                wrinkle_amplitude=float(np.max(np.abs(model.nodal_deflection(dw)))),
                asymmetry=stab["asymmetry"], wall_s=0.0)
    info["wrinkled"] = info["asymmetry"] > 1e-6
    info["wall_s"] = time.perf_counter() - t0
    log.info("switch_branch: %s  newton %d  energy drop %.3e  m = %d  negative %d  asymmetry "
             "%.1e  %.1f s", rec, result.iterations, info["energy_drop"], info["wave_number"],
             info["negative_eigenvalues"], info["asymmetry"], info["wall_s"])
    return x, info


# --------------------------------------------------------------------------------------------
# Following the path past the threshold
# --------------------------------------------------------------------------------------------


def slide(problem, y0, max_iter=100, max_total=None, done=0, start_energy=None, on_chunk=None,
          **newton_options):
    r"""Damped Newton from a perturbed saddle ``y0`` down to the nearby equilibrium, in chunks
    of ``max_iter`` iterations, up to ``max_total`` (default :data:`SLIDE_MAX_ITERATIONS`).

    A chunk that ends without convergence is continued from its last state when it still made
    progress: over its second half the energy fell by more than its round-off
    (``1e3 ε |E|`` per iteration) or the scaled residual halved.  A pattern that reorganizes
    (wrinkles nucleating or gliding in) crawls along soft modes for hundreds of iterations at a
    nearly constant residual while its energy steadily falls; the chunks let it, and stop it
    once it only crawls at round-off.

    Parameters
    ----------
    problem : femshell.model.EquilibriumProblem
    y0 : ndarray, shape (m,)
        The perturbed saddle (free unknowns).
    max_iter : int, default 100
        Iterations per chunk (``[solver] max_iter``).
    max_total : int, optional
    done, start_energy : optional
        A slide resumed from a checkpoint: the iterations already made and the energy it started
        from (the checkpoint's ``on_chunk`` arguments); the same iterations follow as without
        the interruption.
    on_chunk : callable, optional
        Called as ``on_chunk(y, done, start_energy)`` before a chunk is continued (a checkpoint).
    **newton_options
        For :func:`femshell.newton.newton` (``rtol``, ...).

    Returns
    -------
    femshell.newton.NewtonResult
        ``iterations`` and ``history`` over all chunks.

    Raises
    ------
    NewtonFailure
        A chunk failed otherwise (line search), stopped progressing, or ``max_total`` was
        reached; with the last state and the whole history (since ``done``), and ``descended``:
        ``max_total`` was reached with the energy below ``start_energy``.
    """
    max_total = SLIDE_MAX_ITERATIONS if max_total is None else int(max_total)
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
            half = h[(len(h) - 1) // 2:]
            drop = half[0]["energy"] - half[-1]["energy"]
            if len(h) - 1 < chunk:       # failed otherwise (line search): not a cut chunk
                raise NewtonFailure(str(err), err.state, history) from err
            round_off = ENERGY_ROUND_OFF * max(1.0, abs(half[-1]["energy"]))
            progress = (drop > round_off * (len(half) - 1)
                        or half[-1]["residual"] <= 0.5 * half[0]["residual"])
            if done >= max_total or not progress:
                why = "" if progress else ", no progress in the last chunk"
                failure = NewtonFailure(f"{err}; {done} iterations in all{why}", err.state,
                                        history)
                failure.descended = done >= max_total and h[-1]["energy"] < start_energy
                raise failure from err
            log.info("follow: slide not converged after %d iterations (residual %.2e) but the "
                     "energy still falls (%.2e over the last %d): going on", done,
                     h[-1]["residual"], drop, len(half) - 1)
            y = err.state
            if on_chunk is not None:
                on_chunk(y, done, start_energy)
            continue
        if done:
            result.history = history + result.history[1:]
            result.iterations += done
        return result


def _kick_seed(seed, delta, kick):
    """A reproducible seed per (scene seed, depth, kick): the same on a resumed run."""
    state = np.random.SeedSequence([int(seed), int(round(delta * 1e6)), int(kick)])
    return int(state.generate_state(1)[0])


class BranchFollower:
    r"""Follow the indentation path past the wrinkling threshold (``follower`` of
    :func:`femshell.path.indent`).

    The strategy (measured on the default cap, see the module notes):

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
        Indenter (:func:`femshell.path.indenter_dofs`).
    imperfection : {"mode", "random"}, default "mode"
    amplitude : float, default 1e-2
        ``max |δW|`` of a perturbation relative to ``δ``.
    seed : int, default 0
        Seeds every perturbation (through :func:`_kick_seed`: reproducible per depth).
    locate : bool, default True
        Bisect for the onset.
    tol : float, default 1e-3
        Relative width of the onset bracket.
    max_kicks : int, default 3
    eigen : bool, default False
        Lowest eigenvalue (and its wave number) at every step, besides the inertia.
    k : int, default 4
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

    Attributes
    ----------
    onset : dict or None
        :meth:`Onset.summary` plus ``steps`` (the bisection points' records).
    """

    def __init__(self, model, constraints, pressurized_state, kind="point", punch_radius=None,
                 imperfection="mode", amplitude=1e-2, seed=0, locate=True, tol=1e-3,
                 max_kicks=3, eigen=False, k=4, radii=None, axisymmetric=True, stable=None,
                 previous_stable=None, onset=None, on_onset=None, newton_options=None):
        if imperfection not in ("mode", "random"):
            raise ValueError(f"imperfection={imperfection!r} is not 'mode' or 'random'")
        self.model, self.constraints = model, constraints
        self.x_p = np.asarray(pressurized_state, dtype=float)
        self.kind, self.punch_radius = kind, punch_radius
        self.imperfection, self.amplitude, self.seed = imperfection, float(amplitude), int(seed)
        self.locate, self.tol, self.max_kicks = bool(locate), float(tol), int(max_kicks)
        self.eigen, self.k, self.radii = bool(eigen), int(k), radii
        self.axisymmetric = bool(axisymmetric)
        self.stable = stable if stable is not None else (0.0, self.x_p)
        self.previous_stable = previous_stable
        self.onset, self.on_onset = onset, on_onset
        self.newton_options = dict(newton_options or {})
        self._plain_failures = 0
        self._normal_form = None      # set by the switch at the onset, for the next predictor
        self._tangent = {}            # the last check's factorization (see _neutral)
        self.carried = None           # a retry slide's last state, for the halved retry

    # -- the step's predictor and solve ------------------------------------------------------

    def predict(self, delta_new, delta, x, cons=None):
        r"""Predictor of the path's next step to ``delta_new`` from the state ``x`` at ``delta``
        (None: the path's own, the secant).

        - First step after the switch at the onset: near a supercritical pitchfork the wrinkle
          amplitude grows as ``(δ - δ_c)^½``:

          ``x(δ) ≈ x_axi(δ) + ((δ - δ_c) / (δ_s - δ_c))^½ (x_s - x_axi(δ_s))``,

          ``x_s`` the wrinkled state at the switch depth ``δ_s``, ``x_axi`` the axisymmetric
          branch (linear through the switch's axisymmetric state and the last stable step).
          The tangent predictor extrapolates that square root linearly -- from ``δ_s - δ_c =
          2.4e-4`` (default scene) a step of 0.068 overshoots the amplitude about 8x (143x
          where the root gives 17x).
        - Otherwise: the tangent predictor (:func:`femshell.path.tangent_predictor`) with the
          factorization of the stability check just made at ``x`` -- one solve -- and, on the
          wrinkled branch, without the pattern's rotation mode.  The secant through the last
          two states lags where the pattern reorganizes: measured on the default scene's
          steps 4 -> 4.51 -> 5, 10 and 16 damped Newton iterations (LM shifts up to 1e-2) from
          the secant, 7 and 7 from the tangent; on the axisymmetric branch 1 -> 2: 5 plain
          Newton iterations from the secant, 4 from the tangent (0.5 -> 1: 4 and 4).
        """
        kept, self._tangent = self._tangent, {}
        carried, self.carried = self.carried, None
        if carried is not None:
            log.info("follow: the halved retry to delta %.6g starts where the failed retry's "
                     "slide ended", delta_new)
            return carried
        form = self._normal_form
        if form is not None and delta != form["delta_s"]:   # the path has moved on
            form = self._normal_form = None
        if form is not None and delta_new > form["delta_c"]:
            ratio = np.sqrt((delta_new - form["delta_c"]) / (form["delta_s"] - form["delta_c"]))
            x_axi = form["x_axi"] + form["slope"] * (delta_new - form["delta_s"])
            log.info("follow: normal-form predictor at delta %.6g (wrinkle amplitude x %.3g)",
                     delta_new, ratio)
            return x_axi + ratio * (x - form["x_axi"])
        if cons is None or kept.get("x") is not x:
            return None
        from .path import tangent_predictor

        return tangent_predictor(self.model, cons, x,
                                 tangent=(kept["tangent"], kept["K"], kept["factor"]),
                                 neutral=not self.axisymmetric)

    def solve(self, cons, guess, retry=False, resume=None, on_chunk=None, **newton_options):
        """``(x, iterations, residual, energy, settled)`` of the step (``settled``:
        :meth:`femshell.newton.NewtonResult.settled` at ``rtol_stagnation``): plain Newton while
        on the axisymmetric branch (damped Newton if it fails), damped Newton past the switch.

        Past the switch, a ``retry`` (from the same state, after the first attempt failed within
        :data:`femshell.path.STEP_MAX_ITERATIONS`; :func:`femshell.path.indent` says so) is a
        :func:`slide`: it goes on past ``max_iter`` while the energy still falls. Measured on
        paper-tau188-d33 past ``δ = 23.2``: both retries (to 23.268 and 23.257) ran out of their
        100 iterations with the energy still falling (2.9e-3 and 6.6e-3 over the second half, faster
        at the end, the residual at 1e-2: the pattern reorganizing through a tangent that turned
        indefinite on the way), so the path halved the step again and again and crawled (0.38 ->
        0.008): a shorter step does not remove the secondary bifurcation. With the slide the retry
        to 23.257 took 247 iterations to a minimum (residual 4.2e-12) and the next steps 1-3 each;
        the one at 28.12 still had not converged after 300 (the step is then halved).

        A retry slide that used up all :data:`SLIDE_MAX_ITERATIONS` and left the energy below
        its start's is not thrown away: its last state is the :meth:`predict`-ion of the halved
        retry, which slides on from there (the pattern's reorganization goes on at the shallower
        depth; without it the 300 iterations at 28.12 were lost); it is kept in :attr:`carried`
        until then.

        A retry slide's checkpoints: ``on_chunk(x, done, start_energy)`` after each of its chunks
        (:func:`slide`); ``resume = {"done", "start_energy"}`` continues one from such a state
        ``guess``."""
        problem = EquilibriumProblem(self.model, cons)
        if self.axisymmetric:
            try:
                x, iterations, residual = axisymmetric_newton(
                    self.model, cons, guess, rtol=newton_options.get("rtol", 1e-9), max_iter=10)
            except NewtonFailure as err:
                self._plain_failures += 1
                if self._plain_failures <= 2:   # a shorter step first: damped Newton near a
                    # saddle slides off the branch over tens of iterations
                    raise NewtonFailure(f"plain Newton on the axisymmetric branch: {err}",
                                        err.state, err.history) from err
                log.info("follow: plain Newton failed again (%s); damped Newton", err)
            else:
                self._plain_failures = 0
                return x, iterations, residual, problem.energy(cons.restrict(x)), iterations
        if retry:
            chunk = None if on_chunk is None else (
                lambda y, done, e0: on_chunk(cons.expand(y), done, e0))
            try:
                result = slide(problem, cons.restrict(guess), on_chunk=chunk,
                               **dict(resume or {}), **newton_options)
            except NewtonFailure as err:
                if getattr(err, "descended", False):
                    self.carried = cons.expand(err.state)
                raise
        else:
            result = newton(problem, cons.restrict(guess), **newton_options)
        settled = result.settled(newton_options.get("rtol_stagnation", RTOL_STAGNATION))
        return (cons.expand(result.state), result.iterations, result.residual, result.energy,
                settled)

    # -- after each converged step -----------------------------------------------------------

    def _check(self, cons, x):
        # the check's factorization is kept for the neutral-mode test and the next predictor
        self._tangent = {}
        rec, _, _ = _stability(self.model, cons, x, self.k, self.radii, self.eigen,
                               keep=self._tangent)
        # once left, the path is off the branch even when the asymmetry measure cannot see it
        # (modes with m = 0 mod the mesh's rotation order, e.g. m = 32 on the default mesh)
        on_branch = self.axisymmetric and rec["asymmetry"] <= ASYMMETRY_TOL
        rec["branch"] = "axisymmetric" if on_branch else "left axisymmetric"
        self._tangent["x"] = x
        return rec

    def after_step(self, cons, delta, x, resume=None, on_chunk=None):
        """Stability of the step's equilibrium ``x`` at depth ``delta``; the onset at the first
        unstable step; perturbations off a saddle.  Returns ``(x_kept, columns)``.

        Off the axisymmetric branch a kick's slide off a saddle may run for an hour (measured:
        224 iterations, 66 min at 1.3M dofs, paper-tau944-d5 at 3.37): ``on_chunk(record)``
        is called at each of its checkpoints (:func:`slide`) with ``record`` = the slide's
        ``state``, the saddle it started from, ``kept_state`` (None: ``x`` itself), the
        ``kicks`` so far, the slide's ``done`` and ``start_energy``, the escape's ``energy``,
        ``saddle_energy``, ``extra`` iterations and the kick's ``imperfection`` ({kind,
        wave_number}); ``resume`` = such a record goes on from there: the same kicks and
        iterations follow as without the interruption."""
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
            self.axisymmetric = False
            self._tangent = {}       # the bisection and the switch factorize on their own
            if self.locate and self.onset is None:
                onset = self._locate(delta, x)
                if onset is not None and rec["branch"] == "axisymmetric":
                    switched = self._switch_at_onset(delta, onset)
                    if switched is not None:
                        return switched
        return self._escape(cons, delta, x, rec, on_chunk=on_chunk)

    def _slide_options(self):
        """Newton options for sliding down from a perturbed saddle (soft modes: >= 100
        iterations per chunk of :func:`slide`)."""
        options = dict(self.newton_options)
        options["max_iter"] = max(options.get("max_iter", 50), 100)
        return options

    def _switch_at_onset(self, delta, onset):
        """Leave the branch just past ``δ_c``: perturb the axisymmetric state at the bracket's
        unstable end (one ``cos / sin`` pair unstable, the wrinkled branch near) and return the
        wrinkled equilibrium there, with ``switched_delta`` in the columns -- the path continues
        from that shallower depth in short steps (measured: carrying the near-threshold wrinkles
        0.5 deeper in one solve took 46 damped Newton iterations, the LM shift stuck at 1e-2
        while the wrinkles grew).  None if that fails (the step's saddle is then perturbed)."""
        d_s = onset.mode_delta
        if d_s != onset.bracket[1] or onset.negative == 0:
            return None
        cons_s = _indenter_constraints(self.model, self.constraints, self.x_p, self.kind,
                                       self.punch_radius)(d_s)
        problem = EquilibriumProblem(self.model, cons_s)
        e_axi = problem.energy(cons_s.restrict(onset.state))
        options = self._slide_options()
        amplitudes = [self.amplitude * d_s, 3.0 * self.amplitude * d_s]
        if self.imperfection == "mode":
            a_w = wrinkle_amplitude(self.model, cons_s, onset.state, onset.mode, problem)
            if a_w is not None and a_w < amplitudes[0]:
                amplitudes.insert(0, a_w)
        # so close to the onset the wrinkled branch is very soft, and from a small perturbation
        # damped Newton may stall at round-off (measured: line search failed at residual 1e-7,
        # tau = 60 cap); a larger one starts further down the slope
        for amplitude in amplitudes:
            dx, imp = imperfection(self.model, cons_s, onset.state, self.imperfection,
                                   amplitude, seed=_kick_seed(self.seed, d_s, 0),
                                   mode=onset.mode if self.imperfection == "mode" else None,
                                   radii=self.radii)
            try:
                result = newton(problem, cons_s.restrict(onset.state + dx), **options)
                break
            except NewtonFailure as err:
                log.warning("follow: switching to the wrinkled branch at delta %g with amplitude "
                            "%.3g failed (%s)", d_s, imp["amplitude"], err)
        else:
            log.warning("follow: perturbing the step's saddle at delta %g instead", delta)
            return None
        x_w = cons_s.expand(result.state)
        rec = self._check(cons_s, x_w)
        log.info("follow: left the branch at delta %.6g (%s, m = %d; newton %d): energy drop "
                 "%.3e, negative %d, asymmetry %.1e", d_s, imp["kind"], imp["wave_number"],
                 result.iterations, e_axi - result.energy, rec["negative_eigenvalues"],
                 rec["asymmetry"])
        x_kept, out = self._escape(cons_s, d_s, x_w, rec)
        if x_kept is x_w and onset.delta_c < d_s and self.stable[0] < d_s:
            self._normal_form = dict(delta_c=onset.delta_c, delta_s=d_s, x_axi=onset.state,
                                     slope=(onset.state - self.stable[1])
                                     / (d_s - self.stable[0]))
        out["energy_drop"] = float(e_axi - out["energy"])
        out["extra_iterations"] += result.iterations
        out.update(perturbed=True, imperfection=imp["kind"],
                   imperfection_wave_number=int(imp["wave_number"]), switched_delta=float(d_s))
        out.setdefault("wave_number", wave_number(self.model, x_kept, self.radii))
        return x_kept, out

    def _locate(self, delta, x):
        try:
            onset = locate_onset(self.model, self.constraints, self.x_p, self.stable, (delta, x),
                                 previous=self.previous_stable, kind=self.kind,
                                 punch_radius=self.punch_radius, tol=self.tol, k=self.k,
                                 radii=self.radii,
                                 newton_options=dict(rtol=self.newton_options.get("rtol",
                                                                                  1e-9)))
        except NewtonFailure as err:   # a bracket point did not converge: report, go on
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
        """Perturb a saddle and slide down, up to ``max_kicks`` times (``resume``, ``on_chunk``:
        see :meth:`after_step`)."""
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
                dx, last = imperfection(self.model, cons, x_kept, self.imperfection,
                                        self.amplitude * max(delta, 1e-3),
                                        seed=_kick_seed(self.seed, delta, kicks),
                                        radii=self.radii)
                y0, at = cons.restrict(x_kept + dx), {}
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
                result = slide(problem, y0, on_chunk=chunk, **at, **options)
            except NewtonFailure as err:
                log.warning("follow: damped Newton from the perturbed saddle at delta %g did "
                            "not converge (%s); keeping the saddle", delta, err)
                extra += at.get("done", 0) + len(err.history) - 1
                break
            extra += result.iterations
            x_new = cons.expand(result.state)
            if result.energy > e + 1e-12 * max(1.0, abs(e)):
                log.warning("follow: the perturbed solve at delta %g ended higher in energy "
                            "(%.12g > %.12g); keeping the saddle", delta, result.energy, e)
                break
            x_kept, e = x_new, result.energy
            rec = self._check(cons, x_kept)
            neutral = self._neutral(cons, x_kept, rec)
            log.info("follow: delta %g kick %d (%s, m = %d): newton %d, energy drop %.3e, "
                     "negative %d, asymmetry %.1e", delta, kicks, last["kind"],
                     last["wave_number"], result.iterations, e0 - e,
                     rec["negative_eigenvalues"], rec["asymmetry"])
        out = dict(rec, kicks=kicks, minimum=rec["negative_eigenvalues"] == 0 or neutral,
                   neutral=neutral, extra_iterations=extra, energy=float(e))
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
        return x_kept, out

    def _neutral(self, cons, x, rec):
        """Whether the single negative eigenvalue of the wrinkled equilibrium ``x`` is neutral
        (``|λ₁| <= NEUTRAL_EIGENVALUE``: the pattern's rotation, no saddle to escape); writes
        ``lowest_eigenvalue`` and ``lowest_wave_number`` into ``rec``.  Only for a wrinkled
        state with exactly one negative eigenvalue (a kick from it took 6-7 Newton iterations
        for an energy drop at round-off).

        Inverse iteration with the stability check's own factorization
        (:func:`femshell.stability.nearest_eigenpair`) gives the eigenvalue nearest zero,
        ``ρ``, within a bound ``β``.  Neutral when ``ρ + β < 0`` -- some negative eigenvalue
        lies in ``[ρ - β, ρ + β]``, so it is *the* negative one -- and ``ρ - β >=
        -NEUTRAL_EIGENVALUE``.  (A saddle beside a neutral rotation whose eigenvalue rounds
        positive is thereby not mistaken for neutral.)  Measured on the default scene: ``β`` ~
        3e-16 against ``|ρ|`` ~ 1e-13 after 2 solves, instead of a shift-invert Lanczos (one
        more factorization and ~13 solves, ~5 s at 1 thread).  Where ``β`` stays too large, or
        the backend gives no factorization, the Lanczos of :func:`lowest_eigenpairs` decides
        as before (``|λ₁| <= NEUTRAL_EIGENVALUE``).
        """
        if rec["negative_eigenvalues"] != 1 or rec["asymmetry"] <= ASYMMETRY_TOL:
            return False
        rho, bound, vector = np.nan, np.inf, None
        tangent = self._tangent
        if tangent.get("factor") is not None and tangent.get("x") is x:
            rho, vector, bound = nearest_eigenpair(tangent["K"], tangent["factor"])
        if bound < abs(rho):          # certified sign
            m = wave_number(self.model, cons.Z @ vector, self.radii)
            neutral = rho + bound < 0 and rho - bound >= -NEUTRAL_EIGENVALUE
            detail = f"bound {bound:.1e}"
        else:
            K = tangent["K"] if tangent.get("x") is x else self.model.reduce_tangent(
                self.model.tangent(x), cons)
            try:
                vals, vecs = lowest_eigenpairs(K, k=2)   # (a shift nearer 0 than -1e-6 trips
                # PARDISO's pivot perturbation, 1e-8: the shifted near-zero pivot ~ |shift|)
            except (np.linalg.LinAlgError, ArithmeticError, RuntimeError) as err:
                log.warning("follow: no eigenvalue for the neutral-mode check (%s); kicking",
                            err)
                return False
            rho, m = float(vals[0]), wave_number(self.model, cons.Z @ vecs[:, 0], self.radii)
            neutral = abs(rho) <= NEUTRAL_EIGENVALUE
            detail = f"next {vals[1]:.2e}"
        rec.update(lowest_eigenvalue=float(rho), lowest_wave_number=int(m))
        if neutral:
            log.info("follow: the single negative eigenvalue %.2e (m = %d; %s) is the "
                     "wrinkle pattern's rotation against the mesh, neutral: no kick",
                     rho, m, detail)
        return neutral
