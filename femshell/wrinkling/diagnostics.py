"""Diagnostics of a field on the polar mesh: azimuthal spectra, wave numbers, the mesh's
rotation and the asymmetry of a state.

Rule: a wave number is the dominant azimuthal Fourier component of the deflection on rings,
amplitude-weighted; the asymmetry is measured against the mesh's own rotation.  Why: the discrete
"axisymmetric" states are invariant only under the mesh's rotation, not under every rotation.
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

#: Default rings (l_p) on which wave numbers are read: the near-threshold wrinkles live in the
#: hoop-compressive band ``0.5 < ρ < 1.5`` (default cap, ``δ ≈ 3``); wider, since the spectrum
#: is weighted by the field's amplitude on each ring.
DEFAULT_RADII = np.linspace(0.2, 3.0, 57)


def azimuthal_power(points, values, radii=None, n_theta=1024):
    r"""Azimuthal Fourier power of a nodal field, summed over rings (amplitude-weighted).

    Unlike :func:`femshell.solve.stability.azimuthal_spectrum` the rings are *not* normalized,
    so rings where the field is negligible (outside the wrinkled band) do not add their round-off.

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
    from femshell.post.wrinkle_count import nearest_node_sampler, sample_rings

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

    A :func:`femshell.fem.mesh.polar_mesh` is invariant under rotation by one first-ring sector
    (``n = first_sectors``, 8 by default); its discrete "axisymmetric" states are invariant
    under that rotation only: they carry discretization harmonics ``m = 0 mod n`` (e.g.
    ``m = 32`` from the alternating diagonals of a 64-sector ring).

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
    model : femshell.fem.model.ShellModel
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




def ring_spectrum(points, values, radii, m_max):
    r"""Azimuthal power per wave number of a vertex field on the mesh's own rings.

    Each requested radius is moved to the nearest ring of vertices (all at one radius, equally
    spaced in angle, as in every :func:`femshell.fem.mesh.polar_mesh` layout), and the field is
    sampled at exactly those vertices (nearest node at the ring's own angles), so the discrete
    Fourier transform is exact: ``c_m = (1/n) Σ_j (v_j - v̄) e^{-i m θ_j}``.  Why: between rings,
    or on a grid finer than the ring's, nearest-node sampling aliases the ring's own vertex
    pattern into low ``m``, the imprint this function is meant to measure.

    Parameters
    ----------
    points : ndarray, shape (2, n)
        Vertex coordinates (l_p).
    values : ndarray, shape (n,)
        Vertex values (e.g. the deflection ``W`` of an axisymmetric state).
    radii : array_like, shape (n_rings,)
        Radii (l_p) near which to read; each goes to the nearest ring of vertices.
    m_max : int
        Largest wave number returned.

    Returns
    -------
    ring_radii : ndarray, shape (n_rings,)
        The rings' radii.
    counts : ndarray of int, shape (n_rings,)
        Vertices on each ring.
    power : ndarray, shape (n_rings, m_max + 1)
        ``|c_m|²`` (units of ``values²``; ``A² / 4`` for ``A cos mθ``) for ``m = 0 .. m_max``;
        ``power[:, 0] = 0`` (the ring mean is removed); NaN where ``m > n / 2``, beyond the
        ring's resolution, and on rings of fewer than 8 vertices.
    """
    from femshell.post.wrinkle_count import nearest_node_sampler, sample_rings

    points = np.asarray(points, dtype=float)
    radii = np.atleast_1d(np.asarray(radii, dtype=float))
    dist = np.hypot(points[0], points[1])
    order = np.argsort(dist)
    nearest = np.clip(np.searchsorted(dist[order], radii), 1, dist.size - 1)
    lower, upper = dist[order][nearest - 1], dist[order][nearest]
    ring_radii = np.where(np.abs(radii - lower) <= np.abs(upper - radii), lower, upper)
    sampler = nearest_node_sampler(points, values)
    power = np.full((ring_radii.size, m_max + 1), np.nan)
    counts = np.zeros(ring_radii.size, dtype=np.int64)
    for k, r in enumerate(ring_radii):  # loop over rings
        on_ring = np.abs(dist - r) <= 1e-9 * max(1.0, r)
        counts[k] = n = int(np.count_nonzero(on_ring))
        if n < 8:  # too few vertices to resolve any wrinkle (sample_rings wants 8)
            continue
        theta = np.mod(np.arctan2(points[1, on_ring], points[0, on_ring]), 2 * np.pi / n)
        ring = sample_rings(sampler, [r], n, float(np.min(theta)))[0]
        c = np.fft.rfft(ring - ring.mean()) / n
        top = min(m_max, n // 2)
        power[k, :top + 1] = np.abs(c[:top + 1]) ** 2
    return ring_radii, counts, power
