"""Polar triangulations of the planform disk, graded for wrinkles; cached through meshio.

The planform of the shallow cap is the disk ``x² + y² <= radius²`` (lengths in units of the
capillary length ``l_p``).  :func:`polar_mesh` fills it with rings of vertices around a vertex
at the pole (where a point indenter acts):

- **Rings in radius.**  The radial spacing follows a size function ``h(r)``: ``h_fine`` in the
  fine zone ``r <= fine_radius`` (where the wrinkles live), geometric growth by the factor
  ``growth`` per ring beyond it up to ``h_coarse``, and, wherever asked, geometric refinement
  toward the pole (spacing ``h_pole`` there), the rim of a flat punch (a ring lies exactly at
  ``punch_radius``) and the clamped edge (a boundary layer of width ``edge_layer``).  With
  ``h_band``, the near-threshold band ``r <= band_radius`` where the wrinkles appear at onset is
  finer still (:data:`ONSET_SPACING`: coarser, the discrete wrinkling modes lock).
- **Sectors in azimuth.**  The first ring has ``first_sectors`` vertices; the count doubles
  outward, at most once per ring, so that triangles are neither azimuthal slivers (arc length
  per sector at most ``max_tangential_aspect`` times the radial spacing) nor more radially
  elongated than ``max_radial_aspect``, until it reaches ``n_sectors``, the smallest
  ``first_sectors * 2**k >= elements_per_wavelength * m_max``; it has reached it on the ring at
  ``fine_radius``.  *Elements per wavelength* is the number of sectors (azimuthal element
  edges) per azimuthal wavelength ``2 pi / m`` of a wrinkle with wave number ``m``:
  ``n_sectors / m``.  Beyond the fine zone the count halves again, once per ring, wherever the
  growing radial spacing would make triangles more radially elongated than ``max_radial_aspect``
  (``coarsen_outside``).  Wrinkles are long in the radial direction and short in azimuth, so
  radially elongated triangles (radial spacing up to ``max_radial_aspect`` = 4 times the arc
  length) are the intended shape in the wrinkled zone.
- **Conforming transitions.**  Between rings of equal count each quadrilateral is split into
  two triangles, the diagonal alternating from sector to sector; a doubling ring has one
  midpoint vertex per old sector, and each old sector becomes three triangles (a halving ring is
  the mirror image).

This ``layout = "polar"`` mesh is invariant under the rotation by one first-ring sector (order
8 by default), and its discrete axisymmetric states carry that symmetry's harmonics ``m = 8,
16, ...``, wave numbers of wrinkles.  ``layout = "graded"`` keeps the rings but gives each ring
the vertex count its radius asks for rounded to a multiple of the prime ``g > m_max``
(:func:`graded_ring_counts`, no doubling), each ring turned by a golden-ratio fraction of its
sector, and joins neighbouring rings by the shortest-new-edge zipper
(:func:`femshell.fem.zipper.zipper_annulus`): its only rotational symmetry has order ``g``, above
every wave number the mesh resolves, so its axisymmetric states carry no harmonic there.

:func:`polar_triangulation` returns the raw arrays with counterclockwise triangles;
:func:`polar_mesh` wraps them in :class:`skfem.MeshTri` (which sorts each triangle's vertex
indices, its convention for consistent facet orientation).  :func:`load_or_build` caches meshes
as VTU files through :mod:`meshio`, named by the recipe.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import meshio
import numpy as np
import skfem
from skfem.io.meshio import from_meshio, to_meshio

from femshell.atomic import atomic_path
from femshell.reference.theory import ZONE_OUTER

__all__ = [
    "PolarMeshRecipe",
    "recipe_for",
    "ring_radii",
    "ring_sectors",
    "graded_rotation_order",
    "graded_ring_counts",
    "ring_jitter",
    "polar_triangulation",
    "polar_mesh",
    "pole_vertex",
    "punch_vertices",
    "sectors_at",
    "mesh_quality",
    "mesh_file_name",
    "write_mesh",
    "read_mesh",
    "default_cache_dir",
    "load_or_build",
]

#: Largest sector count a recipe may ask for (a ring of 2**16 vertices is ~2**17 triangles).
MAX_SECTORS = 2**16

#: Version of the construction; part of the cache key, so a change of algorithm rebuilds.
MESH_FORMAT_VERSION = 1

#: Near-threshold band: the 1D NT critical mode (femshell.reference.near_threshold) lives on
#: ``rho < 1.3`` for tau = 60 ... 1888, so the band ``rho <= ONSET_BAND_RADIUS`` gets the spacing
#: ``min(ONSET_SPACING tau^(-1/2), ONSET_MODE_SPACING tau^(-1/3))``.  Two limits, one per term:
#:
#: - membrane locking, ``h tau^(1/2)``: coarser, the discrete wrinkle cannot follow the curved
#:   shell without stretching and the onset comes far too late;
#: - Morley's (nonconforming, too soft) error, ``h`` against the mode's width ``~ tau^(-1/3)``.
#:
#: Both were measured against the 1D NT onset (validation/onset_band.py); the numbers are in
#: docs/history/fem-and-post.md.
ONSET_BAND_RADIUS = 1.5
ONSET_SPACING = 0.4
ONSET_MODE_SPACING = 0.15

#: Mesh layouts: ``"polar"`` (sector counts doubling outward; rotation order ``first_sectors``)
#: and ``"graded"`` (counts following the radius, zipped; rotation order a prime above m_max).
LAYOUTS = ("polar", "graded")

#: Fractional turn (of one sector) from ring to ring in the graded layout: the golden ratio's
#: fractional part, the rotation farthest from every rational one.
GOLDEN_TURN = (math.sqrt(5.0) - 1.0) / 2.0

#: Largest :attr:`PolarMeshRecipe.jitter`: a vertex turned by at most 0.2 of its sector never
#: passes the midpoint between it and a neighbour turned the other way.
MAX_JITTER = 0.4

#: Outer edge of the far-from-threshold wrinkled zone, ``rho <= ZONE_OUTER delta^(1/2)``
#: (:data:`femshell.reference.theory.ZONE_OUTER`, Taffetani & Vella 2017, section 5).
WRINKLED_ZONE_EDGE = ZONE_OUTER


@dataclass(frozen=True)
class PolarMeshRecipe:
    """All parameters of a polar disk mesh; lengths in units of ``l_p``.

    Parameters
    ----------
    radius
        Disk radius ``L / l_p`` (clamped edge).  Required, > 0.
    m_max
        Largest azimuthal wave number to resolve.  Default 16; integer >= 1.
    elements_per_wavelength
        Sectors per azimuthal wavelength ``2 pi / m_max`` at and beyond ``fine_radius``:
        the sector count there is at least ``elements_per_wavelength * m_max``.  Default 8;
        >= 1.
    first_sectors
        Number of vertices on the first ring around the pole.  Default 8; even, 4 to 64.
    h_fine
        Radial spacing in the fine zone ``r <= fine_radius``.  Default 0.1; 0 < h_fine < radius.
    fine_radius
        Outer radius of the fine zone (a ring lies there; larger values mean the whole disk).
        Default 3.5; > 0.
    h_coarse
        Largest radial spacing, reached by geometric growth beyond ``fine_radius``.  Default
        0.5; >= h_fine.
    growth
        Largest ratio of neighbouring radial spacings where the spacing grades.  Default 1.2;
        1 < growth <= 2.
    h_pole
        Radial spacing at the pole, growing geometrically outward.  Default 0.025; > 0
        (>= h_fine switches pole refinement off).
    edge_layer
        Width of the refined layer at the clamped edge; 0 switches it off.  Default 0;
        0 <= edge_layer < radius / 2.
    edge_rings
        The radial spacing at the clamped edge is ``edge_layer / edge_rings``.  Default 4; >= 1.
    punch_radius
        Radius of a flat punch: a ring lies exactly there.  Default None (point indenter);
        0 < punch_radius < radius / 2.
    punch_rings
        The radial spacing at the punch rim is ``punch_radius / punch_rings``.  Default 4; >= 1.
    max_radial_aspect
        Largest ratio of radial spacing to arc length per sector that a doubling may create,
        and beyond ``fine_radius`` the ratio above which the sector count halves.  Default 4;
        1 <= value <= 64.
    max_tangential_aspect
        Largest ratio of arc length per sector to radial spacing inside the fine zone; the
        sector count doubles (even past the target) to keep it.  Default 2; 1 <= value <= 64.
        Outside the fine zone (and in the edge layer) triangles may be flatter.
    coarsen_outside
        Halve the sector count beyond ``fine_radius`` where the radial spacing grows.
        Default True.
    h_band
        Radial spacing in the near-threshold band ``r <= band_radius`` (where the wrinkles
        appear at onset), growing geometrically to ``h_fine`` beyond it.  Default None (no
        band: ``h_fine`` there too); 0 < h_band <= h_fine.
    band_radius
        Outer radius of the band (a ring lies there).  Default 1.5; > 0.
    layout
        ``"polar"`` (default: the sector counts above) or ``"graded"``: the same rings, each
        with the vertex count of :func:`graded_ring_counts`, zipped (``first_sectors`` unused;
        no rotational symmetry of order ``<= m_max``).
    jitter
        Turn every ring vertex along its ring by ``jitter * u`` of its ring's sector, ``u``
        uniform in ``[-1/2, 1/2]`` (seeded by ``seed``): radii, rings and triangles are kept,
        the rotational symmetry is gone (order 1).  Default 0 (none); 0 <= jitter <= 0.4 (a
        vertex then never passes its neighbours' midpoints).
    seed
        Seed of the jitter.  Default 0; integer >= 0.
    """

    radius: float
    m_max: int = 16
    elements_per_wavelength: float = 8.0
    first_sectors: int = 8
    h_fine: float = 0.1
    fine_radius: float = 3.5
    h_coarse: float = 0.5
    growth: float = 1.2
    h_pole: float = 0.025
    edge_layer: float = 0.0
    edge_rings: int = 4
    punch_radius: float | None = None
    punch_rings: int = 4
    max_radial_aspect: float = 4.0
    max_tangential_aspect: float = 2.0
    coarsen_outside: bool = True
    h_band: float | None = None
    band_radius: float = ONSET_BAND_RADIUS
    layout: str = "polar"
    jitter: float = 0.0
    seed: int = 0

    def __post_init__(self):
        def positive(name, upper=math.inf):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise ValueError(f"{name}={value!r} must be a number")
            if not (math.isfinite(value) and 0 < value < upper):
                bound = "" if upper == math.inf else f" and below {upper:g}"
                raise ValueError(f"{name}={value!r} must be positive{bound}")

        def integer(name, lo, hi):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"{name}={value!r} must be an integer")
            if not lo <= value <= hi:
                raise ValueError(f"{name}={value!r} must lie in [{lo}, {hi}]")

        positive("radius")
        integer("m_max", 1, MAX_SECTORS)
        positive("elements_per_wavelength")
        if self.elements_per_wavelength < 1:
            raise ValueError(f"elements_per_wavelength={self.elements_per_wavelength!r} "
                             "must be >= 1 (sectors per azimuthal wavelength)")
        integer("first_sectors", 4, 64)
        if self.first_sectors % 2:
            raise ValueError(f"first_sectors={self.first_sectors!r} must be even "
                             "(diagonals alternate from sector to sector)")
        positive("h_fine", self.radius)
        positive("fine_radius")
        positive("h_coarse")
        if self.h_coarse < self.h_fine:
            raise ValueError(f"h_coarse={self.h_coarse!r} must be >= h_fine={self.h_fine!r}")
        positive("growth")
        if not 1 < self.growth <= 2:
            raise ValueError(f"growth={self.growth!r} must lie in (1, 2]")
        positive("h_pole")
        if not (isinstance(self.edge_layer, (int, float)) and math.isfinite(self.edge_layer)
                and 0 <= self.edge_layer < self.radius / 2):
            raise ValueError(f"edge_layer={self.edge_layer!r} must lie in [0, radius/2) "
                             f"= [0, {self.radius / 2:g}); 0 switches the edge layer off")
        integer("edge_rings", 1, 1024)
        if self.punch_radius is not None:
            positive("punch_radius", self.radius / 2)
        integer("punch_rings", 1, 1024)
        for name in ("max_radial_aspect", "max_tangential_aspect"):
            positive(name)
            if not 1 <= getattr(self, name) <= 64:
                raise ValueError(f"{name}={getattr(self, name)!r} must lie in [1, 64]")
        if self.h_band is not None:
            positive("h_band")
            if self.h_band > self.h_fine:
                raise ValueError(f"h_band={self.h_band!r} must be <= h_fine={self.h_fine!r} "
                                 "(None switches the band off)")
        positive("band_radius")
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout={self.layout!r} must be one of {', '.join(LAYOUTS)}")
        if (isinstance(self.jitter, bool) or not isinstance(self.jitter, (int, float, np.number))
                or not 0 <= self.jitter <= MAX_JITTER):
            raise ValueError(f"jitter={self.jitter!r} must be a number in [0, {MAX_JITTER:g}] "
                             "(a fraction of a ring's sector; 0 switches it off)")
        integer("seed", 0, 2**63 - 1)
        if not isinstance(self.coarsen_outside, bool):
            raise ValueError(f"coarsen_outside={self.coarsen_outside!r} must be True or False")
        if self.n_sectors > MAX_SECTORS:
            raise ValueError(
                f"m_max={self.m_max} with elements_per_wavelength="
                f"{self.elements_per_wavelength:g} needs {self.n_sectors} sectors "
                f"(> {MAX_SECTORS}); lower m_max or elements_per_wavelength")

    @property
    def n_sectors(self) -> int:
        """Sector count from ``fine_radius`` on: ``first_sectors * 2**k >= epw * m_max``."""
        need = self.elements_per_wavelength * self.m_max / self.first_sectors
        return self.first_sectors * 2 ** max(0, math.ceil(math.log2(need) - 1e-12))

    @property
    def fine_edge(self) -> float:
        """Radius of the ring that closes the fine zone: ``min(fine_radius, radius)``."""
        return min(self.fine_radius, self.radius)


def recipe_for(radius, m_max, delta_max=5.0, tau=188.0, punch_radius=None,
               elements_per_wavelength=8.0, level=0, edge_layer=False,
               first_sectors=8, punch_layer=True, onset_band=False,
               layout="polar", jitter=0.0, seed=0) -> PolarMeshRecipe:
    """Recipe for an indentation run, from the physics.

    Parameters
    ----------
    radius : float
        Cap radius ``L / l_p`` (14.97 for the paper's cap at tau = 188).
    m_max : int
        Largest wave number to resolve (e.g. ``1.2 * m_edge``, ``m_edge ≈ TABLE_EDGE tau^½
        delta^½``, :data:`femshell.reference.theory.TABLE_EDGE` = 2.26).
    delta_max : float
        Deepest indentation of the run; sets ``fine_radius = 1.25 * ZONE_OUTER * delta_max^½``
        (the far-from-threshold outer edge of the wrinkled zone, plus 25 %), at most ``radius``.
    tau : float
        Bendability ``p R² / (E t B)^½``.  Sets ``h_fine = 0.5 tau^(-1/3)`` (at most 0.1;
        0.087 at tau = 188; a heuristic for the size of the default scene: check radial
        convergence with ``level``), the pole spacing ``h_pole = min(h_fine / 4,
        0.5 / tau)`` (the bending length is ``1 / tau`` in units of ``l_p``) and, with
        ``edge_layer``, the clamped-edge layer width ``2^½ / tau`` (0.0075 at tau = 188),
        spacing ``width / 4`` at the edge.  ``h_coarse = 0.5``.
    punch_radius : float or None
        Flat-punch radius in ``l_p`` (0.0935 for the paper's 5 mm punch): a ring lies there,
        the spacing at the rim is ``punch_radius / 4``, and the pole is not refined further.
    elements_per_wavelength : float
        Sectors per azimuthal wavelength ``2 pi / m_max`` (default 8).
    level : int
        Refinement level, -2 to 6 (negative is coarser): every spacing, radial and
        azimuthal, is scaled by ``2**-level``: ``h_fine``, ``h_coarse``, ``h_pole`` and the
        slope ``growth - 1 = 0.2 * 2**-level`` of the size function (so ``h(r)`` itself is
        scaled), ``elements_per_wavelength``, ``edge_rings`` and ``punch_rings`` by
        ``2**level``; a convergence study is one argument.
    edge_layer : bool, default False
        Refine toward the clamped edge.  Off by default: the layer's elements are extremely
        flat (aspect ~ 177), and with them both elements converge to a wrong limit of ``W(0)``
        on the pressurized cap, while without the layer both converge to the 1D solver's
        (docs/history/fem-and-post.md).
    first_sectors : int
        Vertices on the first ring around the pole.
    punch_layer : bool, default True
        Resolve the bending layer at a flat punch's rim (width ``2^½ / tau``) with rim rings at
        0.4 of its width: the force then converges under refinement (with ``a / 4`` spacing
        its error stalls).  Costs triangles, since the sectors near the rim follow the radial
        spacing; the default scene's wrinkles (rho > 0.5) do not feel the rim.
    onset_band : bool, default False
        Refine the near-threshold band ``rho <= 1.5`` to ``h_band = min(0.4 tau^(-1/2), 0.15
        tau^(-1/3))`` (0.026 at tau = 188; scaled by the level like every spacing), with
        ``max_radial_aspect = 2``: coarser, the discrete wrinkling modes lock and the onset
        comes far too late (see :data:`ONSET_SPACING`).  Scenes that ask about wrinkles switch it on
        (:func:`femshell.run.mesh_recipe`); runs that only follow the axisymmetric branch
        (force, profiles) do not need it: ``h_fine`` resolves that.
    layout : str, default "polar"
        :attr:`PolarMeshRecipe.layout`: ``"graded"`` for a mesh with no rotational symmetry
        of order ``<= m_max`` for the discrete states to lock onto.
    jitter, seed : float, int
        :attr:`PolarMeshRecipe.jitter` and :attr:`PolarMeshRecipe.seed`: ring vertices turned
        at random along their rings (rotation order 1).

    Returns
    -------
    PolarMeshRecipe
    """
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or \
            not -2 <= level <= 6:
        raise ValueError(f"level={level!r} must be an integer in [-2, 6]")
    for name, value in (("radius", radius), ("delta_max", delta_max), ("tau", tau)):
        if not (isinstance(value, (int, float, np.number)) and math.isfinite(value)
                and value > 0):
            raise ValueError(f"{name}={value!r} must be a positive number")
    scale = 2.0 ** -level
    h_fine0 = min(0.5 * tau ** (-1.0 / 3.0), 0.1)
    h_fine = h_fine0 * scale
    h_coarse = max(0.5 * scale, h_fine)
    width = math.sqrt(2.0) / tau if edge_layer else 0.0
    if width >= radius / 2:
        width = 0.0
    rings = max(1, round(4 / scale))
    h_band = min(ONSET_SPACING / math.sqrt(tau), ONSET_MODE_SPACING * tau ** (-1.0 / 3.0)) * scale
    banded = onset_band and h_band < min(h_fine, radius / 4)
    return PolarMeshRecipe(
        radius=float(radius),
        m_max=int(m_max),
        elements_per_wavelength=float(elements_per_wavelength) / scale,
        first_sectors=int(first_sectors),
        h_fine=min(h_fine, radius / 4),
        fine_radius=float(min(1.25 * WRINKLED_ZONE_EDGE * math.sqrt(delta_max), radius)),
        h_coarse=min(h_coarse, radius / 4),
        growth=1.0 + 0.2 * scale,
        # the indenter's own length scale must be resolved (validation/compare_1d.py): a point
        # load's Foppl core, where bending takes over from the rho^(-2/3) membrane stress, is
        # rho ~ tau^(-3/2): h_pole <= 0.25 tau^(-3/2), or the force error stalls.
        # Under a flat punch the pole is not special: grade from the rim spacing instead
        h_pole=(min(h_fine0 / 4, 0.5 / tau, 0.25 * tau ** -1.5) if punch_radius is None
                else min(h_fine0, punch_radius / 4)) * scale,
        edge_layer=width,
        edge_rings=rings,
        punch_radius=None if punch_radius is None else float(punch_radius),
        # the bending layer at the punch rim, width 2^(1/2)/tau: rim rings at 0.4 of it
        punch_rings=(rings if punch_radius is None or not punch_layer
                     else max(rings, math.ceil(punch_radius / (0.4 * math.sqrt(2.0) / tau
                                                               * scale)))),
        h_band=h_band if banded else None,
        band_radius=ONSET_BAND_RADIUS,
        # with the band, sectors double only up to radial:arc = 2: the onset is the same as
        # with 4, on fewer triangles
        max_radial_aspect=2.0 if banded else 4.0,
        layout=layout,
        jitter=float(jitter),
        seed=int(seed),
    )


# --- construction ------------------------------------------------------------------------------


def _spacing(recipe, r, edge=True):
    """Target radial spacing ``h(r)`` (l_p), shape of ``r``; ``edge=False`` omits the edge layer."""
    g = recipe.growth - 1.0
    r = np.asarray(r, dtype=np.float64)
    h = np.where(r <= recipe.fine_edge, recipe.h_fine,
                 recipe.h_fine + g * (r - recipe.fine_edge))
    h = np.minimum(h, recipe.h_coarse)
    h = np.minimum(h, recipe.h_pole + g * r)
    if recipe.h_band is not None:
        h = np.minimum(h, recipe.h_band + g * np.maximum(r - recipe.band_radius, 0.0))
    if recipe.punch_radius is not None:
        h = np.minimum(h, recipe.punch_radius / recipe.punch_rings
                       + g * np.abs(r - recipe.punch_radius))
    if edge and recipe.edge_layer > 0:
        h = np.minimum(h, recipe.edge_layer / recipe.edge_rings + g * (recipe.radius - r))
    return h


def _edge_graded(recipe, r):
    """Whether the clamped-edge layer sets the spacing at ``r``; boolean, shape of ``r``."""
    return _spacing(recipe, r) < _spacing(recipe, r, edge=False)


def ring_radii(recipe: PolarMeshRecipe) -> np.ndarray:
    """Radii of the pole and the rings, graded by the recipe's size function.

    The mesh-size integral ``s(r) = ∫ dr / h(r)`` is tabulated on a grid of steps ``h / 8``;
    each segment between fixed radii (0, ``punch_radius``, ``fine_radius``, ``radius``) gets
    ``ceil(Δs - 0.1)`` intervals placed at equal steps of ``s``, so neighbouring spacings keep
    the ratio ``growth`` and no spacing exceeds ``h`` by more than about 10 %.

    Returns
    -------
    numpy.ndarray
        Shape ``(n_rings + 1,)``, increasing from ``0`` (the pole) to ``radius``.
    """
    fixed = {0.0, recipe.fine_edge, recipe.radius}
    if recipe.punch_radius is not None:
        fixed.add(recipe.punch_radius)
    if recipe.h_band is not None and recipe.band_radius < recipe.radius:
        fixed.add(recipe.band_radius)
    fixed = np.array(sorted(fixed))
    # tabulate s(r): march with steps h/8 (a loop over ~8 steps per ring)
    grid = [0.0]
    r = 0.0
    while r < recipe.radius:
        r = r + float(_spacing(recipe, r)) / 8
        grid.append(r)
    grid = np.unique(np.concatenate([np.clip(grid, 0.0, recipe.radius), fixed]))
    inv_h = 1.0 / _spacing(recipe, grid)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (inv_h[1:] + inv_h[:-1]) * np.diff(grid))])
    s_fixed = np.interp(fixed, grid, s)
    pieces = [np.zeros(1)]
    for a, b in zip(s_fixed[:-1], s_fixed[1:]):
        n = max(1, math.ceil(b - a - 0.1))
        pieces.append(np.interp(np.linspace(a, b, n + 1)[1:], s, grid))
    radii = np.concatenate(pieces)
    radii[np.searchsorted(radii, fixed - 1e-12 * recipe.radius)] = fixed  # exact fixed radii
    return radii


def ring_sectors(recipe: PolarMeshRecipe, radii: np.ndarray) -> np.ndarray:
    """Number of vertices on each ring.

    Parameters
    ----------
    recipe : PolarMeshRecipe
    radii : numpy.ndarray
        Output of :func:`ring_radii`, shape ``(n_rings + 1,)``.

    Returns
    -------
    numpy.ndarray
        Integers, shape ``(n_rings,)``: ring ``k`` (radius ``radii[k + 1]``) has ``n[k]``
        vertices; neighbouring rings differ by a factor 1 or 2.
    """
    r = radii[1:]
    h = np.diff(radii)
    target = recipe.n_sectors
    n_rings = r.size
    k_fine = int(np.argmin(np.abs(r - recipe.fine_edge)))
    # least count per ring so that the target is reached at the fine ring, one doubling a ring
    least = np.full(n_rings, recipe.first_sectors, dtype=np.int64)
    least[k_fine:] = target
    steps = np.arange(k_fine, -1, -1)
    least[:k_fine + 1] = np.maximum(recipe.first_sectors,
                                    target // 2 ** np.minimum(steps, 30))
    if least[0] > recipe.first_sectors:
        raise ValueError(
            f"only {k_fine + 1} rings lie inside fine_radius={recipe.fine_edge:g}, too few to "
            f"double first_sectors={recipe.first_sectors} up to {target} sectors; "
            "decrease h_fine or h_pole, or increase first_sectors")
    # the edge layer is anisotropic by design: no doubling against azimuthal slivers there
    edge_graded = _edge_graded(recipe, 0.5 * (radii[1:] + radii[:-1]))
    n = np.empty(n_rings, dtype=np.int64)
    n[0] = recipe.first_sectors
    for k in range(1, n_rings):  # loop over rings
        prev = n[k - 1]
        arc = 2 * np.pi * r[k] / prev
        if r[k] <= recipe.fine_edge * (1 + 1e-12):
            eager = prev < target and h[k] <= recipe.max_radial_aspect * arc / 2
            sliver = arc > recipe.max_tangential_aspect * h[k] and not edge_graded[k]
            n[k] = max(2 * prev if eager or sliver else prev, least[k])
        elif (recipe.coarsen_outside and prev > recipe.first_sectors
              and h[k] > recipe.max_radial_aspect * arc and not edge_graded[k]):
            n[k] = prev // 2
        else:
            n[k] = prev
    return n


def graded_rotation_order(m_max: int) -> int:
    """Rotational symmetry order of the graded layout: the smallest prime above ``m_max``."""
    n = m_max + 1
    while any(n % d == 0 for d in range(2, math.isqrt(n) + 1)):
        n += 1
    return n


def graded_ring_counts(recipe: PolarMeshRecipe, radii: np.ndarray) -> np.ndarray:
    """Vertex count of each ring of the graded layout: a multiple of the rotation order ``g``
    (:func:`graded_rotation_order`) that follows the radius, without doubling.

    Ring ``k`` (radius ``r = radii[k + 1]``, radial spacing ``h`` inward of it) asks for
    ``2 pi r / h_theta`` vertices, ``h_theta`` the rule of :func:`ring_sectors` made smooth:
    arc per sector at least ``2^(1/2) h / max_radial_aspect`` (the middle of the doubling's
    range) and at most ``2 pi r / n_sectors``; inside the fine zone the count never falls
    outward (the wrinkles' resolution, as with :func:`ring_sectors`) and the arc stays at most
    ``max_tangential_aspect h``; beyond it the count follows the arc rule again (with
    ``coarsen_outside``).  The count is that rounded to a multiple of ``g``, at least ``g``.
    Why: the only rotations mapping the mesh onto itself are then those by ``2 pi / g``, so a
    discrete axisymmetric state carries no azimuthal harmonic ``0 < m < g``: none the mesh
    resolves as a wrinkle (``m <= m_max``), where rings whose counts share no factor imprint
    every ``m``.

    Returns
    -------
    numpy.ndarray
        Integers, shape ``(n_rings,)``, multiples of ``g``.
    """
    r = radii[1:]
    h = np.diff(radii)
    by_aspect = 2 * np.pi * r * recipe.max_radial_aspect / (math.sqrt(2.0) * h)
    n = np.minimum(recipe.n_sectors, by_aspect)
    fine = r <= recipe.fine_edge * (1 + 1e-12)
    # inside the fine zone the count never falls (the wrinkles' resolution), nor makes slivers
    n[fine] = np.maximum(np.maximum.accumulate(n[fine]),
                         2 * np.pi * r[fine] / (recipe.max_tangential_aspect * h[fine]))
    outside = ~fine
    reached = n[fine][-1] if fine.any() else n[0]
    n[outside] = reached if not recipe.coarsen_outside else np.minimum(reached, n[outside])
    g = graded_rotation_order(recipe.m_max)
    return g * np.maximum(1, np.round(n / g)).astype(np.int64)


def ring_jitter(recipe: PolarMeshRecipe, n_ring_vertices: int) -> np.ndarray:
    """Turn of each ring vertex, in units of its ring's sector: ``jitter * u``, ``u`` uniform in
    ``[-1/2, 1/2]`` from ``seed``, shape ``(n_ring_vertices,)`` (zeros without jitter, so the
    unjittered mesh is bit for bit the same).  Why: a mesh of rotation order 1 leaves no wave
    number for the discrete states to lock onto, keeping every ring and radius."""
    if recipe.jitter == 0:
        return np.zeros(n_ring_vertices)
    rng = np.random.default_rng(recipe.seed)
    return recipe.jitter * (rng.random(n_ring_vertices) - 0.5)


def _graded_triangulation(recipe: PolarMeshRecipe):
    """Vertices and counterclockwise triangles of the graded layout (see the module docstring)."""
    from femshell.fem.zipper import zipper_annulus

    radii = ring_radii(recipe)
    counts = graded_ring_counts(recipe, radii)
    starts = np.concatenate([[1], 1 + np.cumsum(counts)])
    ring_of = np.repeat(np.arange(counts.size), counts)
    index_in_ring = np.arange(ring_of.size) - (starts[ring_of] - 1)
    turn = np.mod(np.arange(counts.size) * GOLDEN_TURN, 1.0)
    theta = 2 * np.pi * (index_in_ring + turn[ring_of] + ring_jitter(recipe, ring_of.size)) \
        / counts[ring_of]
    rho = radii[1:][ring_of]
    p = np.hstack([np.zeros((2, 1)), np.vstack([rho * np.cos(theta), rho * np.sin(theta)])])
    first = np.arange(starts[0], starts[1])
    fan = np.vstack([np.zeros(counts[0], dtype=np.int64), first, np.roll(first, -1)])
    rings = [np.arange(a, b) for a, b in zip(starts[:-1], starts[1:])]
    annuli = [zipper_annulus(inner, theta[inner - 1], outer, theta[outer - 1])
              for inner, outer in zip(rings[:-1], rings[1:])]  # loop over rings
    return p, np.hstack([fan] + annuli)


def _annulus(inner, outer):
    """Triangles between two rings of vertex indices, counterclockwise, shape ``(3, nt)``."""
    ni, no = inner.size, outer.size
    if no == ni:
        j = np.arange(ni)
        a, ap, b, bp = inner[j], inner[(j + 1) % ni], outer[j], outer[(j + 1) % ni]
        even = j % 2 == 0
        first = np.where(even, [a, b, bp], [a, b, ap])
        second = np.where(even, [a, bp, ap], [ap, b, bp])
        return np.hstack([first, second])
    if no == 2 * ni:
        j = np.arange(ni)
        a, ap = inner[j], inner[(j + 1) % ni]
        b, bm, bp = outer[2 * j], outer[2 * j + 1], outer[(2 * j + 2) % no]
        return np.hstack([[a, b, bm], [a, bm, ap], [ap, bm, bp]])
    if ni == 2 * no:
        j = np.arange(no)
        a, am, ap = inner[2 * j], inner[2 * j + 1], inner[(2 * j + 2) % ni]
        b, bp = outer[j], outer[(j + 1) % no]
        return np.hstack([[a, b, am], [am, b, bp], [am, bp, ap]])
    raise ValueError(f"rings of {ni} and {no} vertices cannot be joined conformingly")


def polar_triangulation(recipe: PolarMeshRecipe):
    """Vertices and counterclockwise triangles of the polar disk mesh.

    Returns
    -------
    p : numpy.ndarray
        Vertex coordinates (l_p), shape ``(2, n_vertices)``; vertex 0 is the pole, then ring
        by ring outward, each ring counterclockwise from the positive x axis.
    t : numpy.ndarray
        Vertex indices of the triangles, shape ``(3, n_triangles)``, counterclockwise.
    """
    if recipe.layout == "graded":
        return _graded_triangulation(recipe)
    radii = ring_radii(recipe)
    counts = ring_sectors(recipe, radii)
    starts = np.concatenate([[1], 1 + np.cumsum(counts)])
    # vertices, vectorized over all rings at once
    ring_of = np.repeat(np.arange(counts.size), counts)
    index_in_ring = np.arange(ring_of.size) - (starts[ring_of] - 1)
    theta = 2 * np.pi * (index_in_ring + ring_jitter(recipe, ring_of.size)) / counts[ring_of]
    rho = radii[1:][ring_of]
    p = np.hstack([np.zeros((2, 1)), np.vstack([rho * np.cos(theta), rho * np.sin(theta)])])
    # |p| = rho on every ring to rounding (~1e-16 relative), so fixed radii stay exact
    first = np.arange(starts[0], starts[1])
    fan = np.vstack([np.zeros(counts[0], dtype=np.int64), first, np.roll(first, -1)])
    annuli = [_annulus(np.arange(starts[k], starts[k + 1]), np.arange(starts[k + 1], starts[k + 2]))
              for k in range(counts.size - 1)]  # loop over rings
    t = np.hstack([fan] + annuli)
    return p, t


def polar_mesh(recipe: PolarMeshRecipe) -> skfem.MeshTri:
    """Polar triangulation of the disk of radius ``recipe.radius`` (see the module docstring).

    Parameters
    ----------
    recipe : PolarMeshRecipe

    Returns
    -------
    skfem.MeshTri
        Vertex 0 is the pole; the clamped edge is ``mesh.boundary_facets()``.
    """
    if not isinstance(recipe, PolarMeshRecipe):
        raise ValueError(f"recipe={recipe!r} must be a PolarMeshRecipe (see recipe_for)")
    p, t = polar_triangulation(recipe)
    return skfem.MeshTri(p, t)


# --- queries -----------------------------------------------------------------------------------


def pole_vertex(mesh) -> int:
    """Index of the vertex at the pole (the origin).

    Raises
    ------
    ValueError
        If no vertex lies at the origin (to ``1e-12`` of the mesh size).
    """
    dist = np.hypot(mesh.p[0], mesh.p[1])
    i = int(np.argmin(dist))
    if dist[i] > 1e-12 * max(1.0, dist.max()):
        raise ValueError(f"no vertex at the pole: the nearest lies at r={dist[i]:.3g}; "
                         "build the mesh with polar_mesh")
    return i


def punch_vertices(mesh, punch_radius) -> np.ndarray:
    """Indices of the vertices inside or on the circle ``r = punch_radius`` (l_p).

    Returns
    -------
    numpy.ndarray
        Sorted integer indices, shape ``(n,)``; the pole is among them.
    """
    if not (isinstance(punch_radius, (int, float, np.number)) and punch_radius > 0):
        raise ValueError(f"punch_radius={punch_radius!r} must be a positive number")
    dist = np.hypot(mesh.p[0], mesh.p[1])
    return np.nonzero(dist <= punch_radius * (1 + 1e-9))[0]


def _rings(mesh):
    """Distinct vertex radii and the number of vertices at each, shapes ``(n_rings + 1,)``."""
    dist = np.sort(np.hypot(mesh.p[0], mesh.p[1]))
    cut = np.nonzero(np.diff(dist) > 1e-9 * max(1.0, dist[-1]))[0] + 1
    starts = np.concatenate([[0], cut])
    counts = np.diff(np.concatenate([starts, [dist.size]]))
    return dist[starts], counts


def sectors_at(mesh, r) -> int:
    """Number of vertices on the ring whose radius is nearest ``r`` (l_p)."""
    radii, counts = _rings(mesh)
    return int(counts[np.argmin(np.abs(radii - r))])


def mesh_quality(mesh) -> dict:
    """Shape and size statistics of a triangle mesh.

    Returns
    -------
    dict
        ``triangles``, ``vertices``; ``min_angle``, ``max_angle`` (degrees);
        ``max_aspect_ratio``: the largest ratio of longest edge to shortest altitude
        (2/√3 ≈ 1.155 for an equilateral triangle, ≈ b/a for a right triangle with legs
        a << b); ``h_min``, ``h_max``: smallest and largest element diameter (longest edge,
        l_p); ``area``: total area (l_p²).
    """
    x = mesh.p[:, mesh.t]  # (2, 3, nt)
    edges = np.roll(x, -1, axis=1) - x  # edge i from vertex i to i+1
    lengths = np.linalg.norm(edges, axis=0)  # (3, nt)
    e0, e2 = edges[:, 0], edges[:, 2]
    area = 0.5 * np.abs(e0[0] * e2[1] - e0[1] * e2[0])
    # angle at vertex i between edges i (outgoing) and i-1 (incoming, reversed)
    out, inc = edges, -np.roll(edges, 1, axis=1)
    cos = np.sum(out * inc, axis=0) / (lengths * np.roll(lengths, 1, axis=0))
    angles = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    longest = lengths.max(axis=0)
    return {
        "triangles": int(mesh.t.shape[1]),
        "vertices": int(mesh.p.shape[1]),
        "min_angle": float(angles.min()),
        "max_angle": float(angles.max()),
        "max_aspect_ratio": float(np.max(longest ** 2 / (2 * area))),
        "h_min": float(longest.min()),
        "h_max": float(longest.max()),
        "area": float(area.sum()),
    }


# --- files -------------------------------------------------------------------------------------


def mesh_file_name(recipe: PolarMeshRecipe) -> str:
    """Deterministic, human-readable cache file name of a recipe (``.vtu``).

    The name states radius, sector count and fine spacing, then the first 12 hex digits of the
    SHA-256 of the recipe's fields (as sorted JSON) and :data:`MESH_FORMAT_VERSION`.
    """
    fields = dataclasses.asdict(recipe)
    if fields["layout"] == "polar":
        del fields["layout"]  # the default layout keeps the names of the meshes cached before it
    if fields["jitter"] == 0:
        del fields["jitter"], fields["seed"]   # likewise for meshes without jitter
    key = json.dumps({"version": MESH_FORMAT_VERSION, **fields}, sort_keys=True,
                     default=lambda value: value.item())  # numpy scalars
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    punch = "" if recipe.punch_radius is None else f"-punch{recipe.punch_radius:.4g}"
    return (f"{recipe.layout}-R{recipe.radius:.4g}-n{recipe.n_sectors}-hf{recipe.h_fine:.3g}"
            f"{punch}-{digest}.vtu")


def write_mesh(mesh, path) -> Path:
    """Write ``mesh`` to ``path`` through meshio, atomically (temporary file + ``os.replace``).

    The format follows the suffix (``.vtu``, ``.msh``, ``.xdmf``, ...).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=path.suffix) as tmp:
        data = to_meshio(mesh)
        if data.points.shape[1] == 2:  # VTU stores 3D points; from_meshio drops z again
            data.points = np.column_stack([data.points, np.zeros(data.points.shape[0])])
        meshio.write(tmp, data)
    return path


def read_mesh(path) -> skfem.MeshTri:
    """Read a triangle mesh written by :func:`write_mesh` (or any meshio format).

    ``.vtu`` files go to meshio's VTU reader directly: ``meshio.read`` ends the interpreter
    (``sys.exit``) on an unreadable file, the reader raises an exception instead.
    """
    path = Path(path)
    data = meshio.vtu.read(path) if path.suffix == ".vtu" else meshio.read(path)
    return from_meshio(data)


def default_cache_dir() -> Path:
    """``$FEMSHELL_MESH_CACHE`` if set, else ``meshes/cache`` under the working directory."""
    env = os.environ.get("FEMSHELL_MESH_CACHE")
    return Path(env) if env else Path.cwd() / "meshes" / "cache"


def load_or_build(recipe: PolarMeshRecipe, cache_dir=None) -> skfem.MeshTri:
    """The mesh of ``recipe``, read from the cache or built and cached.

    Parameters
    ----------
    recipe : PolarMeshRecipe
    cache_dir : str or pathlib.Path, optional
        Defaults to :func:`default_cache_dir`.  The file is :func:`mesh_file_name`; an
        unreadable file is rebuilt.

    Returns
    -------
    skfem.MeshTri
        Equal, vertex for vertex and triangle for triangle, to ``polar_mesh(recipe)``.
    """
    if not isinstance(recipe, PolarMeshRecipe):
        raise ValueError(f"recipe={recipe!r} must be a PolarMeshRecipe (see recipe_for)")
    path = Path(cache_dir if cache_dir is not None else default_cache_dir())
    path = path / mesh_file_name(recipe)
    if path.exists():
        try:
            return read_mesh(path)
        except Exception:  # a damaged cache entry is rebuilt below
            pass
    mesh = polar_mesh(recipe)
    write_mesh(mesh, path)
    return read_mesh(path)
