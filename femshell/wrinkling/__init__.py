r"""Onset of wrinkling along the axisymmetric path, and the switch to the wrinkled branch.

The indented cap first deforms axisymmetrically.  At the critical depth ``δ_c`` the axisymmetric
equilibrium stops being a minimum of the energy (paper, section 3: the near-threshold (NT)
analysis, whose 1D counterpart is :mod:`femshell.reference.near_threshold`); past it the shell wrinkles
with ``m_c`` wrinkles around the pole.  This module does the same in 2D:

1. **Stability along the path** (:class:`OnsetMonitor`, an ``on_step`` for
   :func:`femshell.solve.path.indent`): at each converged step the reduced tangent ``K_y = Zᵀ K Z`` is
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
   :func:`femshell.solve.path.indent` that ``[wrinkling] follow = true`` runs): all of the above along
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
:class:`OnsetMonitor` adds to each step record of :func:`~femshell.solve.path.indent` (so that a
runner writes them to ``steps.csv``): ``negative_eigenvalues`` (inertia count),
``lowest_eigenvalue`` (Jacobi metric, see :func:`femshell.solve.stability.lowest_eigenpairs`; NaN
where only the inertia was computed), ``lowest_wave_number`` (of the lowest mode; -1 where not
computed), ``asymmetry``, ``branch`` ("axisymmetric" or "left axisymmetric") and
``stability_wall_s``.

Cost: per checked step one extra factorization (inertia) and, with ``eigen=True``, a
shift-invert Lanczos; per bisection point a plain-Newton solve (1-3 iterations) and one
factorization.
"""

from femshell.wrinkling.diagnostics import (DEFAULT_RADII, axisymmetry_defect, azimuthal_power,
                                            mesh_rotation, wave_number)
from femshell.wrinkling.follow import SLIDE_MAX_ITERATIONS, BranchFollower, slide
from femshell.wrinkling.onset import (ASYMMETRY_TOL, NEUTRAL_EIGENVALUE, STABILITY_COLUMNS, Onset,
                                      OnsetMonitor, OnsetNotFound, axisymmetric_newton,
                                      find_onset, locate_onset)
from femshell.wrinkling.switch import imperfection, switch_branch, wrinkle_amplitude

__all__ = ["Onset", "OnsetNotFound", "OnsetMonitor", "find_onset", "locate_onset",
           "azimuthal_power", "wave_number", "mesh_rotation", "axisymmetry_defect", "imperfection",
           "switch_branch", "wrinkle_amplitude", "axisymmetric_newton", "BranchFollower",
           "STABILITY_COLUMNS", "ASYMMETRY_TOL", "NEUTRAL_EIGENVALUE", "slide",
           "SLIDE_MAX_ITERATIONS", "DEFAULT_RADII"]
