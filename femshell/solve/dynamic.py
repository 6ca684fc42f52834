r"""Dynamic relaxation: the indentation as ABAQUS ran it, with every reported state an equilibrium.

The indenter's depth is ramped in time, ``δ(t) = δ_0 + ṙ t``, and the free unknowns ``y`` follow

.. math::

    M \ddot y + \alpha M \dot y + R(y; \delta(t)) = 0,

``M`` a lumped (diagonal) mass (:func:`lumped_mass`), ``α`` mass-proportional damping.  Backward
Euler, ``v' = (y' - y) / dt``, ``a' = (v' - v) / dt``, turns each time step into the nonlinear
system ``R(y') + M [(y' - y - dt v) / dt² + α (y' - y) / dt] = 0`` with the iteration matrix
``K + (1/dt² + α/dt) M``; modified Newton solves it with one factorization reused over the
iterations and the following steps (``M / dt²`` dominates the matrix, so it changes little),
refactorized when the residual stops falling fast (:class:`TimeStepper`).  The time step grows
after a fast step and is cut and retried after a failed one.

At each saved depth the depth is held until the kinetic energy is small, then the state is
polished by damped Newton (:func:`femshell.solve.newton.newton`) to the scene's tolerance and its
inertia counted (:mod:`femshell.solve.stability`): every reported state is an equilibrium whose
stability is known.  The trajectory itself goes on from the relaxed (unpolished) state: the
polish observes the path, it does not steer it.  ``docs/method.md``, "Dynamic relaxation", says
how to choose ``α``, ``dt`` and the ramp rate.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from skfem import Basis

from femshell.fem.model import EquilibriumProblem
from femshell.options import DynamicOptions
from femshell.solve.linalg import factorize
from femshell.solve.newton import newton
from femshell.solve.path import PathFailure, indent, indenter_dofs

__all__ = ["STEP_COLUMNS", "DynamicResult", "TimeStepper", "critical_damping", "dynamic_indent",
           "kinetic_energy", "lumped_mass", "strain_energy"]

log = logging.getLogger(__name__)

#: the ``steps.csv`` columns only this path's records carry (a quasi-static run has none of
#: them): the time steps' and the polished depths' (:func:`dynamic_indent`'s ``on_step``)
STEP_COLUMNS = ("phase", "time", "dt", "kinetic_energy", "strain_energy", "out_of_balance",
                "ke_se_warning", "hold_time", "polish_change", "relaxed_negative_eigenvalues")


# --------------------------------------------------------------------------------------------
# The lumped mass
# --------------------------------------------------------------------------------------------


def _element_mass_diagonal(basis):
    r"""``∫_e φ_i · φ_i`` of every local basis function on every element, shape (n_local, n_el)
    (vector elements: summed over components)."""
    squares = [np.asarray(phi[0]) ** 2 for phi in basis.basis]
    squares = [s.reshape(-1, *basis.dx.shape).sum(axis=0) for s in squares]
    return np.stack([(s * basis.dx).sum(axis=-1) for s in squares])


def _hrz_mass(basis, element_mass, n):
    """Scatter the HRZ-scaled element diagonals ``element_mass`` (n_local, n_el) to ``n`` global
    dofs (``basis.element_dofs``)."""
    return np.bincount(basis.element_dofs.ravel(), weights=element_mass.ravel(), minlength=n)


def lumped_mass(model, density=1.0):
    r"""Diagonal mass of the state ``x = [U ; W]`` at areal density ``density``, shape (n_dofs,).

    - ``W`` value dofs (vertex values): the vertex's area, a third of each triangle around it
      (the row sums of the P1 consistent mass): ``Σ m = density × mesh area``.
    - ``W`` derivative dofs (Morley's edge normal derivatives; Argyris' gradients, Hessians and
      edge normal derivatives): HRZ lumping -- the element's consistent diagonal ``∫ φ_i²``
      scaled by the element's area over the sum of its value dofs' diagonal entries.  These
      masses are ``O(h²)`` (``O(h⁴)`` for Hessians) of the value dofs': positive, small.
    - ``U`` (Lagrange P1/P2, each component): HRZ lumping, ``Σ m = density × area`` per
      component (the P2 row sums vanish at the vertices: no row-sum lumping there).

    Why: a positive diagonal whose value dofs carry the exact areal mass, so that the dynamics
    of the deflection is that of the membrane, and the time step needs no mass solve.
    """
    mesh = model.mesh
    a, b = (mesh.p[:, mesh.t[i]] - mesh.p[:, mesh.t[0]] for i in (1, 2))
    area = 0.5 * np.abs(a[0] * b[1] - a[1] * b[0])
    wb = model.deflection_basis
    wb_exact = Basis(mesh, wb.elem, intorder=2 * wb.elem.maxdeg)   # ∫ φ² exactly
    d = _element_mass_diagonal(wb_exact)
    value = np.isin(wb_exact.element_dofs, wb.nodal_dofs[0])
    scale = area / np.where(value, d, 0.0).sum(axis=0)
    m_w = _hrz_mass(wb_exact, np.where(value, 0.0, d * scale), model.n_deflection)
    m_w[wb.nodal_dofs[0]] = np.bincount(mesh.t.ravel(), weights=np.tile(area / 3, 3),
                                        minlength=mesh.p.shape[1])    # vertex areas
    ub = model.inplane_basis
    ub_exact = Basis(mesh, ub.elem, intorder=2 * ub.elem.maxdeg)
    d = _element_mass_diagonal(ub_exact)
    components = np.asarray(ub_exact.basis[0][0]).shape[0]
    m_u = _hrz_mass(ub_exact, d * (components * area / d.sum(axis=0)), model.n_inplane)
    return density * np.concatenate([m_u, m_w])


def kinetic_energy(velocity, mass):
    """``½ Σ m v²`` of the free velocities ``velocity`` with the reduced lumped mass ``mass``."""
    return 0.5 * float(mass @ velocity ** 2)


def strain_energy(model, x):
    """Bending plus stretching energy of the state ``x`` (the potential without the pressure's
    work): the paper's SE, against which the kinetic energy is measured."""
    bending, stretching, _ = model.energy_parts(x)
    return float(bending + stretching)


def critical_damping(K, mass):
    r"""``α_c = 2 ω_1``: the damping that is critical for the slowest mode of ``K φ = ω² M φ``.

    ``K`` the reduced tangent (sparse, symmetric) of a stable equilibrium, ``mass`` its reduced
    lumped mass (shape (m,)).  Shift-invert Lanczos just below zero; ``nan`` where the state is
    unstable (``ω_1² < 0``: no oscillation to damp).  Why: ``α`` near ``α_c`` relaxes the
    slowest mode fastest; far above it the mode creeps at ``ω_1² / α``, far below it rings.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    sigma = -1e-8 * float(np.abs(K.diagonal()).max() / mass.max())
    shifted = K.copy()
    shifted.setdiag(K.diagonal() - sigma * mass)
    factor = factorize(shifted)
    n = K.shape[0]
    op = spla.LinearOperator((n, n), matvec=factor.solve, dtype=float)
    start = np.random.default_rng(0).standard_normal(n)
    lam = spla.eigsh(K, k=1, M=sp.diags(mass).tocsr(), sigma=sigma, which="LM", OPinv=op,
                     v0=start, tol=1e-6, return_eigenvectors=False)[0]
    return 2.0 * float(np.sqrt(lam)) if lam > 0 else float("nan")


# --------------------------------------------------------------------------------------------
# One time step
# --------------------------------------------------------------------------------------------


class _StepFailed(RuntimeError):
    """A time step's modified Newton did not converge (the caller cuts ``dt``)."""


class TimeStepper:
    r"""Backward-Euler time steps of the free unknowns ``y`` at prescribed depths ``δ``.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    prescribed : femshell.fem.model.Constraints
        The constraints with the indenter's ``dofs`` prescribed (one ``Z`` for the path).
    dofs : ndarray of int
        The indenter's dofs.
    direction : ndarray, shape (n_dofs,)
        The indenter's shift ``s``: its dofs' values are ``x_p - δ s`` (the force is ``-s·R``).
    base : ndarray
        The indenter dofs' pressurized values ``x_p[dofs]``.
    mass : ndarray, shape (n_dofs,)
        The lumped mass (:func:`lumped_mass`); reduced here to ``Zᵀ M Z`` (diagonal).
    options : femshell.options.DynamicOptions

    The factorization of ``K_y + c M_y``, ``c = 1/dt² + α/dt``, is kept across iterations and
    steps while ``c`` is unchanged; it is refactorized at the current iterate when one
    iteration lowers the residual by less than ``refactor_ratio`` (an iteration that raises
    it is undone first).  ``factorizations`` counts them.
    """

    def __init__(self, model, prescribed, dofs, direction, base, mass, options):
        self.model, self.prescribed, self.options = model, prescribed, options
        self.dofs, self.direction, self.base = dofs, direction, base
        self.shift = direction[dofs]
        Z = prescribed.Z
        self.mass = np.asarray(Z.multiply(Z).T @ mass).ravel()
        self.residual_scale = float(np.linalg.norm(
            prescribed.reduce_vector(model.load_vector())))
        self.factor, self.factor_c, self.factorizations = None, None, 0
        self.full_residual = None

    def constraints(self, delta):
        """The constraints with the indenter at depth ``delta``."""
        return self.prescribed.with_values(self.dofs, self.base - delta * self.shift)

    def release(self):
        """Drop the kept factorization (before other solvers factorize matrices of its size)."""
        self.factor, self.factor_c = None, None

    def _residual(self, cons, y, c, anchor):
        """Dynamic residual ``Zᵀ R + c M y - anchor`` at ``y`` and its scaled norm."""
        self.full_residual = self.model.residual(cons.expand(y))
        g = cons.reduce_vector(self.full_residual) + c * self.mass * y - anchor
        return g, float(np.linalg.norm(g)) / self.residual_scale

    def _factorize(self, cons, y, c):
        K = self.model.reduce_tangent(self.model.tangent(cons.expand(y)), cons)
        A = K.copy()                  # K + c M on K's pattern (the cached analysis fits it)
        A.setdiag(K.diagonal() + c * self.mass)
        try:
            self.factor = factorize(A)
        except np.linalg.LinAlgError as err:
            raise _StepFailed(f"the iteration matrix is singular ({err})") from err
        self.factor_c = c
        self.factorizations += 1

    def step(self, y, v, delta, dt):
        """One step from ``(y, v)`` to the depth ``delta`` over ``dt``: returns ``(y', v',
        iterations, residual)``; raises :class:`_StepFailed` when it does not converge."""
        o = self.options
        cons = self.constraints(delta)
        c1, c2 = 1.0 / dt ** 2, o.alpha / dt
        c, anchor = c1 + c2, self.mass * (c1 * (y + dt * v) + c2 * y)
        if self.factor_c != c:
            self.release()
        y_new = y + dt * v                         # constant-velocity predictor
        g, r = self._residual(cons, y_new, c, anchor)
        for k in range(1, o.max_iter + 1):
            if r <= o.step_rtol:
                return y_new, (y_new - y) / dt, k - 1, r
            fresh = self.factor is None
            if fresh:
                self._factorize(cons, y_new, c)
            y_try = y_new - self.factor.solve(g)
            g_try, r_try = self._residual(cons, y_try, c, anchor)
            if not np.isfinite(r_try) or (fresh and r_try > r):
                raise _StepFailed(f"the residual grew from {r:.2e} to {r_try:.2e} with a "
                                  f"fresh iteration matrix at iteration {k}")
            if r_try > o.refactor_ratio * r:
                self.release()                     # slow: a fresh matrix next iteration
            if r_try < r:
                y_new, g, r = y_try, g_try, r_try
        if r <= o.step_rtol:
            return y_new, (y_new - y) / dt, o.max_iter, r
        raise _StepFailed(f"no convergence in {o.max_iter} iterations (residual {r:.2e})")


# --------------------------------------------------------------------------------------------
# The path
# --------------------------------------------------------------------------------------------


@dataclass
class _Motion:
    """Where the trajectory is: time ``t``, depth ``delta``, free state ``y`` and velocity
    ``v``, the next time step ``dt``."""

    t: float
    delta: float
    y: np.ndarray
    v: np.ndarray
    dt: float


@dataclass
class DynamicResult:
    """Outcome of :func:`dynamic_indent`.

    Attributes
    ----------
    saved : list of (record, x)
        The polished equilibria at the saved depths (their records as ``on_step`` got them).
    steps, factorizations : int
        Time steps taken and iteration matrices factorized (polish and inertia not counted).
    alpha_critical : float
        :func:`critical_damping` at the start of the ramp (``α / α_c``: how far from critical).
    max_ke_se : float
        The largest ``KE / SE`` of the ramp.
    ke_se_warnings : int
        Ramp steps with ``KE / SE > ke_se_warn``.
    time : float
        The simulated time.
    """

    saved: list = field(default_factory=list)
    steps: int = 0
    factorizations: int = 0
    alpha_critical: float = float("nan")
    max_ke_se: float = 0.0
    ke_se_warnings: int = 0
    time: float = 0.0
    unreported: tuple = (0.0, 0)      # (wall_s, iterations) of the steps since the last row

    def summary(self) -> dict:
        """The numbers (not the states), for ``summary.json``."""
        return dict(steps=self.steps, factorizations=self.factorizations,
                    alpha_critical=self.alpha_critical, max_ke_se=self.max_ke_se,
                    ke_se_warnings=self.ke_se_warnings, time=self.time)


def _seeded_noise(model, cons, options):
    """White noise of std ``options.noise`` on the free ``W`` vertex values (seeded), as free
    unknowns (zero elsewhere); shape (m,)."""
    x = np.zeros(model.n_dofs)
    if options.noise > 0:
        dofs = model.vertex_deflection_dofs(np.arange(model.mesh.p.shape[1]))
        x[dofs] = options.noise * np.random.default_rng(options.seed).standard_normal(dofs.size)
    return cons.Z.T @ x


def _timed_step(stepper, motion, delta_of, result):
    """Take one time step (``delta_of(dt)``: the depth at its end), cutting ``dt`` by
    ``shrink`` and retrying after a failure; returns ``(dt taken, iterations, residual)`` and
    updates ``motion``, whose next ``dt`` grows after a fast step.  Raises
    :class:`PathFailure` below ``dt_min``."""
    o, dt = stepper.options, motion.dt
    while True:
        delta = delta_of(dt)
        try:
            y, v, iterations, residual = stepper.step(motion.y, motion.v, delta, dt)
            break
        except _StepFailed as err:
            log.warning("dynamic: step dt = %.3g to delta = %.6g failed (%s); dt x %g", dt,
                        delta, err, o.shrink)
            dt *= o.shrink
            if dt < o.dt_min:
                raise PathFailure(
                    f"dynamic relaxation stopped at delta = {motion.delta:.6g}, t = "
                    f"{motion.t:.6g}: the time step fell below [dynamic] dt_min = {o.dt_min:g}"
                    "; try a smaller ramp_rate, a larger alpha or a smaller dt",
                    state=stepper.constraints(motion.delta).expand(motion.y),
                    delta=motion.delta) from err
    motion.t, motion.delta, motion.y, motion.v = motion.t + dt, delta, y, v
    motion.dt = min(o.dt_max, o.growth * dt) if iterations <= o.fast_iterations else dt
    result.steps += 1
    return dt, iterations, residual


def _step_record(stepper, motion, phase, dt, iterations, residual, t0):
    """The ``steps.csv`` record of a time step (``residual``: the converged dynamic residual;
    ``out_of_balance``: the scaled static residual ``‖Zᵀ R‖`` the inertia carries)."""
    model, cons = stepper.model, stepper.constraints(motion.delta)
    x = cons.expand(motion.y)
    bending, stretching, work = model.energy_parts(x)
    out_of_balance = np.linalg.norm(cons.reduce_vector(stepper.full_residual))
    return dict(stage="dynamic", phase=phase, delta=motion.delta, time=motion.t, dt=dt,
                force=-float(stepper.direction @ stepper.full_residual),
                energy=float(bending + stretching - work),
                kinetic_energy=kinetic_energy(motion.v, stepper.mass),
                strain_energy=float(bending + stretching), newton_iterations=iterations,
                residual=residual, out_of_balance=out_of_balance / stepper.residual_scale,
                wall_s=time.perf_counter() - t0, saved=False)


def _ramp(stepper, motion, target, result, on_step):
    """Ramp the depth at ``ramp_rate`` from ``motion.delta`` to ``target`` (landing on it),
    warning while ``KE / SE > ke_se_warn``."""
    o, over, planned = stepper.options, False, motion.dt
    while motion.delta < target:
        t0 = time.perf_counter()
        start = motion.delta
        remaining = (target - start) / o.ramp_rate
        if remaining < (1 + 0.25) * motion.dt:           # land, leaving no sliver
            planned, motion.dt = motion.dt, remaining
        dt, iterations, residual = _timed_step(
            stepper, motion, lambda h: target if h >= remaining else start + o.ramp_rate * h,
            result)
        record = _step_record(stepper, motion, "ramp", dt, iterations, residual, t0)
        ratio = record["kinetic_energy"] / max(record["strain_energy"], np.finfo(float).tiny)
        result.max_ke_se = max(result.max_ke_se, ratio)
        if ratio > o.ke_se_warn:
            result.ke_se_warnings += 1
            if not over:
                log.warning("dynamic: KE/SE = %.3g > %g at delta = %.6g: the ramp is not "
                            "quasi-static (lower [dynamic] ramp_rate)", ratio, o.ke_se_warn,
                            motion.delta)
        over = ratio > o.ke_se_warn
        record["ke_se_warning"] = over
        _report(record, on_step, stepper, motion, result, last=motion.delta >= target)
    motion.dt = planned                               # (not the landing step's)


def _hold(stepper, motion, result, on_step):
    """Hold the depth until ``KE <= relax_tol x SE`` or ``max_hold_time``; returns the hold's
    duration and the last kinetic energy."""
    o, t_start = stepper.options, motion.t
    cons = stepper.constraints(motion.delta)
    ke = kinetic_energy(motion.v, stepper.mass)
    se = strain_energy(stepper.model, cons.expand(motion.y))
    while ke > o.relax_tol * se and motion.t - t_start < o.max_hold_time:
        t0 = time.perf_counter()
        dt, iterations, residual = _timed_step(stepper, motion, lambda h: motion.delta, result)
        record = _step_record(stepper, motion, "hold", dt, iterations, residual, t0)
        ke, se = record["kinetic_energy"], record["strain_energy"]
        last = ke <= o.relax_tol * se or motion.t - t_start >= o.max_hold_time
        _report(record, on_step, stepper, motion, result, last)
    if ke > o.relax_tol * se:
        log.warning("dynamic: the motion at delta = %.6g did not relax in max_hold_time = %g "
                    "(KE/SE = %.2e > relax_tol = %g): polished as it is", motion.delta,
                    o.max_hold_time, ke / se, o.relax_tol)
    return motion.t - t_start, ke


def _report(record, on_step, stepper, motion, result, last):
    """Pass every ``record_every``-th time step's record to ``on_step`` (and the ``last`` of a
    ramp or hold), its ``wall_s`` and ``newton_iterations`` summed since the one before."""
    log.debug("dynamic: t %.4g  delta %.6g  dt %.3g  KE %.3e  SE %.6g  newton %d",
              motion.t, motion.delta, record["dt"], record["kinetic_energy"],
              record["strain_energy"], record["newton_iterations"])
    wall, iterations = result.unreported
    wall, iterations = wall + record["wall_s"], iterations + record["newton_iterations"]
    if not (last or result.steps % stepper.options.record_every == 0):
        result.unreported = (wall, iterations)
        return
    result.unreported = (0.0, 0)
    if on_step is not None:
        on_step(dict(record, wall_s=wall, newton_iterations=iterations),
                stepper.constraints(motion.delta).expand(motion.y))


def _polished(stepper, motion, hold, newton_options):
    """The equilibrium damped Newton reaches from the relaxed state, with its inertia: the
    saved record (``stage = "indent"``) and state."""
    from femshell.solve.stability import lowest_eigenpairs, negative_eigenvalue_count

    t0 = time.perf_counter()
    model, cons = stepper.model, stepper.constraints(motion.delta)
    stepper.release()                  # the polish and the inertia factorize this size too
    relaxed = negative_eigenvalue_count(
        model.reduce_tangent(model.tangent(cons.expand(motion.y)), cons))
    solved = newton(EquilibriumProblem(model, cons), motion.y, **newton_options)
    x = cons.expand(solved.state)
    K = model.reduce_tangent(model.tangent(x), cons)
    negative = negative_eigenvalue_count(K)
    lowest = float(lowest_eigenpairs(K, k=2)[0][0])
    record = dict(stage="indent", phase="polish", delta=motion.delta, time=motion.t,
                  force=model.reaction_force(x, stepper.direction), energy=solved.energy,
                  kinetic_energy=hold[1], strain_energy=strain_energy(model, x),
                  newton_iterations=solved.iterations, residual=solved.residual,
                  stop_reason=solved.stop_reason, hold_time=hold[0],
                  polish_change=float(np.abs(solved.state - motion.y).max()),
                  negative_eigenvalues="" if negative is None else negative,
                  relaxed_negative_eigenvalues="" if relaxed is None else relaxed,
                  lowest_eigenvalue=lowest, wall_s=time.perf_counter() - t0, saved=True)
    log.info("dynamic: delta %.6g polished (newton %d, residual %.1e, moved %.2e): force "
             "%.8g, energy %.10g, %s negative eigenvalue(s) (the relaxed state's: %s)",
             motion.delta, solved.iterations, solved.residual, record["polish_change"],
             record["force"], solved.energy, record["negative_eigenvalues"], relaxed)
    return record, x


def dynamic_indent(model, constraints, pressurized_state, depths, kind="point",
                   punch_radius=None, options=None, start=None, on_step=None, control=None,
                   **newton_options):
    r"""Indent the pressurized cap by dynamic relaxation, saving polished equilibria at
    ``depths``.

    Parameters
    ----------
    model, constraints
        The shell and its clamped-edge constraints.
    pressurized_state : ndarray, shape (n_dofs,)
        Equilibrium at full pressure, ``δ = 0`` (the indenter's values are ``x_p - δ s``).
    depths : sequence of float
        Increasing depths at which the motion is held, relaxed and polished.
    kind, punch_radius
        The indenter (:func:`femshell.solve.path.indenter_dofs`).
    options : femshell.options.DynamicOptions, optional
    start : tuple ``(delta, x)``, optional
        The equilibrium the ramp starts from, at rest (plus the seeded noise).  Default: the
        quasi-static path (:func:`femshell.solve.path.indent`) to ``options.start_depth``, or
        the pressurized state when that is 0; its steps go to ``on_step`` as unsaved
        ``stage = "indent"`` records.
    on_step : callable, optional
        ``on_step(record, x)`` after every time step (``stage = "dynamic"``: ``phase`` "ramp"
        or "hold", ``delta, time, dt, force, energy, kinetic_energy, strain_energy,
        newton_iterations, residual, out_of_balance, wall_s``) and every polished depth
        (``stage = "indent"``, ``saved = True``, with ``negative_eigenvalues,
        lowest_eigenvalue, hold_time, polish_change`` and ``relaxed_negative_eigenvalues``: the
        inertia of the relaxed state the polish started from -- positive where the motion
        still sat on a saddle).
    control : femshell.options.StepControl, optional
        The lead-in's step control (:func:`femshell.solve.path.indent`).
    **newton_options
        Fields of :class:`femshell.options.NewtonOptions` for the lead-in and the polish.

    Returns
    -------
    DynamicResult

    Raises
    ------
    femshell.solve.path.PathFailure
        A time step failed below ``dt_min``.
    femshell.solve.newton.NewtonFailure
        A polish did not converge.
    """
    o = DynamicOptions() if options is None else options
    x_p = np.asarray(pressurized_state, dtype=float)
    delta0, x0 = start if start is not None else _lead_in(
        model, constraints, x_p, o.start_depth, dict(kind=kind, punch_radius=punch_radius,
                                                     control=control, **newton_options),
        on_step)
    targets = [float(d) for d in depths if d > delta0 + 1e-12]
    if any(b <= a for a, b in zip(targets, targets[1:])):
        raise ValueError(f"depths={list(depths)} must be strictly increasing")
    dofs, s = indenter_dofs(model, kind, punch_radius)
    prescribed = constraints.with_prescribed(dofs, x_p[dofs])
    stepper = TimeStepper(model, prescribed, dofs, s, x_p[dofs], lumped_mass(model, o.density),
                          o)
    cons = stepper.constraints(delta0)
    y0 = cons.restrict(x0) + _seeded_noise(model, cons, o)
    motion = _Motion(0.0, float(delta0), y0, np.zeros_like(y0), o.dt)
    K0 = model.reduce_tangent(model.tangent(x0), cons)
    result = DynamicResult(alpha_critical=critical_damping(K0, stepper.mass))
    log.info("dynamic: from delta = %.6g, alpha = %g (critical for the slowest mode: %.4g), "
             "dt = %g, ramp %g per unit time, noise %g", delta0, o.alpha,
             result.alpha_critical, o.dt, o.ramp_rate, o.noise)
    for target in targets:
        _ramp(stepper, motion, target, result, on_step)
        hold = _hold(stepper, motion, result, on_step)
        record, x = _polished(stepper, motion, hold, newton_options)
        if on_step is not None:
            on_step(record, x)
        result.saved.append((record, x))
    result.factorizations, result.time = stepper.factorizations, motion.t
    return result


def _lead_in(model, constraints, x_p, depth, path_options, on_step):
    """``(depth, x)``: the quasi-static equilibrium the ramp starts from (its steps reported
    as unsaved ``indent`` records; ``path_options``: :func:`femshell.solve.path.indent`'s
    keywords); the pressurized state at depth 0."""
    if depth <= 0:
        return 0.0, x_p
    report = None if on_step is None else (lambda r, x: on_step(dict(r, saved=False), x))
    saved = indent(model, constraints, x_p, [depth], on_step=report, **path_options)
    return depth, saved[-1][1]
