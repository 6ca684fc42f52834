"""ElementTriArgyrisAffine: the same element as skfem's ElementTriArgyris, built fast.

Three kinds of checks:

- against skfem's ElementTriArgyris on coarse meshes (basis, matrices, facet basis, probes),
  where skfem's own round-off is small: its per-element Vandermonde matrix in global
  monomials loses accuracy roughly like h^-5 (measured: rel 8e-11 on the 64-triangle disk,
  2e-6 on a 512-triangle unit square);
- self-contained on finer meshes: the basis is dual to the dofs (L_i(phi_j) = delta_ij)
  and reproduces quintics exactly, both to round-off;
- clamped plates converge: on a disk at the rate the polygonal boundary allows (2), on a
  square at the element's full order (L2 h^6, H2 h^4).
"""
import numpy as np
import pytest
from skfem import (Basis, BilinearForm, ElementTriArgyris, FacetBasis, Functional,
                   LinearForm, MeshTri, MeshTri2, condense, solve)
from skfem.helpers import dd, ddot, dot, grad

from femshell.fem.argyris import ElementTriArgyrisAffine


def perturbed_square(nrefs, seed=0, center=False):
    """Symmetric unit-square mesh, interior vertices moved randomly by up to 0.2 h."""
    mesh = MeshTri.init_sqsymmetric().refined(nrefs)
    h = 2.0 ** -(nrefs + 1)
    rng = np.random.default_rng(seed)
    p = mesh.p.copy()
    interior = np.setdiff1d(np.arange(mesh.nvertices), mesh.boundary_nodes())
    p[:, interior] += 0.2 * h * rng.uniform(-1, 1, (2, len(interior)))
    if center:
        p = 2 * p - 1  # [-1, 1]^2: better conditioned for skfem's global monomials
    return MeshTri(p, mesh.t)


COARSE = {
    'circle1': lambda: MeshTri.init_circle(1),
    'circle2': lambda: MeshTri.init_circle(2),
    'square1': lambda: perturbed_square(1, center=True),
}


def rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@BilinearForm
def bending(u, v, w):
    return ddot(dd(u), dd(v))


@BilinearForm
def mass(u, v, w):
    return u * v


@BilinearForm
def normal_slopes(u, v, w):
    return dot(grad(u), w.n) * dot(grad(v), w.n)


def test_declared_as_skfem():
    new, old = ElementTriArgyrisAffine(), ElementTriArgyris()
    for name in ('nodal_dofs', 'facet_dofs', 'interior_dofs', 'maxdeg', 'dofnames'):
        assert getattr(new, name) == getattr(old, name), name
    np.testing.assert_array_equal(new.doflocs, old.doflocs)
    mesh = MeshTri.init_circle(2)
    np.testing.assert_array_equal(Basis(mesh, new).element_dofs,
                                  Basis(mesh, old).element_dofs)


@pytest.mark.parametrize('name', sorted(COARSE))
def test_basis_equals_skfem(name):
    mesh = COARSE[name]()
    new = Basis(mesh, ElementTriArgyrisAffine())
    old = Basis(mesh, ElementTriArgyris())
    worst = 0.0
    for i in range(21):
        a, b = new.basis[i][0], old.basis[i][0]
        assert a.shape == b.shape and a.hess.shape == b.hess.shape
        worst = max(worst, rel(np.asarray(a), np.asarray(b)), rel(a.grad, b.grad), rel(a.hess, b.hess))
    # skfem's own round-off on circle2 is 8e-11 (ours: see test_basis_is_dual_to_dofs)
    assert worst < (3e-10 if name == 'circle2' else 1e-10)


@pytest.mark.parametrize('name', sorted(COARSE))
def test_matrices_equal_skfem(name):
    mesh = COARSE[name]()
    new = Basis(mesh, ElementTriArgyrisAffine())
    old = Basis(mesh, ElementTriArgyris())
    for form in (bending, mass):
        assert rel(form.assemble(new).toarray(), form.assemble(old).toarray()) < 1e-10


def test_facet_basis_equals_skfem():
    mesh = MeshTri.init_circle(2)
    new = FacetBasis(mesh, ElementTriArgyrisAffine())
    old = FacetBasis(mesh, ElementTriArgyris())
    for form in (normal_slopes, mass):
        assert rel(form.assemble(new).toarray(), form.assemble(old).toarray()) < 1e-10


def test_interpolate_and_probes_equal_skfem():
    mesh = MeshTri.init_circle(2)
    new = Basis(mesh, ElementTriArgyrisAffine())
    old = Basis(mesh, ElementTriArgyris())
    rng = np.random.default_rng(1)
    x = rng.standard_normal(new.N)
    a, b = new.interpolate(x), old.interpolate(x)
    assert rel(np.asarray(a), np.asarray(b)) < 1e-10 and rel(a.hess, b.hess) < 1e-10
    points = 0.6 * rng.uniform(-1, 1, (2, 40))
    assert rel(new.probes(points) @ x, old.probes(points) @ x) < 1e-10
    assert rel(new.refinterp(x, nrefs=2)[1], old.refinterp(x, nrefs=2)[1]) < 1e-10


def test_element_subset_equals_full_basis():
    mesh = perturbed_square(2, seed=4)
    elements = np.arange(0, mesh.nelements, 3)
    full = Basis(mesh, ElementTriArgyrisAffine())
    part = Basis(mesh, ElementTriArgyrisAffine(), elements=elements)
    for i in range(21):
        a, b = part.basis[i][0], full.basis[i][0]
        assert rel(a.hess, b.hess[:, :, elements]) < 1e-14
        assert rel(np.asarray(a), np.asarray(b)[elements]) < 1e-14


def facet_normals(mesh):
    """skfem's Argyris edge normals, per facet: rot(p_a - p_b), a < b, outward on the boundary."""
    d = mesh.p[:, mesh.facets[0]] - mesh.p[:, mesh.facets[1]]
    n = np.array([d[1], -d[0]]) / np.linalg.norm(d, axis=0)
    boundary = mesh.boundary_facets()
    # outward: away from the vertex opposite to the facet
    t = mesh.f2t[0, boundary]
    opposite = mesh.t[:, t].sum(axis=0) - mesh.facets[:, boundary].sum(axis=0)
    midpoint = 0.5 * (mesh.p[:, mesh.facets[0, boundary]] + mesh.p[:, mesh.facets[1, boundary]])
    sign = np.sign(np.sum(n[:, boundary] * (midpoint - mesh.p[:, opposite]), axis=0))
    n[:, boundary] *= sign
    return n


@pytest.mark.parametrize('mesh', [perturbed_square(3), MeshTri.init_circle(4)],
                         ids=['square512', 'circle1024'])
def test_basis_is_dual_to_dofs(mesh):
    """L_i(phi_j) = delta_ij on every element, derivative dofs scaled by h^k."""
    element = ElementTriArgyrisAffine()
    basis = Basis(mesh, element, intorder=1)
    X = np.array([[0., 1., 0., .5, .5, 0.],
                  [0., 0., 1., 0., .5, .5]])  # vertices, then edge midpoints (skfem facet order)
    n = facet_normals(mesh)[:, mesh.t2f]  # (2, 3, Nel)
    L = np.empty((mesh.nelements, 21, 21))
    for j in range(21):
        f = element.gbasis(basis.mapping, X, j)[0]
        for v in range(3):
            L[:, 6 * v:6 * v + 6, j] = np.array([np.asarray(f)[:, v], f.grad[0, :, v], f.grad[1, :, v],
                                                 f.hess[0, 0, :, v], f.hess[0, 1, :, v],
                                                 f.hess[1, 1, :, v]]).T
        L[:, 18:, j] = np.einsum('ike,iek->ek', n, f.grad[:, :, 3:])
    h = np.sqrt(np.abs(basis.mapping.detDF(X)[:, :1]))[:, :, None]  # (Nel, 1, 1)
    order = np.array([0, 1, 1, 2, 2, 2] * 3 + [1, 1, 1])
    scaled = L * h ** (order[:, None] - order[None, :])
    assert np.abs(scaled - np.eye(21)).max() < 1e-11


def test_reproduces_quintics():
    """The interpolant of a random quintic is the quintic: values, gradients, Hessians."""
    mesh = perturbed_square(2, seed=3)
    rng = np.random.default_rng(2)
    c = rng.standard_normal((6, 6)) * (np.add.outer(np.arange(6), np.arange(6)) <= 5)

    def u(x, y, dx=0, dy=0):
        P = np.polynomial.polynomial
        cc = P.polyder(P.polyder(c, dx, axis=0), dy, axis=1)
        return P.polyval2d(x, y, cc)

    basis = Basis(mesh, ElementTriArgyrisAffine())
    coefficients = np.zeros(basis.N)
    x, y = mesh.p
    derivatives = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]  # u, u_x, u_y, u_xx, u_xy, u_yy
    for k, (dx, dy) in enumerate(derivatives):
        coefficients[basis.nodal_dofs[k]] = u(x, y, dx, dy)
    xm, ym = 0.5 * (mesh.p[:, mesh.facets[0]] + mesh.p[:, mesh.facets[1]])
    n = facet_normals(mesh)
    coefficients[basis.facet_dofs[0]] = n[0] * u(xm, ym, 1, 0) + n[1] * u(xm, ym, 0, 1)

    field = basis.interpolate(coefficients)
    X, Y = np.asarray(basis.global_coordinates())
    assert rel(np.asarray(field), u(X, Y)) < 1e-12
    assert rel(field.grad, np.array([u(X, Y, 1, 0), u(X, Y, 0, 1)])) < 1e-12
    exact_hess = np.array([[u(X, Y, 2, 0), u(X, Y, 1, 1)], [u(X, Y, 1, 1), u(X, Y, 0, 2)]])
    assert rel(field.hess, exact_hess) < 1e-11
    points = rng.uniform(0.05, 0.95, (2, 30))
    assert rel(basis.probes(points) @ coefficients, u(*points)) < 1e-12


def clamped_disk_error(nrefs, tau=2.0):
    r"""L2 error of tau^-2 Δ²W = 1 on the unit disk, clamped; W = tau² (1 - r²)² / 64."""
    mesh = MeshTri.init_circle(nrefs)
    basis = Basis(mesh, ElementTriArgyrisAffine())

    @BilinearForm
    def plate(u, v, w):
        return tau ** -2 * ddot(dd(u), dd(v))

    @LinearForm
    def pressure(v, w):
        return v

    @Functional
    def squared_error(w):
        r2 = w.x[0] ** 2 + w.x[1] ** 2
        return (w['W'] - tau ** 2 * (1 - r2) ** 2 / 64) ** 2

    clamp = basis.get_dofs().all(['u', 'u_x', 'u_y', 'u_n'])
    W = solve(*condense(plate.assemble(basis), pressure.assemble(basis), D=clamp))
    return mesh.param(), np.sqrt(squared_error.assemble(basis, W=basis.interpolate(W)))


def test_clamped_disk_converges():
    # measured: L2 errors 9.5e-4, 3.5e-4, 1.1e-4 on 64, 256, 1024 triangles, rates 1.5, 1.8:
    # the O(h^2) gap between the polygon and the disk, not the element, limits the rate
    h, error = np.array([clamped_disk_error(n) for n in (2, 3, 4)]).T
    rates = np.diff(np.log(error)) / np.diff(np.log(h))
    assert error[-1] < 1.3e-4
    assert 1.6 < rates[-1] < 2.3


@pytest.mark.slow
def test_clamped_disk_converges_fine():
    # measured: L2 errors 3.5e-4 .. 7.4e-6 on 256 .. 16384 triangles, rates 1.80, 1.92, 1.96
    h, error = np.array([clamped_disk_error(n) for n in (3, 4, 5, 6)]).T
    rates = np.diff(np.log(error)) / np.diff(np.log(h))
    assert 1.8 < rates[-1] < 2.2 and 1.7 < rates[-2] < 2.2


def clamped_square_errors(nrefs):
    r"""L2 and H2-seminorm errors of Δ²W = f on the unit square, W = sin²(πx) sin²(πy).

    Clamped conformingly: besides W, ∇W at boundary vertices and the boundary normal
    derivatives, the tangential second derivative and u_xy vanish at boundary vertices
    (both follow from W = ∂_n W = 0 along a straight edge), so the discrete space lies in
    H²_0 and Argyris reaches its full order (L2: h^6, H2: h^4).
    """
    pi = np.pi
    f = lambda x: np.sin(pi * x) ** 2  # noqa: E731
    f1 = lambda x: pi * np.sin(2 * pi * x)  # noqa: E731
    f2 = lambda x: 2 * pi ** 2 * np.cos(2 * pi * x)  # noqa: E731
    f4 = lambda x: -8 * pi ** 4 * np.cos(2 * pi * x)  # noqa: E731

    @LinearForm
    def load(v, w):
        x, y = w.x
        return (f4(x) * f(y) + 2 * f2(x) * f2(y) + f(x) * f4(y)) * v

    @Functional
    def l2(w):
        return (w['W'] - f(w.x[0]) * f(w.x[1])) ** 2

    @Functional
    def h2(w):
        x, y = w.x
        H = w['W'].hess
        return ((H[0, 0] - f2(x) * f(y)) ** 2 + 2 * (H[0, 1] - f1(x) * f1(y)) ** 2
                + (H[1, 1] - f(x) * f2(y)) ** 2)

    mesh = MeshTri.init_sqsymmetric().refined(nrefs)
    basis = Basis(mesh, ElementTriArgyrisAffine())
    x, y = mesh.p
    nodes = mesh.boundary_nodes()
    horizontal = nodes[np.isclose(y[nodes], 0) | np.isclose(y[nodes], 1)]
    vertical = nodes[np.isclose(x[nodes], 0) | np.isclose(x[nodes], 1)]
    clamp = np.unique(np.concatenate([
        basis.get_dofs().all(['u', 'u_x', 'u_y', 'u_n']),
        basis.nodal_dofs[3, horizontal], basis.nodal_dofs[5, vertical],
        basis.nodal_dofs[4, nodes]]))
    W = solve(*condense(bending.assemble(basis), load.assemble(basis), D=clamp))
    field = basis.interpolate(W)
    return mesh.param(), np.sqrt(l2.assemble(basis, W=field)), np.sqrt(h2.assemble(basis, W=field))


def test_clamped_square_full_order():
    # measured: L2 2.3e-4, 3.3e-6, 3.6e-8 and H2 0.21, 1.4e-2, 7.8e-4 on 32, 128, 512
    # triangles: rates 6.1, 6.5 and 3.9, 4.1
    h, l2, h2 = np.array([clamped_square_errors(n) for n in (1, 2, 3)]).T
    assert l2[-1] < 5e-8 and h2[-1] < 1e-3
    assert 5.5 < np.diff(np.log(l2))[-1] / np.diff(np.log(h))[-1] < 7.0
    assert 3.6 < np.diff(np.log(h2))[-1] / np.diff(np.log(h))[-1] < 4.6


def test_needs_affine_mapping():
    mesh = MeshTri2.init_circle(1)
    with pytest.raises(NotImplementedError):
        Basis(mesh, ElementTriArgyrisAffine())
