"""Meshes for a mesh study (femshell.fem.mesh): ``jitter`` turns ring vertices at random along
their rings, ``first_sectors`` sets the polar rotation order; the scene keys that reach them.

A pattern is physics only if it survives a change of mesh: these keys give meshes of the same
size with another rotation order (11, 13 with first_sectors 22, 26) or none at all (jitter).
"""

import numpy as np
import pytest

from femshell.fem.mesh import (PolarMeshRecipe, mesh_file_name, mesh_quality, polar_mesh,
                               polar_triangulation, recipe_for, ring_jitter)
from femshell.io.scene import SceneError, parse_scene
from femshell.run import mesh_recipe
from femshell.wrinkling import mesh_rotation

#: The README's small cap (tau = 20, radius 5, level -2: 592 triangles)
SMALL = dict(radius=5.0, m_max=16, delta_max=1.0, tau=20.0, level=-2)
#: A flat-punch cap with a few thousand triangles, for the rotation orders
PUNCHED = dict(radius=5.0, m_max=24, delta_max=3.6, tau=60.0, punch_radius=0.3, level=-1,
               elements_per_wavelength=6.0, onset_band=True)


def _signed_areas(p, t):
    a, b, c = p[:, t[0]], p[:, t[1]], p[:, t[2]]
    return 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def test_no_jitter_is_bit_for_bit_the_mesh_and_the_cache_name_of_before():
    # the cache name of this recipe is the one before the keys existed
    # (tests/test_mesh_graded.py pins it too); the vertices are identical
    plain, zero = recipe_for(**SMALL), recipe_for(**SMALL, jitter=0.0, seed=5)
    assert mesh_file_name(zero) == mesh_file_name(plain) == \
        "polar-R5-n32-hf0.4-3f1464d597c0.vtu"
    assert np.array_equal(polar_triangulation(zero)[0], polar_triangulation(plain)[0])


@pytest.mark.parametrize("layout", ["polar", "graded"])
def test_jitter_keeps_radii_and_triangles_and_breaks_the_rotation(layout):
    plain = recipe_for(**PUNCHED, layout=layout)
    jittered = recipe_for(**PUNCHED, layout=layout, jitter=0.3, seed=2)
    (p0, t0), (p1, t1) = polar_triangulation(plain), polar_triangulation(jittered)
    # the polar layout keeps its triangles; the graded zipper picks the shortest new edges
    # among the turned vertices, so only the count is kept there
    assert np.array_equal(t0, t1) if layout == "polar" else t0.shape == t1.shape
    assert np.max(np.abs(np.hypot(*p0) - np.hypot(*p1))) < 1e-12
    assert np.all(_signed_areas(p1, t1) > 0)              # counterclockwise, none inverted
    assert mesh_rotation(polar_mesh(jittered))[0] == 1
    assert mesh_file_name(jittered) != mesh_file_name(plain)


def test_each_vertex_turns_within_its_share_of_a_sector():
    recipe = recipe_for(**PUNCHED, jitter=0.4, seed=3)
    turns = ring_jitter(recipe, 1000)
    assert np.all(np.abs(turns) <= 0.2) and turns.std() > 0.1   # uniform in [-0.2, 0.2]
    assert np.array_equal(turns, ring_jitter(recipe, 1000))       # seeded: reproducible
    other = recipe_for(**PUNCHED, jitter=0.4, seed=4)
    assert not np.array_equal(turns, ring_jitter(other, 1000))


def test_jitter_costs_mesh_quality_but_keeps_it_bounded():
    # measured on this cap (8112 triangles): min angle 16.1 deg plain, 13.6 deg at jitter
    # 0.2; max aspect ratio 3.8 and 4.4.  Bounds with margin
    plain = mesh_quality(polar_mesh(recipe_for(**PUNCHED)))
    jittered = mesh_quality(polar_mesh(recipe_for(**PUNCHED, jitter=0.2, seed=1)))
    assert jittered["min_angle"] < plain["min_angle"]
    assert jittered["min_angle"] > 5.0 and jittered["max_aspect_ratio"] < 12.0


@pytest.mark.parametrize("sectors, order", [(8, 8), (22, 11), (26, 13)])
def test_first_sectors_sets_the_rotation_order(sectors, order):
    # alternating diagonals: one rotation by a sector maps the diagonals onto the other kind,
    # so the order is first_sectors / 2 except where 8 sectors double to a power of two
    mesh = polar_mesh(recipe_for(**PUNCHED, first_sectors=sectors))
    assert mesh_rotation(mesh)[0] == order


@pytest.mark.parametrize("field, value, words", [
    ("jitter", -0.1, "jitter=-0.1 must be a number in [0, 0.4]"),
    ("jitter", 0.5, "jitter=0.5 must be a number in [0, 0.4]"),
    ("seed", -1, "seed=-1 must lie in"),
])
def test_bad_jitter_values_raise(field, value, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        PolarMeshRecipe(radius=2.0, **{field: value})


def _scene(**mesh):
    return parse_scene({"shell": {"tau": 60.0, "nu": 0.3, "cap_radius": 5.0},
                        "indenter": {"kind": "flat", "radius": 0.3, "depths": [3.6]},
                        "mesh": dict(level=-1, **mesh)})


def test_scene_keys_reach_the_recipe():
    recipe = mesh_recipe(_scene(first_sectors=22, jitter=0.25, seed=7))
    assert (recipe.first_sectors, recipe.jitter, recipe.seed) == (22, 0.25, 7)
    default = mesh_recipe(_scene())
    assert (default.first_sectors, default.jitter, default.seed) == (8, 0.0, 0)


@pytest.mark.parametrize("mesh, words", [
    ({"first_sectors": 21}, "first_sectors = 21 must be even"),
    ({"first_sectors": 2}, "first_sectors"),
    ({"jitter": 0.6}, "jitter"),
    ({"seed": -3}, "seed"),
])
def test_bad_scene_keys_name_the_key(mesh, words):
    with pytest.raises(SceneError, match=words):
        _scene(**mesh)
