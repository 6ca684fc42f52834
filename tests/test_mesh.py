"""Polar disk meshes (femshell.fem.mesh): geometry, resolution, shape, caching."""

import dataclasses
import math

import numpy as np
import pytest
import skfem
from scipy.spatial import cKDTree

from femshell.fem import mesh as fm
from femshell.fem.mesh import (PolarMeshRecipe, load_or_build, mesh_file_name, mesh_quality,
                           polar_mesh, polar_triangulation, pole_vertex, punch_vertices,
                           recipe_for, ring_radii, ring_sectors, sectors_at)

#: A few hundred triangles: radius 2, 16 sectors from r = 1 on.
TINY = PolarMeshRecipe(radius=2.0, m_max=4, elements_per_wavelength=4, h_fine=0.2,
                       fine_radius=1.0, h_coarse=0.4, h_pole=0.05)
#: The paper's default cap at tau = 188 (L / l_p = 14.97), m_max = 100, deepest delta 5.
DEFAULT = recipe_for(14.97, 100, delta_max=5.0, tau=188.0, edge_layer=True)
#: The same with a flat punch of 5 mm / 5.35 cm and without the clamped-edge layer.
PUNCH = recipe_for(14.97, 24, delta_max=5.0, tau=188.0, punch_radius=0.0935, edge_layer=False)


@pytest.fixture(scope="module")
def meshes():
    return {name: polar_mesh(r) for name, r in
            (("tiny", TINY), ("default", DEFAULT), ("punch", PUNCH))}


def radii_of(mesh):
    return np.hypot(mesh.p[0], mesh.p[1])


def test_tiny_mesh_is_small():
    # fast-test meshes must stay tiny: 528 triangles measured for TINY
    m = polar_mesh(TINY)
    assert 200 <= m.t.shape[1] <= 1000


@pytest.mark.parametrize("name", ["tiny", "default", "punch"])
def test_vertices_inside_disk_and_boundary_on_circle(meshes, name):
    m = meshes[name]
    recipe = {"tiny": TINY, "default": DEFAULT, "punch": PUNCH}[name]
    r = radii_of(m)
    assert r.max() <= recipe.radius * (1 + 1e-14)
    boundary = np.unique(m.facets[:, m.boundary_facets()])
    np.testing.assert_allclose(r[boundary], recipe.radius, rtol=1e-14)
    # the boundary is exactly the outer ring: as many facets as the ring has vertices
    outer = np.nonzero(np.isclose(r, recipe.radius, rtol=1e-12))[0]
    np.testing.assert_array_equal(boundary, outer)
    assert m.boundary_facets().size == outer.size


@pytest.mark.parametrize("name", ["tiny", "default", "punch"])
def test_conforming_disk_topology(meshes, name):
    # Euler characteristic of a disk V - E + F = 1 and every interior facet shared by two
    # triangles: a hanging node or a gap would break one of the two.
    m = meshes[name]
    assert m.p.shape[1] - m.facets.shape[1] + m.t.shape[1] == 1
    interior = np.setdiff1d(np.arange(m.facets.shape[1]), m.boundary_facets())
    assert np.all(m.f2t[1, interior] >= 0)


@pytest.mark.parametrize("recipe", [TINY, DEFAULT, PUNCH])
def test_triangles_counterclockwise(recipe):
    p, t = polar_triangulation(recipe)
    x = p[:, t]
    signed = ((x[0, 1] - x[0, 0]) * (x[1, 2] - x[1, 0])
              - (x[1, 1] - x[1, 0]) * (x[0, 2] - x[0, 0]))
    assert signed.min() > 0
    # skfem's MeshTri keeps the same triangles (it only sorts each one's vertex indices)
    m = skfem.MeshTri(p, t)
    np.testing.assert_array_equal(m.t, np.sort(t, axis=0))


@pytest.mark.parametrize("name", ["tiny", "default", "punch"])
def test_pole_is_vertex_zero(meshes, name):
    m = meshes[name]
    assert pole_vertex(m) == 0
    assert m.p[0, 0] == 0.0 and m.p[1, 0] == 0.0


def test_pole_vertex_missing_raises():
    shifted = skfem.MeshTri(polar_mesh(TINY).p + 0.01, polar_mesh(TINY).t)
    with pytest.raises(ValueError, match="no vertex at the pole"):
        pole_vertex(shifted)


def test_no_duplicate_vertices(meshes):
    for m in meshes.values():
        assert not cKDTree(m.p.T).query_pairs(1e-9)


def test_sector_count_resolves_m_max(meshes):
    # n >= elements_per_wavelength * m_max = 8 * 100 = 800 -> 8 * 2**7 = 1024 on the ring at
    # fine_radius
    m = meshes["default"]
    assert DEFAULT.n_sectors == 1024
    assert sectors_at(m, DEFAULT.fine_radius) == 1024
    assert sectors_at(m, DEFAULT.fine_radius) / DEFAULT.m_max >= 8
    radii = ring_radii(DEFAULT)
    counts = ring_sectors(DEFAULT, radii)
    fine = np.isclose(radii[1:], DEFAULT.fine_radius, rtol=1e-14)
    assert fine.sum() == 1  # a ring lies exactly at fine_radius
    # sector count never falls inside the fine zone and only doubles, one step per ring
    inside = radii[1:] <= DEFAULT.fine_radius
    ratio = counts[1:] / counts[:-1]
    assert set(np.unique(ratio[inside[1:]])) <= {1.0, 2.0}
    assert set(np.unique(ratio)) <= {0.5, 1.0, 2.0}
    assert counts[0] == DEFAULT.first_sectors


def test_level_refines_every_spacing():
    coarse, fine = recipe_for(14.97, 24), recipe_for(14.97, 24, level=1)
    assert fine.n_sectors == 2 * coarse.n_sectors
    assert fine.h_fine == pytest.approx(coarse.h_fine / 2, rel=1e-14)
    assert fine.h_pole == pytest.approx(coarse.h_pole / 2, rel=1e-14)
    assert fine.edge_layer == coarse.edge_layer  # a physical width, resolved by more rings
    assert fine.edge_rings == 2 * coarse.edge_rings
    assert fine.growth - 1 == pytest.approx((coarse.growth - 1) / 2, rel=1e-14)
    # h(r) halves everywhere, so twice the rings (measured 204 / 102) and about four times
    # the triangles (measured 175856 / 44528 = 3.95)
    ratio = (ring_radii(fine).size - 1) / (ring_radii(coarse).size - 1)
    assert ratio == pytest.approx(2.0, rel=0.03)
    triangles = [polar_triangulation(r)[1].shape[1] for r in (coarse, fine)]
    assert triangles[1] / triangles[0] == pytest.approx(4.0, rel=0.05)


@pytest.mark.parametrize("m_max, min_angle", [(24, 10.0), (100, 10.0), (240, 5.0)])
def test_shape_without_edge_layer(m_max, min_angle):
    # measured 11.6, 11.6, 6.05 degrees; the flattest triangles are radially elongated
    # (radial spacing up to max_radial_aspect = 4 arc lengths; up to ~9 where m_max = 240
    # forces doublings before the aspect rule would allow them)
    q = mesh_quality(polar_mesh(recipe_for(14.97, m_max, edge_layer=False)))
    assert q["min_angle"] > min_angle
    assert q["max_angle"] < 95.0  # maximum-angle condition: measured 92.8 degrees


def test_shape_with_edge_layer(meshes):
    # The clamped-edge layer (width 2^½ / tau, 4 rings) is anisotropic by design: its flattest
    # triangle is the right triangle with legs h_edge (radial) and the arc 2 pi R / n.
    m = meshes["default"]
    radii = ring_radii(DEFAULT)
    counts = ring_sectors(DEFAULT, radii)
    h_edge = radii[-1] - radii[-2]
    arc = 2 * np.pi * DEFAULT.radius / counts[-1]
    expected = math.degrees(math.atan(h_edge / arc))
    q = mesh_quality(m)
    assert q["min_angle"] == pytest.approx(expected, rel=0.05)
    assert h_edge == pytest.approx(DEFAULT.edge_layer / DEFAULT.edge_rings, rel=0.15)
    assert q["max_angle"] < 95.0


def test_radial_grading_is_geometric():
    # neighbouring radial spacings differ at most by growth = 1.2 (plus the rounding of ring
    # counts between fixed radii: measured 1.26 with a punch)
    for recipe in (DEFAULT, PUNCH, recipe_for(4.73, 240, tau=1888.0, punch_radius=0.0935)):
        h = np.diff(ring_radii(recipe))
        q = h[1:] / h[:-1]
        assert q.max() < 1.3 and 1 / q.min() < 1.3
        assert h.max() <= 1.1 * recipe.h_coarse


def test_punch_ring_exact(meshes):
    m = meshes["punch"]
    r = radii_of(m)
    on_rim = np.abs(r - PUNCH.punch_radius) <= 1e-14 * PUNCH.punch_radius
    n_rim = int(on_rim.sum())
    assert n_rim >= 8
    inside = punch_vertices(m, PUNCH.punch_radius)
    np.testing.assert_array_equal(inside, np.nonzero(r <= PUNCH.punch_radius * (1 + 1e-9))[0])
    assert 0 in inside and np.all(np.isin(np.nonzero(on_rim)[0], inside))
    # the punch is covered by whole elements: those with all vertices in it fill the polygon
    covered = np.all(np.isin(m.t, inside), axis=0)
    x = m.p[:, m.t[:, covered]]
    area = 0.5 * np.abs((x[0, 1] - x[0, 0]) * (x[1, 2] - x[1, 0])
                        - (x[1, 1] - x[1, 0]) * (x[0, 2] - x[0, 0])).sum()
    polygon = 0.5 * n_rim * PUNCH.punch_radius ** 2 * np.sin(2 * np.pi / n_rim)
    assert area == pytest.approx(polygon, rel=1e-12)


def test_punch_vertices_rejects_bad_radius(meshes):
    with pytest.raises(ValueError, match="punch_radius"):
        punch_vertices(meshes["tiny"], -1.0)


def test_area_is_polygon_area_and_converges():
    # area = n/2 R² sin(2 pi / n) exactly; the deficit to pi R² is (2 pi / n)² / 6 to leading
    # order, so doubling the sectors divides it by 4
    deficits = []
    for m_max in (4, 8, 16):
        recipe = PolarMeshRecipe(radius=2.0, m_max=m_max, elements_per_wavelength=4,
                                 h_fine=0.2, fine_radius=2.0, h_coarse=0.4, h_pole=0.05,
                                 max_tangential_aspect=64)
        m = polar_mesh(recipe)
        n = sectors_at(m, recipe.radius)
        area = mesh_quality(m)["area"]
        assert area == pytest.approx(0.5 * n * 4.0 * np.sin(2 * np.pi / n), rel=1e-13)
        deficits.append(1 - area / (np.pi * 4.0))
        assert deficits[-1] == pytest.approx((2 * np.pi / n) ** 2 / 6, rel=0.01)
    np.testing.assert_allclose(np.array(deficits[:-1]) / deficits[1:], 4.0, rtol=0.02)


def test_morley_basis_builds(meshes):
    m = meshes["tiny"]
    basis = skfem.Basis(m, skfem.ElementTriMorley())
    assert basis.N == m.p.shape[1] + m.facets.shape[1]  # one dof a vertex, one a facet
    one = skfem.Functional(lambda w: 1.0 + 0.0 * w.x[0]).assemble(basis)
    assert one == pytest.approx(mesh_quality(m)["area"], rel=1e-12)


def test_meshio_round_trip_is_exact(tmp_path, monkeypatch):
    first = load_or_build(TINY, cache_dir=tmp_path)
    path = tmp_path / mesh_file_name(TINY)
    assert path.exists() and path.suffix == ".vtu"
    built = polar_mesh(TINY)
    np.testing.assert_array_equal(first.p, built.p)
    np.testing.assert_array_equal(first.t, built.t)
    np.testing.assert_array_equal(first.boundary_facets(), built.boundary_facets())
    # the second call reads the file instead of building
    monkeypatch.setattr(fm, "polar_mesh", lambda recipe: pytest.fail("rebuilt a cached mesh"))
    second = load_or_build(TINY, cache_dir=tmp_path)
    np.testing.assert_array_equal(second.p, built.p)
    np.testing.assert_array_equal(second.t, built.t)
    assert [f.name for f in tmp_path.iterdir()] == [path.name]  # no temporary left behind


def test_damaged_cache_file_is_rebuilt(tmp_path):
    path = tmp_path / mesh_file_name(TINY)
    path.write_text("not a mesh")
    m = load_or_build(TINY, cache_dir=tmp_path)
    assert m.t.shape[1] == polar_mesh(TINY).t.shape[1]


def test_cache_dir_default_and_environment(tmp_path, monkeypatch):
    monkeypatch.delenv("FEMSHELL_MESH_CACHE", raising=False)
    monkeypatch.chdir(tmp_path)
    load_or_build(TINY)
    assert (tmp_path / "meshes" / "cache" / mesh_file_name(TINY)).exists()
    monkeypatch.setenv("FEMSHELL_MESH_CACHE", str(tmp_path / "elsewhere"))
    load_or_build(TINY)
    assert (tmp_path / "elsewhere" / mesh_file_name(TINY)).exists()


def test_file_name_is_deterministic_and_readable():
    name = mesh_file_name(DEFAULT)
    assert name == mesh_file_name(recipe_for(14.97, 100, delta_max=5.0, tau=188.0, edge_layer=True))
    assert name.startswith("polar-R14.97-n1024-")
    assert mesh_file_name(PUNCH) != name and "punch0.0935" in mesh_file_name(PUNCH)
    # numpy scalars hash like Python numbers
    assert mesh_file_name(PolarMeshRecipe(radius=np.float64(2.0), m_max=np.int64(4),
                                          elements_per_wavelength=4, h_fine=0.2,
                                          fine_radius=1.0, h_coarse=0.4,
                                          h_pole=0.05)) == mesh_file_name(TINY)


@pytest.mark.parametrize("name, value", [
    ("radius", 0.0), ("radius", float("nan")), ("m_max", 0), ("m_max", 2.5),
    ("elements_per_wavelength", 0.5), ("first_sectors", 7), ("first_sectors", 2),
    ("h_fine", -0.1), ("h_fine", 3.0), ("fine_radius", 0.0), ("h_coarse", 0.01),
    ("growth", 1.0), ("growth", 3.0), ("h_pole", 0.0), ("edge_layer", -0.1),
    ("edge_layer", 1.5), ("edge_rings", 0), ("punch_radius", 0.0), ("punch_radius", 1.5),
    ("punch_rings", 0), ("max_radial_aspect", 0.5), ("max_tangential_aspect", 100.0),
    ("coarsen_outside", "yes"),
])
def test_bad_recipe_values_raise(name, value):
    fields = dict(radius=2.0, h_fine=0.2, fine_radius=1.0, h_coarse=0.4)
    fields[name] = value
    with pytest.raises(ValueError, match=name):
        PolarMeshRecipe(**fields)


def test_too_many_sectors_raise():
    with pytest.raises(ValueError, match="m_max"):
        PolarMeshRecipe(radius=2.0, m_max=20000, elements_per_wavelength=8)


def test_too_few_rings_for_doublings_raise():
    recipe = PolarMeshRecipe(radius=2.0, m_max=64, h_fine=0.5, fine_radius=1.0,
                             h_coarse=0.5, h_pole=0.5)
    with pytest.raises(ValueError, match="fine_radius"):
        polar_mesh(recipe)


@pytest.mark.parametrize("kwargs, name", [
    ({"level": 1.5}, "level"), ({"tau": -1.0}, "tau"), ({"delta_max": 0.0}, "delta_max"),
])
def test_recipe_for_bad_values_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        recipe_for(14.97, 24, **kwargs)


def test_recipe_for_physics():
    # fine zone: 1.25 x the far-from-threshold wrinkled-zone edge 1.19013 delta^½
    assert DEFAULT.fine_radius == pytest.approx(1.25 * 1.19013 * math.sqrt(5.0), rel=1e-12)
    # clamped-edge bending layer ~ 1 / (tau sqrt(1/2)) = 0.00752 at tau = 188
    assert DEFAULT.edge_layer == pytest.approx(0.00752, rel=1e-3)
    assert recipe_for(4.73, 24, delta_max=60.0).fine_radius == 4.73  # capped at the radius
    with pytest.raises(ValueError, match="recipe"):
        polar_mesh({"radius": 2.0})


@pytest.mark.parametrize("edge_layer", [0.0, 0.02])
def test_morley_clamped_plate_converges(edge_layer):
    # Δ²w = 1 on the unit disk, w = ∂w/∂n = 0 on the edge: w(0) = R⁴ / 64 (clamped circular
    # plate under uniform load, Timoshenko & Woinowsky-Krieger §62).  Halving every spacing
    # (level 0 -> 1) divides the pole error by ~4 (measured 4.02 without, 3.92 with the
    # anisotropic edge layer, whose flattest triangles have 1.5 degree angles).
    from skfem.helpers import dd, ddot

    bilaplace = skfem.BilinearForm(lambda u, v, w: ddot(dd(u), dd(v)))
    load = skfem.LinearForm(lambda v, w: v)
    errors = []
    for level in (0, 1):
        s = 2.0 ** -level
        recipe = PolarMeshRecipe(radius=1.0, m_max=4, elements_per_wavelength=4 / s,
                                 h_fine=0.1 * s, fine_radius=1.0, h_coarse=0.2 * s,
                                 h_pole=0.02 * s, growth=1 + 0.2 * s, edge_layer=edge_layer,
                                 edge_rings=round(4 / s))
        m = polar_mesh(recipe)
        basis = skfem.Basis(m, skfem.ElementTriMorley())
        w = skfem.solve(*skfem.condense(skfem.asm(bilaplace, basis), skfem.asm(load, basis),
                                        D=basis.get_dofs().all()))
        errors.append(abs(w[basis.nodal_dofs[0, pole_vertex(m)]] * 64 - 1))
    assert errors[1] < 0.01
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)


def test_onset_band_spacing_and_ring():
    # the near-threshold band rho <= 1.5: spacing min(0.4 tau^-1/2, 0.15 tau^-1/3) (0.0261 at
    # tau = 188.83), a ring at its edge, growth by at most `growth` beyond it; off by default
    plain = recipe_for(14.97, 88, delta_max=5.0, tau=188.83, punch_radius=0.0935)
    banded = recipe_for(14.97, 88, delta_max=5.0, tau=188.83, punch_radius=0.0935,
                        onset_band=True)
    assert plain.h_band is None and plain.max_radial_aspect == 4.0
    assert banded.h_band == pytest.approx(min(0.4 / 188.83**0.5, 0.15 / 188.83 ** (1 / 3)))
    assert banded.max_radial_aspect == 2.0
    radii = ring_radii(banded)
    assert np.any(np.isclose(radii, 1.5, rtol=0, atol=1e-12))
    h = np.diff(radii)
    mid = 0.5 * (radii[1:] + radii[:-1])
    assert h[(mid > 0.3) & (mid < 1.5)].max() <= 1.1 * banded.h_band
    assert np.all(h[1:] / h[:-1] <= banded.growth * 1.1)
    # level scales the band like every spacing; a band coarser than h_fine is no band
    assert recipe_for(14.97, 88, tau=188.83, level=1, onset_band=True).h_band == \
        pytest.approx(banded.h_band / 2)
    assert recipe_for(14.97, 24, tau=2.0, onset_band=True).h_band is None
    with pytest.raises(ValueError, match="h_band"):
        dataclasses.replace(banded, h_band=2 * banded.h_fine)
