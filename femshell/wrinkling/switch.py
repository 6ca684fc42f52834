"""Branch switching: from the axisymmetric saddle past the onset to the wrinkled branch.

Rule: perturb the saddle by a reproducible imperfection (the critical mode or seeded noise) and
let damped Newton slide down.  Why: its Levenberg--Marquardt shift keeps every step a descent
step, so it leaves the saddle for the nearby wrinkled minimum instead of returning.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from femshell.fem.model import EquilibriumProblem
from femshell.options import FOLLOW_DEFAULTS, FollowOptions
from femshell.solve.newton import newton
from femshell.solve.stability import lowest_eigenpairs
from femshell.wrinkling.diagnostics import wave_number
from femshell.wrinkling.onset import equilibrium_stability

log = logging.getLogger(__name__)


def imperfection(model, constraints, x, kind="mode", amplitude=1e-2, seed=0, mode=None,
                 radii=None):
    r"""A reproducible perturbation of the state ``x`` off the axisymmetric branch.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    constraints : femshell.fem.model.Constraints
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
        dx = _mode_perturbation(model, constraints, x, mode, rng, record)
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


def _mode_perturbation(model, constraints, x, mode, rng, record):
    """The unscaled perturbation of kind "mode": the admissible part of ``mode``, or the lowest
    eigenvector at ``x`` -- a degenerate pair's two combined at a phase drawn from ``rng``
    (recorded in ``record``: ``eigenvalue``, ``phase``, or ``source``)."""
    if mode is None:
        K = model.reduce_tangent(model.tangent(x), constraints)
        vals, vecs = lowest_eigenpairs(K, k=4)
        record["eigenvalue"] = float(vals[0])
        dx = constraints.Z @ vecs[:, 0]
        if abs(vals[1] - vals[0]) <= 1e-6 * abs(vals[0]):   # degenerate pair: a phase
            phi = rng.uniform(0, 2 * np.pi)
            dx = np.cos(phi) * dx + np.sin(phi) * (constraints.Z @ vecs[:, 1])
            record["phase"] = float(phi)
        return dx
    dx = np.asarray(mode, dtype=float).copy()
    if dx.shape != (model.n_dofs,):
        raise ValueError(f"mode has shape {dx.shape}, expected ({model.n_dofs},) (a "
                         "global vector, e.g. Onset.mode)")
    dx = constraints.Z @ constraints.restrict(constraints.x_D + dx)   # admissible part
    record["source"] = "given"
    return dx


def wrinkle_amplitude(model, constraints, x, mode, problem=None, slaving=None,
                      options: FollowOptions = FOLLOW_DEFAULTS):
    r"""The wrinkle amplitude ``max |δW|`` to inject along ``mode`` just past the onset: the
    minimizer of the amplitude equation, times ``slaving``; None where it has no minimum.

    Along ``x + a φ`` (``φ`` the critical mode scaled to ``max |δW| = 1``) the energy of a
    supercritical pitchfork is ``ΔE(a) = α a² + β a⁴`` (no cubic term: rotating a ``cos mθ``
    pattern by ``π / m`` flips its sign), minimal at ``a* = (-α / 2β)^½``.  ``α = ½ φᵀ K φ`` is
    exact (the tangent at ``x``); ``β`` is fitted from the energy at ``a = 2 a*`` (twice, starting
    from ``a = 1e-2``), where the ``a⁶`` terms that spoil a fit at the usual ``1e-2 δ`` are small.
    Why ``slaving``: the frozen-mode ``β`` is too stiff -- the axisymmetric state adjusts to
    ``O(a²)`` and softens the quartic, so the equilibrium lies further out; ``slaving = 2``
    covers a softening of up to 4x and starts Newton just above the minimum, where it converges
    fastest.

    Parameters
    ----------
    model, constraints
        The shell and the constraints at this depth.
    x : ndarray, shape (n_dofs,)
        The axisymmetric equilibrium just past the onset (one unstable ``cos / sin`` pair).
    mode : ndarray, shape (n_dofs,)
        The critical mode (global, e.g. :attr:`Onset.mode`).
    problem : femshell.fem.model.EquilibriumProblem, optional
    slaving : float, default ``options.slaving``
    options : FollowOptions

    Returns
    -------
    float or None
        ``slaving * a*`` in units of ``W``, or None if ``α >= 0`` or the fitted ``β <= 0``.
    """
    slaving = options.slaving if slaving is None else slaving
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


def switch_branch(model, constraints, x_axisym, mode_or_seed="mode", amplitude=1e-2, k=None,
                  radii=None, options: FollowOptions = FOLLOW_DEFAULTS, **newton_options):
    r"""Leave the axisymmetric branch past ``δ_c``: perturb, then damped Newton to equilibrium.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    constraints : femshell.fem.model.Constraints
        Constraints at this depth (clamped edge and indenter), which ``x_axisym`` satisfies.
    x_axisym : ndarray, shape (n_dofs,)
        Axisymmetric equilibrium past ``δ_c`` (unstable).
    mode_or_seed : ndarray or int or "mode"
        ndarray, shape (n_dofs,): inject this mode (e.g. :attr:`Onset.mode`); int: a random
        imperfection with this seed; ``"mode"``: the lowest eigenmode at ``x_axisym``.
    amplitude : float, default 1e-2
        ``max |δW|`` of the imperfection (units of ``W``; ``1e-2 δ`` is a good choice).
    k : int, default ``options.eigenpairs``
        Eigenpairs for the stability check of the result.
    radii : array_like, optional
        Rings for wave numbers.
    options : FollowOptions
    **newton_options
        For :func:`femshell.solve.newton.newton` (default ``rtol = options.rtol``, ``max_iter =
        options.switch_max_iter``: near onset the wrinkled state has soft modes and damped
        Newton takes tens of iterations).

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
        ``asymmetry`` (:func:`axisymmetry_defect` against ``x_axisym``: every ``m`` counts),
        ``wrinkled`` (``asymmetry > options.wrinkled_asymmetry``: the solution left the
        axisymmetric branch), ``wall_s``.

    Raises
    ------
    femshell.solve.newton.NewtonFailure
        If Newton does not converge from the perturbed state.
    """
    t0 = time.perf_counter()
    k = options.eigenpairs if k is None else k
    x_axisym = np.asarray(x_axisym, dtype=float)
    dx, rec = _switch_imperfection(model, constraints, x_axisym, mode_or_seed, amplitude, radii)
    newton_kw = dict(rtol=options.rtol, max_iter=options.switch_max_iter)
    newton_kw.update(newton_options)
    problem = EquilibriumProblem(model, constraints)
    e_axi = problem.energy(constraints.restrict(x_axisym))
    result = newton(problem, constraints.restrict(x_axisym + dx), **newton_kw)
    x = constraints.expand(result.state)
    stab, _, _ = equilibrium_stability(model, constraints, x, k, radii, eigen=True,
                                       reference=x_axisym, options=options)
    info = _switch_info(model, x, x_axisym, rec, result, e_axi, stab, radii)
    info["wrinkled"] = info["asymmetry"] > options.wrinkled_asymmetry
    info["wall_s"] = time.perf_counter() - t0
    log.info("switch_branch: %s  newton %d  energy drop %.3e  m = %d  negative %d  asymmetry "
             "%.1e  %.1f s", rec, result.iterations, info["energy_drop"], info["wave_number"],
             info["negative_eigenvalues"], info["asymmetry"], info["wall_s"])
    return x, info


def _switch_imperfection(model, constraints, x_axisym, mode_or_seed, amplitude, radii):
    """The :func:`imperfection` ``(dx, record)`` that ``mode_or_seed`` of
    :func:`switch_branch` names: the lowest mode, a seeded noise, or a given mode."""
    if isinstance(mode_or_seed, str):
        if mode_or_seed != "mode":
            raise ValueError(f"mode_or_seed={mode_or_seed!r}: pass 'mode', a mode vector or an "
                             "int seed")
        return imperfection(model, constraints, x_axisym, "mode", amplitude, radii=radii)
    if np.ndim(mode_or_seed) == 0:
        return imperfection(model, constraints, x_axisym, "random", amplitude,
                            seed=int(mode_or_seed), radii=radii)
    return imperfection(model, constraints, x_axisym, "mode", amplitude, mode=mode_or_seed,
                        radii=radii)


def _switch_info(model, x, x_axisym, rec, result, e_axi, stab, radii):
    """:func:`switch_branch`'s ``info`` (without ``wrinkled``): the energies, the stability of
    the result and the wrinkles ``W - W_axisym``."""
    dw = x - x_axisym
    return dict(imperfection=rec, newton_iterations=result.iterations, residual=result.residual,
                energy_axisymmetric=float(e_axi), energy=float(result.energy),
                energy_drop=float(e_axi - result.energy),
                negative_eigenvalues=stab["negative_eigenvalues"],
                lowest_eigenvalue=stab["lowest_eigenvalue"],
                minimum=stab["negative_eigenvalues"] == 0,
                wave_number=wave_number(model, dw, radii),
                wrinkle_amplitude=float(np.max(np.abs(model.nodal_deflection(dw)))),
                asymmetry=stab["asymmetry"], wall_s=0.0)
