"""The indented default cap in 2D against the converged 1D axisymmetric solver (before wrinkling).

Default cap: tau = 188.83, nu = 0.3, L / l_p = 14.967; point indenter or the 5 mm flat punch
(a = 0.0935 l_p); pressurize, then indent to delta = 0.5, 1, 2.  Reference forces from
``femshell.reference.axisym.indentation_path`` (refine = 1 and 2 agree to 8 digits):

    point: F = 0.47577209, 1.12541692, 2.69321759
    flat:  F = 0.67006009, 1.41932649, 3.14637335

The 2D meshes must resolve the indenter's own length scale (:func:`resolved_recipe`), or the
force error stalls under refinement:

* point: the Foppl core.  Under a point load the membrane stress grows as rho^(-2/3) toward the
  pole and bending takes over at rho ~ tau^(-3/2) = 3.9e-4: the pole spacing must be below it.
* flat: the bending boundary layer at the contact rim (width 2^(1/2)/tau = 7.5e-3).  Argyris
  converges at rate 1 there, because it is C2 at vertices and the curvature W_rr jumps at the
  clamped-like rim; prescribing the rim Hessians as well locks, so ``indenter_dofs`` leaves them
  free.

Each bound sits above the error measured with this file's protocol (rtol = 1e-10) against the
converged 1D forces; ``validation/reports/compare_1d/compare_1d.md`` has the full tables and
docs/history/fem-and-post.md the numbers that chose the recipe.
"""

import dataclasses
import math

import numpy as np
import pytest

from femshell.fem.mesh import polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.solve.path import indent, pressurize

TAU, NU = 188.83099019266635, 0.3
CAP = 0.8 / 0.05345224838248488           # L / l_p of the paper's shell at 1 kPa
PUNCH = 0.005 / 0.05345224838248488       # the 5 mm flat punch, in l_p
DEPTHS = (0.5, 1.0, 2.0)
FORCE_1D = {"point": (0.47577209, 1.12541692, 2.69321759),
            "flat": (0.67006009, 1.41932649, 3.14637335)}


def resolved_recipe(level, indenter):
    """The production ``recipe_for``, which resolves the indenter zone at every level (since this
    study): point ``h_pole = 0.25 tau^(-3/2) 2^-level``; flat rim spacing
    ``0.4 (2^(1/2)/tau) 2^-level`` (``punch_layer=True``, the default)."""
    a = PUNCH if indenter == "flat" else None
    return recipe_for(CAP, 24, delta_max=max(DEPTHS), tau=TAU, level=level, punch_radius=a)


def force_errors(element, level, indenter, depths=DEPTHS):
    """Signed relative force errors F_2D / F_1D - 1 at ``depths``."""
    a = PUNCH if indenter == "flat" else None
    model = ShellModel(polar_mesh(resolved_recipe(level, indenter)), TAU, NU, element=element)
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, rtol=1e-10).state
    saved = indent(model, constraints, x_p, depths, kind=indenter, punch_radius=a, rtol=1e-10,
                   initial_step=0.5)
    ref = [FORCE_1D[indenter][DEPTHS.index(d)] for d in depths]
    return np.array([r["force"] / f - 1 for (r, _), f in zip(saved, ref)])


def test_resolved_recipe_resolves_the_indenter_zone():
    point, flat = resolved_recipe(0, "point"), resolved_recipe(0, "flat")
    assert point.h_pole == pytest.approx(0.25 * TAU ** -1.5)          # 9.6e-5 < the core 3.9e-4
    assert PUNCH / flat.punch_rings <= 0.4 * math.sqrt(2) / TAU     # <= 3.0e-3 < layer 7.5e-3
    assert resolved_recipe(1, "point").h_pole == pytest.approx(point.h_pole / 2)


# -- fast: the coarsest level, loose but honest bounds (measured error in the comments) ----------

def test_morley_point_force_coarse():
    # level -2 (2032 triangles): +1.30e-2 at delta = 1; rate 2 beyond (see the slow test)
    err = force_errors("morley", -2, "point", depths=(1.0,))
    assert 0 < err[0] < 2e-2


def test_morley_flat_force_coarse():
    # level -2 (2224 triangles): +6.9e-3 at delta = 1
    err = force_errors("morley", -2, "flat", depths=(1.0,))
    assert 0 < err[0] < 1.2e-2


# -- slow: refinement studies, one per element x indenter --------------------------------------

def observed_rates(errors):
    """log2 of the ratios of |errors| of consecutive levels (rows: levels, columns: depths)."""
    e = np.abs(np.asarray(errors))
    return np.log2(e[:-1] / e[1:])


@pytest.mark.slow
def test_morley_point_force_converges():
    # measured rates ~1.9-2.1 everywhere, level 0 errors up to 1.5e-3 (table in
    # docs/history/fem-and-post.md)
    errors = [force_errors("morley", level, "point") for level in (-2, -1, 0)]
    rates = observed_rates(errors)
    assert np.all(rates > 1.7), rates
    assert abs(errors[-1][1]) < 1e-3 and np.all(np.abs(errors[-1]) < 2e-3), errors[-1]


@pytest.mark.slow
def test_morley_flat_force_converges():
    # at delta = 0.5 the measured rate is 2.4-2.7; at delta = 1 and 2 the error changes sign
    # between levels (a positive rate-2 part and a smaller negative one), so only the
    # delta = 0.5 rate is asserted (table in docs/history/fem-and-post.md)
    errors = [force_errors("morley", level, "flat") for level in (-2, -1, 0)]
    rates = observed_rates(errors)
    assert np.all(rates[:, 0] > 2.0), rates
    assert np.all(np.abs(errors[-1]) < 1e-3), errors[-1]


@pytest.mark.slow
def test_argyris_point_force_converges():
    # measured rates 2.4-3.0, level -1 errors up to 2.4e-5 (docs/history/fem-and-post.md)
    errors = [force_errors("argyris", level, "point") for level in (-2, -1)]
    rates = observed_rates(errors)
    assert np.all(rates > 1.8), rates
    assert np.all(np.abs(errors[-1]) < 1e-4), errors[-1]


@pytest.mark.slow
def test_argyris_flat_force_converges():
    # measured rate 0.8-1, the curvature jump at the rim (C2 Argyris vertices), error ~0.075 h_rim
    # (docs/history/fem-and-post.md)
    errors = [force_errors("argyris", level, "flat") for level in (-2, -1)]
    rates = observed_rates(errors)
    assert np.all(rates > 0.7), rates
    assert np.all(np.abs(errors[-1]) < 1e-3), errors[-1]
