"""Diagnostics of a field on the polar mesh: azimuthal spectra, wave numbers, the mesh's
rotation and the asymmetry of a state.

Rule: a wave number is the dominant azimuthal Fourier component of the deflection on rings,
amplitude-weighted; the asymmetry is measured against the mesh's own rotation and, for the wave
numbers that rotation keeps (``m = 0 mod n``), against the axisymmetric branch at the same depth.
Why: the discrete "axisymmetric" states are invariant only under the mesh's rotation, not under
every rotation, and carry its harmonics themselves.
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


def axisymmetry_defect(model, x, rotation=None, reference=None, imprint_factor=8.0,
                       imprint_floor=1e-6):
    r"""How far the deflection of ``x`` is from the mesh-symmetric (discrete axisymmetric) states.

    Two parts, the larger returned (both relative to ``max |W|``):

    - ``max |W - W̄|``, ``W̄`` the average of the vertex values of ``W`` over the rotations of
      :func:`mesh_rotation` (order ``n``): round-off (~1e-13) on the axisymmetric branch,
      O(wrinkle amplitude) on a wrinkled state -- except for wrinkles with ``m = 0 mod n``
      (``m = 16, 24`` at ``n = 8``), which the average keeps;
    - with a ``reference`` (the axisymmetric branch at the same depth, e.g. the predictor a
      bisection point was solved from), the :func:`locked_harmonic_excess` over it: those
      locked wave numbers, measured against the mesh's own imprint on the branch.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    x : ndarray, shape (n_dofs,)
    rotation : tuple ``(n, perm)``, optional
        :func:`mesh_rotation` of the model's mesh (computed and cached on the model if omitted).
    reference : ndarray, shape (n_dofs,), optional
        A discrete axisymmetric state; without it, the rotation average alone (blind to
        ``m = 0 mod n``).
    imprint_factor, imprint_floor : float
        See :func:`locked_harmonic_excess`.

    Returns
    -------
    float
    """
    n, perm = _rotation(model, rotation)
    w = model.nodal_deflection(x)
    mean, idx = np.zeros_like(w), np.arange(w.size)
    for _ in range(n):
        mean += w[idx]
        idx = perm[idx]
    mean /= n
    scale = np.max(np.abs(w))
    defect = float(np.max(np.abs(w - mean)) / scale) if scale > 0 else 0.0
    if reference is None:
        return defect
    return max(defect, locked_harmonic_excess(model, x, reference, imprint_factor,
                                              imprint_floor, n))


def _rotation(model, rotation=None):
    """The :func:`mesh_rotation` of the model's mesh, cached on the model."""
    if rotation is None:
        rotation = getattr(model, "_wrinkling_rotation", None)
        if rotation is None:
            rotation = mesh_rotation(model.mesh)
            model._wrinkling_rotation = rotation
    return rotation


def _mesh_rings(model):
    """``(ring, theta, counts)`` of the model's mesh, cached: each vertex's ring (the vertices
    at one radius, to 1e-9 of the mesh radius; the pole is a ring of one), its angle and each
    ring's vertex count."""
    rings = getattr(model, "_wrinkling_rings", None)
    if rings is None:
        p = model.mesh.p
        r = np.hypot(p[0], p[1])
        order = np.argsort(r)
        ring = np.empty(r.size, dtype=np.int64)
        ring[order] = np.concatenate([[0], np.cumsum(np.diff(r[order]) > 1e-9 * r.max())])
        rings = model._wrinkling_rings = (ring, np.arctan2(p[1], p[0]), np.bincount(ring))
    return rings


def locked_harmonics(model, x, wave_numbers):
    r"""Amplitudes ``2 |c_m|`` of the deflection of ``x`` on each ring of the mesh, for the
    given wave numbers: ``c_m = (1/N) Σ_j W_j e^{-i m θ_j}`` over the ``N`` vertices of a ring
    (an exact discrete Fourier coefficient on equally spaced rings), taken of ``W`` minus its
    ring mean.  Why the mean goes first: on a ring whose vertices are not equally spaced
    (``[mesh] jitter``) the large ``m = 0`` part would leak into every ``m``.

    Returns
    -------
    ndarray, shape (n_rings, len(wave_numbers))
        Units of ``W``; 0 where a ring has fewer than ``2 m + 1`` vertices (``m`` unresolved).
    """
    ring, theta, counts = _mesh_rings(model)
    w = model.nodal_deflection(x)
    w = w - (np.bincount(ring, w, counts.size) / counts)[ring]
    m = np.asarray(wave_numbers, dtype=float)
    phase = np.outer(theta, m)
    amp = np.zeros((counts.size, m.size))
    for j in range(m.size):     # loop over the few locked wave numbers
        re = np.bincount(ring, w * np.cos(phase[:, j]), counts.size)
        im = np.bincount(ring, w * np.sin(phase[:, j]), counts.size)
        amp[:, j] = 2 * np.hypot(re, im) / counts
    return np.where(counts[:, None] >= 2 * m[None, :] + 1, amp, 0.0)


def locked_harmonic_excess(model, x, reference, imprint_factor=8.0, imprint_floor=1e-6,
                           order=None):
    r"""How far ``x`` has left the discrete axisymmetric branch in the wave numbers the mesh's
    rotation average cannot see, ``m = n, 2n, ...`` (as far as the rings resolve them); on a
    mesh of order ``n = 1`` (jittered, or graded with a prime past :func:`mesh_rotation`'s
    search) that average is ``W`` itself and sees nothing, so every ``1 <= m <= N_max / 4``
    counts (``N_max`` the largest ring's vertex count: four vertices per wavelength, as the
    wrinkle counter asks).

    Rule: ``max over locked m of (A_m(x) - imprint_factor · A_m(reference)) / max |W(x)|
    - imprint_floor``, ``A_m`` the largest ring amplitude of :func:`locked_harmonics` over the
    mesh's rings, the ``reference`` the branch at the same depth (a bisection point's
    axisymmetric predictor, the saddle a switch starts from).  Why: the discrete axisymmetric
    state of a mesh of rotation order ``n`` carries those harmonics itself (the imprint),
    growing as the mode softens, so no absolute tolerance separates it from a wrinkle of the
    same ``m``; a predictor O(w²) close follows the imprint to well within ``imprint_factor``,
    while a locked wrinkle jumps past it (by 20x or more on the small caps of
    tests/test_follow_any_mesh.py); the floor keeps harmonics whose imprint is near round-off
    from counting (a wrinkle that small is left to the inertia).  Not for long
    extrapolations: across a path step the higher harmonics of the imprint grow up to 20x.

    Parameters
    ----------
    model : femshell.fem.model.ShellModel
    x, reference : ndarray, shape (n_dofs,)
        The state and a discrete axisymmetric equilibrium of the same mesh.
    imprint_factor : float, default 8
    imprint_floor : float, default 1e-6
        Relative to ``max |W|`` (the follower passes :attr:`FollowOptions.wrinkled_asymmetry`).
    order : int, optional
        The rotation order ``n`` (:func:`mesh_rotation`, cached, if omitted).

    Returns
    -------
    float
        Positive where a locked wrinkle grew; 0 where the rings resolve no ``m = 0 mod n``.
    """
    n = _rotation(model)[0] if order is None else int(order)
    _, _, counts = _mesh_rings(model)
    locked = (np.arange(n, counts.max() // 2 + 1, n) if n > 1
              else np.arange(1, counts.max() // 4 + 1))
    w = model.nodal_deflection(x)
    scale = np.max(np.abs(w))
    if locked.size == 0 or scale == 0:
        return 0.0
    own = locked_harmonics(model, x, locked).max(axis=0)
    imprint = locked_harmonics(model, reference, locked).max(axis=0)
    return float(np.max(own - imprint_factor * imprint) / scale - imprint_floor)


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
