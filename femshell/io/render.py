r"""Off-screen pictures of the deformed shell, coloured by the minimum principal stress.

One PNG per saved step of a run's VTK series (``shell.pvd``), in the spirit of the paper's
FIG:Deformeds: the indented region seen from above at an angle, the surface
``z = warp (W - rho^2 / 2)`` (the spherical cap plus its deflection, in the paper's units; with
``curvature=False`` the deflection ``W`` alone), coloured by the minimum principal stress (MPS)
with every tensile value (``MPS >= 0``) grey, so that only the compressed, wrinkled region is in
colour (FIG:Deformeds(e)).

Units and scales
----------------
Paper units stretch the height: ``W = R w / l_p^2`` against ``rho = r / l_p``, so a picture
with ``warp = 1`` multiplies the shell's slopes ``dw/dr`` by ``R / l_p`` (about 19 for the
paper's shell at tau = 188), and a deep indentation then looks like a tower.  By default the
height is scaled so that the surface inside the view is :data:`AUTO_HEIGHT` times the view's
diameter high (the factor used is printed in the picture's corner); pass ``warp`` for one fixed
scale across steps.  The default view radius is ``1.5 x ZONE_OUTER delta^(1/2)``
(``ZONE_OUTER`` = 1.19013), 1.5 times the outer edge of the wrinkled zone for ``delta >> 1``
(:func:`femshell.reference.theory.wrinkled_zone`), or the whole cap if that is smaller.

Rendering
---------
pyvista (VTK) renders off screen; matplotlib (Agg) then composes the picture with its title and
colour bar, so that the typography matches :mod:`femshell.io.figures`.  VTK >= 9.4 wheels pick an
X, EGL or OSMesa window at run time; without a display this module asks for EGL directly
(``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow``, unless already set).  Where no OpenGL
context can be made, :func:`check_rendering` raises a :class:`RuntimeError` that says how to fix
it; nothing ever opens a window.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from femshell.io.export import read_pvd
from femshell.reference.theory import ZONE_OUTER

__all__ = [
    "AUTO_HEIGHT",
    "PAGE_WIDTH",
    "TENSION_COLOR",
    "check_rendering",
    "default_radius",
    "render_run",
    "render_step",
]

#: Colour of tensile values (``MPS >= 0``), as in FIG:Deformeds(e).
TENSION_COLOR = "#bdbdbd"

#: With ``warp=None`` the height is scaled to this fraction of the view's diameter.
AUTO_HEIGHT = 0.3

#: Width in inches of the page the picture is composed on (fonts are sized against it).
PAGE_WIDTH = 8.0

#: Fields coloured as stresses (tension grey, compression in colour) by default.
_STRESS_PREFIXES = ("mps", "sigma")

_HOW_TO_FIX = (
    "femshell renders off screen through VTK and needs an OpenGL context without a display: "
    "install the EGL or OSMesa libraries (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri, "
    "or libosmesa6), or run under a virtual display (apt-get install xvfb, then "
    "`xvfb-run femshell ...`), or install VTK's OSMesa wheel "
    "(pip install --extra-index-url https://wheels.vtk.org vtk-osmesa).")

_checked: dict[str, object] = {}


def _pyvista():
    """Import pyvista for off-screen use, or raise a RuntimeError saying how to get it."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        import pyvista as pv
    except Exception as exc:  # ImportError, or a broken VTK shared library
        raise RuntimeError(f"pyvista cannot be imported ({exc}); install it with "
                           "`pip install pyvista` to render the shell.") from exc
    pv.OFF_SCREEN = True
    return pv


def check_rendering() -> None:
    """Make sure VTK can render off screen here; raise :class:`RuntimeError` if not.

    Renders one triangle into a 64 x 64 image once per process and checks that the picture is
    not blank.  The error message says what is missing and how to install it.
    """
    if "error" in _checked:
        raise RuntimeError(_checked["error"])
    if _checked.get("ok"):
        return
    try:
        pv = _pyvista()
        import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (registers the OpenGL windows)
        from vtkmodules.vtkRenderingCore import vtkRenderWindow

        window = vtkRenderWindow()
        kind = type(window).__name__
        if hasattr(window, "SupportsOpenGL") and not window.SupportsOpenGL():
            raise RuntimeError(f"VTK's {kind} reports no OpenGL support")
        window.Finalize()
        plotter = pv.Plotter(off_screen=True, window_size=(64, 64))
        try:
            plotter.set_background("white")
            triangle = pv.Triangle([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
            plotter.add_mesh(triangle, color="black")
            image = plotter.screenshot(None, return_img=True)
        finally:
            plotter.close()
        if image is None or np.asarray(image).std() < 1.0:
            raise RuntimeError(f"VTK's {kind} rendered a blank image")
    except RuntimeError as exc:
        if "pyvista cannot be imported" in str(exc):
            _checked["error"] = str(exc)
        else:
            _checked["error"] = f"off-screen rendering is not possible here: {exc}. {_HOW_TO_FIX}"
        raise RuntimeError(_checked["error"]) from exc
    except Exception as exc:  # VTK raises plain Exceptions from its C++ side
        _checked["error"] = (f"off-screen rendering is not possible here: {type(exc).__name__}: "
                             f"{exc}. {_HOW_TO_FIX}")
        raise RuntimeError(_checked["error"]) from exc
    _checked["ok"] = True


def default_radius(delta: float, cap_radius: float | None = None) -> float:
    """View radius: 1.5 x the wrinkled zone's outer edge ``ZONE_OUTER delta^(1/2)``, at most
    the cap.

    Parameters
    ----------
    delta : float
        Dimensionless indentation depth; ``<= 0`` (an inflated, unindented shell) views the
        whole cap.
    cap_radius : float, optional
        Cap radius ``L / l_p``; ``None`` for an unbounded view.

    Returns
    -------
    float
        Radius in units of ``l_p``.
    """
    cap = np.inf if cap_radius is None else float(cap_radius)
    if not delta > 0:
        if not np.isfinite(cap):
            raise ValueError("an unindented step (delta <= 0) needs cap_radius to set the view")
        return cap
    return float(min(1.5 * ZONE_OUTER * np.sqrt(delta), cap))


def _run_parameters(run_dir: Path) -> dict:
    summary = run_dir / "summary.json"
    if not summary.exists():
        return {}
    try:
        return dict(json.loads(summary.read_text(encoding="utf-8")).get("parameters") or {})
    except (ValueError, AttributeError):
        return {}


def _title(tau, delta):
    parts = []
    if tau is not None:
        parts.append(rf"$\tau = {tau:g}$")
    if delta is not None:
        parts.append(rf"$\delta = {delta:.4g}$")
    return ",  ".join(parts)


def _field_label(field):
    if field.startswith("mps"):
        fiber = field[4:]
        sub = r"\min" if not fiber else rf"\min,\,\mathrm{{{fiber}}}"
        return rf"$\sigma^{{(p)}}_{{{sub}}} \; / \; pR$"
    labels = {"W": r"$W$", "sigma_rr": r"$\sigma_{\rho\rho} \; / \; pR$",
              "sigma_tt": r"$\sigma_{\theta\theta} \; / \; pR$"}
    return labels.get(field, field)


def _crop(image, background, pad=12):
    """Crop the uniform background margins of an RGB image, keeping ``pad`` pixels."""
    diff = np.abs(image.astype(int) - np.asarray(background, dtype=int)[None, None, :]).sum(axis=2)
    rows = np.nonzero(diff.max(axis=1) > 8)[0]
    cols = np.nonzero(diff.max(axis=0) > 8)[0]
    if rows.size == 0 or cols.size == 0:
        return image
    r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, image.shape[0])
    c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, image.shape[1])
    return image[r0:r1, c0:c1]


def render_step(vtu_path, png_path, field: str = "mps", warp: float | None = None,
                radius: float | None = None, delta: float | None = None,
                tau: float | None = None, cap_radius: float | None = None,
                curvature: bool = True, cmap: str = "viridis",
                clim: tuple[float, float] | None = None, tension_grey: bool | None = None,
                elevation: float = 40.0, azimuth: float = -60.0,
                window_size: tuple[int, int] = (1200, 900)) -> Path:
    r"""Render one saved step: the deformed shell coloured by ``field``, written as a PNG.

    Parameters
    ----------
    vtu_path : path
        A ``.vtu`` of the series: planform points ``(x, y, 0)`` in ``l_p``, point data ``W`` and
        ``field``.
    png_path : path
        Output file (its folder is created).
    field : str
        Scalar point field to colour by; default the minimum principal stress ``mps`` (also
        ``mps_mid``, ``mps_top``, ``mps_bottom``, ``sigma_rr``, ``sigma_tt``, ``W``, ...).
    warp : float, optional
        Height scale: ``z = warp (W - rho^2 / 2)`` in paper units (module docstring); default
        such that the surface inside the view is :data:`AUTO_HEIGHT` (0.3) times the view's
        diameter high.
    radius : float, optional
        View radius in ``l_p``; cells beyond it are clipped away.  Default
        :func:`default_radius` of ``delta`` (the whole mesh if ``delta`` is not given).
    delta, tau : float, optional
        Indentation depth and pressure of the step, for the title and the default radius.
    cap_radius : float, optional
        ``L / l_p``; default the mesh's largest radius.
    curvature : bool
        Add the spherical cap ``-rho^2 / 2`` to ``W`` (True: the shell as it looks; False: the
        deflection alone, flatter, which shows the dimple and the wrinkles more plainly).
    cmap : str
        Matplotlib colormap for the compressive range.
    clim : (float, float), optional
        Colour range; default, for stress fields, ``(P1, 0)`` with ``P1`` the 1st percentile of
        the field inside the view (robust against the stress concentration at the indenter;
        the minimum if fewer than 1 % of the points are compressed; a note instead of a colour
        bar if none is), otherwise the field's range inside the view.
    tension_grey : bool, optional
        Show values above the colour range (``>= 0`` by default) in :data:`TENSION_COLOR`;
        default True for stress fields (names starting with ``mps`` or ``sigma``).
    elevation, azimuth : float
        Camera angles in degrees: elevation above the planform (90: straight from above, the
        planform colour map of FIG:Deformeds(e)), azimuth about the axis.
    window_size : (int, int)
        Render size in pixels (width, height); the PNG has the same size.  The picture is laid
        out on a page :data:`PAGE_WIDTH` inches wide, at ``width / PAGE_WIDTH`` dpi (150 for
        the default 1200 pixels), so a smaller window is the same picture, smaller.

    Returns
    -------
    Path
        ``png_path``.
    """
    check_rendering()
    pv = _pyvista()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vtu_path, png_path = Path(vtu_path), Path(png_path)
    grid = _read_scalar_field(pv, vtu_path, field)
    rho = np.hypot(grid.points[:, 0], grid.points[:, 1])
    if cap_radius is None:
        cap_radius = float(rho.max())
    if radius is None:
        radius = default_radius(delta, cap_radius) if delta is not None else float(rho.max())
    grid.point_data["rho"] = rho
    surface, warp = _warped_view(grid, vtu_path, radius, curvature, warp)

    shown = np.asarray(surface.point_data[field], dtype=float)
    stress = field.startswith(_STRESS_PREFIXES)
    if tension_grey is None:
        tension_grey = stress
    compressed = bool(np.any(shown < 0))
    if clim is None:
        clim = _default_colour_range(shown, stress, compressed)
    colormap = plt.get_cmap(cmap)
    if tension_grey:
        colormap = colormap.with_extremes(over=TENSION_COLOR)

    image = _screenshot(pv, surface, field, colormap, clim, tension_grey, elevation, azimuth,
                        window_size)
    note = (f"radius {radius:.3g} $l_p$, height x{warp:.3g}"
            + (", cap shape included" if curvature else ", deflection only"))
    _compose_picture(image, png_path, window_size, _title(tau, delta) or vtu_path.stem, field,
                     colormap, clim, tension_grey, stress and not compressed, note)
    return png_path


def _read_scalar_field(pv, vtu_path, field):
    """The ``.vtu`` at ``vtu_path`` as a pyvista grid, checked to carry ``W`` and the scalar
    point field ``field`` (``ValueError`` naming the fields it has otherwise)."""
    grid = pv.read(str(vtu_path))
    if "W" not in grid.point_data:
        raise ValueError(f"{vtu_path} has no point field 'W' (deflection) to warp by; fields: "
                         f"{sorted(grid.point_data.keys())}")
    if field not in grid.point_data:
        raise ValueError(f"{vtu_path} has no point field {field!r}; choose one of "
                         f"{sorted(grid.point_data.keys())}")
    values = np.asarray(grid.point_data[field])
    if values.ndim != 1:
        raise ValueError(f"field {field!r} has shape {values.shape}; render a scalar field "
                         "(e.g. 'mps', 'W', 'sigma_tt')")
    return grid


def _warped_view(grid, vtu_path, radius, curvature, warp):
    """The surface of the cells within ``radius`` (``l_p``; point data ``rho`` set), lifted to
    ``z = warp (W - rho^2 / 2)`` (without the cap term if not ``curvature``), with normals.

    ``warp`` None: :data:`AUTO_HEIGHT` times the view's diameter over the height range.
    Returns ``(surface, warp)``.
    """
    view = grid.clip_scalar(scalars="rho", value=float(radius), invert=True)
    if view.n_cells == 0:
        raise ValueError(f"no cell of {vtu_path} lies within radius {radius:g}")
    surface = view.extract_surface(algorithm=None)
    r = surface.point_data["rho"]
    z = np.asarray(surface.point_data["W"], dtype=float)
    if curvature:
        z = z - 0.5 * r ** 2
    if warp is None:
        extent = float(np.ptp(z))
        warp = AUTO_HEIGHT * 2.0 * radius / extent if extent > 0 else 1.0
    points = surface.points.copy()
    points[:, 2] = warp * z
    surface.points = points
    surface = surface.compute_normals(auto_orient_normals=True, split_vertices=False)
    return surface, warp


def _default_colour_range(shown, stress, compressed):
    """Colour range of the values ``shown``: for a stress, ``(P1, 0)`` with ``P1`` the 1st
    percentile (robust against the indenter's stress concentration; the minimum if that is not
    compressive); otherwise the values' range (widened to 1 if constant)."""
    if stress:
        low = float(np.percentile(shown, 1.0))
        if not low < 0:  # a few compressed points only, or none: their own minimum
            low = float(shown.min()) if compressed else -1.0
        return (low, 0.0)
    clim = (float(shown.min()), float(shown.max()))
    if clim[1] <= clim[0]:
        clim = (clim[0] - 0.5, clim[0] + 0.5)
    return clim


def _screenshot(pv, surface, field, colormap, clim, tension_grey, elevation, azimuth,
                window_size):
    """Off-screen picture of ``surface`` coloured by ``field``, seen from ``elevation`` and
    ``azimuth`` (degrees), as an RGB array cropped to the shell."""
    background = (255, 255, 255)
    plotter = pv.Plotter(off_screen=True, window_size=tuple(int(s) for s in window_size))
    try:
        plotter.set_background("white")
        plotter.add_mesh(surface, scalars=field, cmap=colormap, clim=clim,
                         above_color=TENSION_COLOR if tension_grey else None,
                         show_scalar_bar=False, smooth_shading=True, specular=0.0,
                         diffuse=0.8, ambient=0.25)
        el, az = np.radians(elevation), np.radians(azimuth)
        direction = (np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el))
        top = abs(elevation) > 89.0  # looking down the axis: the view's up is +y
        plotter.view_vector(direction, viewup=(0.0, 1.0, 0.0) if top else (0.0, 0.0, 1.0))
        plotter.reset_camera()
        plotter.camera.zoom(1.25)
        image = np.asarray(plotter.screenshot(None, return_img=True))
    finally:
        plotter.close()
    return _crop(image[..., :3], background)


def _compose_picture(image, png_path, window_size, title, field, colormap, clim, tension_grey,
                     all_tensile, note):
    """Lay out ``image`` with ``title``, a colour bar of ``field`` (or, where ``all_tensile``
    and ``tension_grey``, a note that it is tensile everywhere) and the scale ``note``, on a
    page :data:`PAGE_WIDTH` inches wide; write it to ``png_path`` (its folder created)."""
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable

    width, height = window_size
    dpi = width / PAGE_WIDTH  # same layout and relative font sizes at every window size
    fig = plt.figure(figsize=(PAGE_WIDTH, PAGE_WIDTH * height / width), dpi=dpi)
    try:
        ax = fig.add_axes((0.01, 0.02, 0.81, 0.88))
        ax.imshow(image, interpolation="antialiased")
        ax.set_axis_off()
        fig.suptitle(title, y=0.97, fontsize=13)
        if tension_grey and all_tensile:
            fig.text(0.91, 0.5, f"{_field_label(field)}\n" + r"$\geq 0$ everywhere" + "\n(grey)",
                     ha="center", va="center", fontsize=9, linespacing=1.6,
                     bbox=dict(boxstyle="round", fc=TENSION_COLOR, ec="0.6"))
        else:
            cax = fig.add_axes((0.845, 0.18, 0.025, 0.6))
            mappable = ScalarMappable(norm=mcolors.Normalize(*clim), cmap=colormap)
            bar = fig.colorbar(mappable, cax=cax, extend="max" if tension_grey else "neither")
            bar.set_label(_field_label(field))
            if tension_grey:
                cax.text(0.5, 1.07, r"$\geq 0$", transform=cax.transAxes, ha="center",
                         va="bottom", fontsize=9, color="0.35")
        fig.text(0.01, 0.01, note, fontsize=7, color="0.4")
        png_path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(png_path, dpi=dpi)
    finally:
        plt.close(fig)


def render_run(run_dir, out_dir=None, field: str = "mps", warp: float | None = None,
               radius: float | None = None, steps=None, **options) -> list[Path]:
    """Render every saved step of a run folder's VTK series (``shell.pvd``).

    Parameters
    ----------
    run_dir : path
        A run folder with ``shell.pvd`` and its ``.vtu`` files; ``summary.json`` (if present)
        gives ``tau`` and ``cap_radius`` for the titles and the view.
    out_dir : path, optional
        Where the PNGs go; default ``run_dir / "renders"``.
    field : str
        Scalar point field to colour by (:func:`render_step`); default ``mps``.
    warp : float, optional
        Height scale (:func:`render_step`); default automatic, per step.
    radius : float, optional
        One view radius for every step; default per step, :func:`default_radius` of its delta.
    steps : iterable of int, optional
        Indices into the series to render (negative from the end); default all.
    **options
        Passed to :func:`render_step` (``curvature``, ``cmap``, ``clim``, ``elevation``,
        ``azimuth``, ``window_size``, ...).

    Returns
    -------
    list of Path
        One PNG per rendered step, ``<field>_<index>.png`` (index into ``shell.pvd``).

    Raises
    ------
    FileNotFoundError
        If the folder has no ``shell.pvd``.
    RuntimeError
        If off-screen rendering is not possible here (:func:`check_rendering`).
    """
    run_dir = Path(run_dir)
    pvd = run_dir / "shell.pvd"
    if not pvd.exists():
        raise FileNotFoundError(f"{run_dir} has no shell.pvd: run the scene with "
                                "[outputs] vtk = true to write the VTK series")
    entries = read_pvd(pvd)
    out_dir = Path(out_dir) if out_dir is not None else run_dir / "renders"
    parameters = _run_parameters(run_dir)
    tau = parameters.get("tau")
    cap_radius = parameters.get("cap_radius")
    indices = range(len(entries)) if steps is None else \
        sorted({int(i) % len(entries) for i in steps})
    check_rendering()
    written = []
    for i in indices:
        delta, fname = entries[i]
        written.append(render_step(
            run_dir / fname, out_dir / f"{field}_{i:05d}.png", field=field, warp=warp,
            radius=radius, delta=delta, tau=tau, cap_radius=cap_radius, **options))
    return written
