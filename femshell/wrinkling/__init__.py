r"""Onset of wrinkling along the axisymmetric path, and following the shell past it.

The indented cap first deforms axisymmetrically; at the critical depth ``δ_c`` that equilibrium
stops being a minimum of the energy and the shell wrinkles with ``m_c`` wrinkles around the pole
(paper, section 3; the 1D counterpart is :mod:`femshell.reference.near_threshold`).  Four stages,
each tuned by :class:`femshell.options.FollowOptions`:

1. **Stability along the path** (:mod:`~femshell.wrinkling.onset`, :class:`OnsetMonitor`): at
   each converged step the inertia of the reduced tangent ``K_y = Zᵀ K Z`` (Sylvester's law) and
   the state's :func:`axisymmetry_defect`.  Why inertia: wrinkling modes come in degenerate
   ``cos mθ / sin mθ`` pairs, so the count goes from 0 to 2 and a determinant's sign misses it.
2. **Bisection** (:func:`locate_onset`): between the last stable and the first unstable step,
   each trial depth solved by plain Newton (:func:`axisymmetric_newton`) from an axisymmetric
   predictor and classified by its inertia; ``m_c`` is the lowest mode's wave number just past
   ``δ_c``.
3. **Branch switching** (:mod:`~femshell.wrinkling.switch`, :func:`switch_branch`): an
   imperfection added to the saddle past ``δ_c`` and damped Newton down to the wrinkled state.
4. **Following the path** (:mod:`~femshell.wrinkling.follow`, :class:`BranchFollower`, the
   ``follower`` of :func:`femshell.solve.path.indent` that ``[wrinkling] follow = true`` runs):
   all of the above along one continuation, with a fresh perturbation whenever a later step
   lands on a saddle.

Rule for "unstable": a negative eigenvalue *or* a state that left the axisymmetric branch
(``asymmetry > asymmetry_tol``).  Why: the polar mesh is invariant under rotation by one
first-ring sector (:func:`mesh_rotation`), so plain Newton from an axisymmetric predictor stays on
the branch to round-off, but damped Newton's Levenberg--Marquardt shift amplifies the unstable
components and a step past ``δ_c`` may slide off the saddle by itself onto a stable wrinkled
state.  Wrinkles with ``m = 0 mod`` the mesh's rotation order are invisible to the rotation
average; a bisection point and a switch measure them against the axisymmetric branch at the same
depth (:func:`femshell.wrinkling.diagnostics.locked_harmonic_excess`).

Per-step records: :class:`OnsetMonitor` (and the follower) add the :data:`STABILITY_COLUMNS` to
each step record of :func:`~femshell.solve.path.indent`, for ``steps.csv``:
``negative_eigenvalues`` (inertia count), ``lowest_eigenvalue`` (Jacobi metric, see
:func:`femshell.solve.stability.lowest_eigenpairs`; NaN where only the inertia was computed),
``lowest_wave_number`` (-1 where not computed), ``asymmetry``, ``branch`` ("axisymmetric" or
"left axisymmetric") and ``stability_wall_s``.  Cost per checked step: one extra factorization
(inertia) and, with ``eigen=True``, a shift-invert Lanczos.

Measurements behind these rules: ``docs/history/wrinkling.md``.
"""

from femshell.options import FollowOptions
from femshell.wrinkling.diagnostics import (DEFAULT_RADII, axisymmetry_defect, azimuthal_power,
                                            mesh_rotation, wave_number)
from femshell.wrinkling.follow import SLIDE_MAX_ITERATIONS, BranchFollower, kick_seed, slide
from femshell.wrinkling.onset import (ASYMMETRY_TOL, NEUTRAL_EIGENVALUE, STABILITY_COLUMNS,
                                      Bracketed, Onset, OnsetMonitor, OnsetNotFound,
                                      axisymmetric_newton, equilibrium_stability, find_onset,
                                      indenter_constraints, locate_onset)
from femshell.wrinkling.switch import imperfection, switch_branch, wrinkle_amplitude

__all__ = ["Onset", "OnsetNotFound", "OnsetMonitor", "find_onset", "locate_onset",
           "azimuthal_power", "wave_number", "mesh_rotation", "axisymmetry_defect", "imperfection",
           "switch_branch", "wrinkle_amplitude", "axisymmetric_newton", "BranchFollower",
           "STABILITY_COLUMNS", "ASYMMETRY_TOL", "NEUTRAL_EIGENVALUE", "slide",
           "SLIDE_MAX_ITERATIONS", "DEFAULT_RADII", "FollowOptions", "Bracketed",
           "equilibrium_stability", "indenter_constraints", "kick_seed"]
