"""The graded polar mesh: ring counts following the radius in multiples of a prime above m_max,
zipped ring to ring, so that no rotation of order <= m_max maps it onto itself -- and the
discrete axisymmetric states carry no azimuthal harmonic a wrinkle could lock onto."""

import dataclasses

import numpy as np
import pytest
import skfem

from femshell.fem.mesh import (graded_ring_counts, graded_rotation_order, mesh_file_name,
                               mesh_quality, pole_vertex, polar_mesh, polar_triangulation,
                               recipe_for, ring_radii)
from femshell.fem.model import ShellModel
from femshell.fem.zipper import zipper_annulus
from femshell.io.scene import parse_scene
from femshell.reference.axisym import solve_cap
from femshell.run import mesh_recipe
from femshell.solve.path import indent, pressurize
from femshell.wrinkling.diagnostics import mesh_rotation, ring_spectrum

from conftest import TINY_CAP, TINY_TAU

TAU60 = dict(radius=6.0, m_max=24, delta_max=4.0, tau=60.0, level=-1, onset_band=True)
#: the default scene one level coarser, and a tau = 944 cap resolving m <= 64
FLAT = dict(radius=14.966629547095765, m_max=88, delta_max=5.0, tau=188.83, level=-1,
            punch_radius=0.0935, elements_per_wavelength=6.0, punch_layer=False, onset_band=True)
WIDE = dict(radius=6.0, m_max=64, delta_max=4.0, tau=944.0, level=-1, onset_band=True)
RECIPES = {"tau60": TAU60, "flat": FLAT, "wide": WIDE}


def graded(**kwargs):
    recipe = recipe_for(**kwargs, layout="graded")
    return recipe, polar_mesh(recipe)


def _polygon_area(radius, n):
    return 0.5 * n * radius ** 2 * np.sin(2 * np.pi / n)


@pytest.mark.parametrize("name", sorted(RECIPES))
def test_graded_mesh_is_a_conforming_cover_of_the_disk_polygon(name):
    recipe, mesh = graded(**RECIPES[name])
    p, t = polar_triangulation(recipe)
    x = p[:, t]
    signed = 0.5 * ((x[0, 1] - x[0, 0]) * (x[1, 2] - x[1, 0])
                    - (x[1, 1] - x[1, 0]) * (x[0, 2] - x[0, 0]))
    assert np.all(signed > 0)  # counterclockwise, none folded
    n_outer = graded_ring_counts(recipe, ring_radii(recipe))[-1]
    assert signed.sum() == pytest.approx(_polygon_area(recipe.radius, n_outer), rel=1e-12)
    # conforming: every facet has two triangles but those of the clamped edge, all at r = R
    boundary = mesh.boundary_facets()
    assert np.count_nonzero(mesh.f2t[1] < 0) == boundary.size == n_outer
    r = np.hypot(*mesh.p)
    assert np.allclose(r[mesh.facets[:, boundary]], recipe.radius, rtol=1e-14)
    assert isinstance(mesh, skfem.MeshTri)


@pytest.mark.parametrize("name", sorted(RECIPES))
def test_graded_mesh_keeps_pole_punch_ring_size_and_shape(name):
    kwargs = RECIPES[name]
    recipe, mesh = graded(**kwargs)
    polar = polar_mesh(dataclasses.replace(recipe, layout="polar"))
    assert pole_vertex(mesh) == 0
    r = np.hypot(*mesh.p)
    if recipe.punch_radius is not None:
        assert np.count_nonzero(np.abs(r - recipe.punch_radius) < 1e-14) >= 89
    assert np.array_equal(np.unique(np.round(r, 12)), np.unique(np.round(np.hypot(*polar.p), 12)))
    q, q0 = mesh_quality(mesh), mesh_quality(polar)
    # measured: 6496 / 6896, 17444 / 16944, 36113 / 33648 triangles (-6, +3, +7 %)
    assert abs(q["triangles"] / q0["triangles"] - 1) < 0.15
    # measured min angles 8.3, 4.0, 3.6 deg and aspect 7.0, 14.2, 15.9: the first rings carry
    # g > m_max vertices where the arc is short against the radial spacing; max angles
    # 97, 101, 102 deg (no obtuse slivers)
    assert q["min_angle"] > 3.0
    assert q["max_angle"] < 105.0
    assert q["max_aspect_ratio"] < 20.0


def test_graded_counts_are_multiples_of_a_prime_above_m_max():
    assert [graded_rotation_order(m) for m in (1, 16, 24, 28, 64, 88)] == [2, 17, 29, 29, 67, 89]
    recipe, _ = graded(**TAU60)
    counts = graded_ring_counts(recipe, ring_radii(recipe))
    assert np.all(counts % 29 == 0) and counts.min() == 29
    assert np.all(np.maximum(counts[1:], counts[:-1]) <= 2 * np.minimum(counts[1:], counts[:-1]))


def test_default_mesh_is_invariant_under_order_8_and_the_graded_under_none_below_m_max():
    default = polar_mesh(recipe_for(**WIDE))
    assert mesh_rotation(default)[0] == 8
    _, wide = graded(**WIDE)
    assert mesh_rotation(wide, max_order=64)[0] == 1  # none of the orders 2 .. 64
    assert mesh_rotation(wide, max_order=67)[0] == 67
    _, small = graded(**TAU60)
    assert mesh_rotation(small, max_order=28)[0] == 1
    assert mesh_rotation(small, max_order=29)[0] == 29


def test_zipper_joins_rings_of_coprime_counts():
    ni, no = 5, 7
    a = 2 * np.pi * (np.arange(ni) + 0.3) / ni
    b = 2 * np.pi * (np.arange(no) + 0.9) / no
    p = np.hstack([[np.cos(a), np.sin(a)], 1.5 * np.array([np.cos(b), np.sin(b)])])
    t = zipper_annulus(np.arange(ni), a, np.arange(ni, ni + no), b)
    assert t.shape == (3, ni + no)
    x = p[:, t]
    signed = 0.5 * ((x[0, 1] - x[0, 0]) * (x[1, 2] - x[1, 0])
                    - (x[1, 1] - x[1, 0]) * (x[0, 2] - x[0, 0]))
    assert np.all(signed > 0)
    assert signed.sum() == pytest.approx(_polygon_area(1.5, no) - _polygon_area(1.0, ni),
                                         rel=1e-13)
    edges = np.sort(np.hstack([t[[0, 1]], t[[1, 2]], t[[2, 0]]]), axis=0)
    _, uses = np.unique(edges, axis=1, return_counts=True)
    assert np.count_nonzero(uses == 1) == ni + no and np.all(uses <= 2)  # the two rings' edges


def test_ring_spectrum_reads_harmonics_exactly_on_both_layouts():
    for layout in ("polar", "graded"):
        mesh = polar_mesh(recipe_for(6.0, 24, delta_max=4.0, tau=60.0, level=-1,
                                     onset_band=True, layout=layout))
        r, theta = np.hypot(*mesh.p), np.arctan2(mesh.p[1], mesh.p[0])
        w = 3.0 + 2 * r * np.cos(5 * theta) + 0.5 * r * np.sin(12 * theta + 0.3)
        radii, counts, power = ring_spectrum(mesh.p, w, [0.5, 1.0, 2.0], 24)
        assert np.all(counts >= 48)
        assert np.allclose(power[:, 5], radii ** 2, rtol=1e-12)  # (2 r)^2 / 4
        assert np.allclose(power[:, 12], radii ** 2 / 16, rtol=1e-12)
        rest = np.delete(power, [5, 12], axis=1)
        assert np.nanmax(rest) < 1e-28


def test_imprint_of_the_mesh_on_the_axisymmetric_state():
    spectra = {}
    for layout in ("polar", "graded"):
        mesh = polar_mesh(recipe_for(TINY_CAP, 16, delta_max=1.0, tau=TINY_TAU, level=-2,
                                     layout=layout))
        model = ShellModel(mesh, TINY_TAU, 0.3)
        constraints = model.clamped_edge()
        x_p = pressurize(model, constraints, pressure_steps=1).state
        (_, x), = indent(model, constraints, x_p, [0.5])
        spectra[layout] = ring_spectrum(mesh.p, model.nodal_deflection(x), [0.5, 1.0, 2.0], 16)[2]
    # the polar mesh (order 8) imprints m = 16 (measured 7e-9, 4e-10, 1e-7 on the three rings);
    # the graded one (order 17) nothing up to m_max = 16: round-off (measured < 2e-32)
    polar, graded_power = spectra["polar"], spectra["graded"]
    assert np.all(np.nanargmax(polar[:, 1:], axis=1) + 1 == 16)
    assert np.all(polar[:, 16] > 1e-11)
    assert np.nanmax(graded_power[:, 1:]) < 1e-26


def test_graded_mesh_gives_the_pressurized_pole_deflection_of_the_polar_mesh():
    tau, nu, cap = 188.83099019266635, 0.3, 0.8 / 0.05345224838248488
    w_ref = solve_cap(tau, nu, cap, 0.0).W_pressurized_pole
    pole = {}
    for layout in ("polar", "graded"):
        mesh = polar_mesh(recipe_for(cap, 24, delta_max=2.0, tau=tau, level=-1, layout=layout))
        model = ShellModel(mesh, tau, nu)
        x = pressurize(model, model.clamped_edge(), rtol=1e-11).state
        pole[layout] = model.nodal_deflection(x)[0]
    # measured: 0.3704421 (polar) and 0.3704595 (graded): 1.7e-5 apart, both 1.5e-3 above the
    # 1D value (the discretization error of level -1, tests/test_cap_vs_1d.py)
    assert pole["graded"] == pytest.approx(pole["polar"], abs=5e-5)
    assert abs(pole["graded"] - w_ref) < 2.5e-3


def test_scene_layout_key_reaches_the_recipe_and_keeps_the_default_cache_name():
    raw = {"name": "t", "shell": {"tau": TINY_TAU, "cap_radius": TINY_CAP},
           "indenter": {"kind": "point", "depths": [0.5]}}
    assert mesh_recipe(parse_scene(raw)).layout == "polar"
    raw["mesh"] = {"layout": "graded"}
    assert mesh_recipe(parse_scene(raw)).layout == "graded"
    recipe = recipe_for(TINY_CAP, 16, delta_max=1.0, tau=TINY_TAU, level=-2)
    # the name the default recipe had before the layout field: cached meshes stay valid
    assert mesh_file_name(recipe) == "polar-R5-n32-hf0.4-3f1464d597c0.vtu"
    assert mesh_file_name(dataclasses.replace(recipe, layout="graded")).startswith("graded-R5-")
    with pytest.raises(ValueError, match="layout"):
        dataclasses.replace(recipe, layout="spiral")
