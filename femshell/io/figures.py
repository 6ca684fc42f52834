r"""The paper's figures, drawn with matplotlib (Agg) from arrays or from a run folder.

Each ``plot_*`` function takes plain data, draws into a new figure (or into the axes passed) and
returns the :class:`matplotlib.figure.Figure`; :func:`figures_for_run` reads a run folder and
writes every figure its contents allow.  Nothing opens a window.

==================================  ===========================================================
function                            paper figure
==================================  ===========================================================
:func:`plot_mps_rings`              FIG:Deformeds(f): MPS against the angle on four rings
:func:`plot_wave_number_profiles`   FIG:MinPrincipal: ``m(rho)`` per ``delta``, with eqn:radialM
:func:`plot_normalized`             FIG:normalization: ``m (t / delta_dim)^(1/2)`` against ``xi``
:func:`plot_wave_number_scaling`    FIG:all_scaling(a): ``m`` against ``delta`` at the edge,
                                    fixed ``xi`` and fixed ``rho``
:func:`plot_force_indentation`      force against indentation depth (``steps.csv``)
==================================  ===========================================================

Symbols are the paper's, dimensionless: ``rho = r / l_p``, ``delta`` the indentation depth
(the paper's tilde-delta), ``tau`` the pressure, stresses in units of ``p R``, the force in units
of ``p l_p^2``, ``xi = rho / delta^(1/2)``.

Wave-number data
----------------
A *rows* argument holds the rings of one saved step, as written to ``wrinkles.csv``: a mapping
with arrays ``rho`` and ``m`` and optionally ``m_err`` and ``wrinkled`` (0/1 or bool), or a
tuple ``(rho, m)`` or ``(rho, m, m_err)``.  Only wrinkled rings (``wrinkled`` true, or ``m > 0``
without that column) are plotted; a step without any is skipped, and a figure without any data
says so in its middle instead of failing.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from femshell.reference import theory  # noqa: E402

__all__ = [
    "DPI",
    "figures_for_run",
    "plot_force_indentation",
    "plot_mps_rings",
    "plot_normalized",
    "plot_ring_spectra",
    "plot_wave_number_profiles",
    "plot_wave_number_scaling",
    "read_steps",
    "read_wrinkles",
    "save_figure",
]

#: Resolution of the PNGs written by :func:`figures_for_run`.
DPI = 150

_MARKERS = ("o", "D", "s", "^", "v", "P", "X", "h", "<", ">")
_NO_DATA = "no wrinkled rings"


# --- data ----------------------------------------------------------------------------------

def _truth(values):
    out = []
    for v in values:
        s = str(v).strip().lower()
        out.append(s in ("1", "1.0", "true", "yes"))
    return np.array(out, dtype=bool)


def _wrinkled_rows(rows):
    """``(rho, m, m_err)`` of the wrinkled rings of ``rows`` (module docstring), sorted by rho."""
    if isinstance(rows, dict):
        rho = np.asarray(rows["rho"], dtype=float)
        m = np.asarray(rows["m"], dtype=float)
        err = np.asarray(rows["m_err"], dtype=float) if "m_err" in rows else np.zeros_like(m)
        if "wrinkled" in rows:
            w = rows["wrinkled"]
            keep = np.asarray(w, dtype=bool) if np.asarray(w).dtype != object else _truth(w)
        else:
            keep = m > 0
    else:
        rows = tuple(rows)
        if len(rows) not in (2, 3):
            raise ValueError("rows must be a mapping with 'rho' and 'm' (and optionally 'm_err', "
                             f"'wrinkled') or a tuple (rho, m[, m_err]), got {len(rows)} items")
        rho = np.asarray(rows[0], dtype=float)
        m = np.asarray(rows[1], dtype=float)
        err = np.asarray(rows[2], dtype=float) if len(rows) == 3 else np.zeros_like(m)
        keep = m > 0
    if not (rho.shape == m.shape == err.shape == keep.shape) or rho.ndim != 1:
        raise ValueError(f"rho, m, m_err and wrinkled must be 1D arrays of one length, got shapes "
                         f"{rho.shape}, {m.shape}, {err.shape}, {keep.shape}")
    keep &= np.isfinite(rho) & np.isfinite(m) & (m > 0)
    order = np.argsort(rho[keep])
    return rho[keep][order], m[keep][order], err[keep][order]


def read_wrinkles(path) -> dict[float, dict[str, np.ndarray]]:
    """Read ``wrinkles.csv`` into ``{delta: {column: array}}`` (one entry per saved step).

    Parameters
    ----------
    path : path
        A CSV with at least the columns ``delta``, ``rho``, ``m``; ``wrinkled`` (0/1 or
        True/False) becomes a bool array, every other column a float array.

    Returns
    -------
    dict
        Keyed by ``delta`` in increasing order; the rows of each step in file order.
    """
    with open(path, newline="", encoding="utf-8") as handle:
        records = list(csv.DictReader(handle))
    if records and not {"delta", "rho", "m"} <= set(records[0]):
        raise ValueError(f"{path} must have the columns delta, rho, m; it has "
                         f"{sorted(records[0])}")
    steps: dict[float, list[dict]] = {}
    for record in records:
        steps.setdefault(float(record["delta"]), []).append(record)
    out = {}
    for delta in sorted(steps):
        block = steps[delta]
        columns = {}
        for name in block[0]:
            if name == "delta":
                continue
            values = [r[name] for r in block]
            if name == "wrinkled":
                columns[name] = _truth(values)
            else:
                try:
                    columns[name] = np.array([float(v) if v not in ("", None) else np.nan
                                              for v in values])
                except ValueError:
                    columns[name] = np.array(values, dtype=object)
        out[delta] = columns
    return out


def read_steps(path) -> dict[str, np.ndarray]:
    """Read ``steps.csv`` into ``{column: array}``; ``stage`` stays text, the rest float."""
    with open(path, newline="", encoding="utf-8") as handle:
        records = list(csv.DictReader(handle))
    columns = {}
    for name in (records[0] if records else {}):
        values = [r[name] for r in records]
        if name == "stage":
            columns[name] = np.array(values, dtype=str)
            continue
        try:
            columns[name] = np.array([float(v) if v not in ("", None) else np.nan
                                      for v in values])
        except ValueError:
            columns[name] = np.array(values, dtype=str)
    return columns


def save_figure(fig, path, dpi: int = DPI) -> Path:
    """Save ``fig`` as ``path`` (folder created) at ``dpi`` and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def _axes(ax, figsize=(6.4, 4.8)):
    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    return fig, ax


def _no_data(ax, text=_NO_DATA):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4",
            fontsize=11, bbox=dict(boxstyle="round", fc="white", ec="0.7"))


def _delta_label(delta):
    return rf"$\delta = {delta:.4g}$"


# --- FIG:Deformeds(f) ----------------------------------------------------------------------

def plot_mps_rings(theta, rings_values, radii, counts=None, delta=None, tau=None, axes=None,
                   ylabel=r"$\sigma^{(p)}_{\min} \, / \, pR$"):
    r"""Minimum principal stress against the angle on a few rings (FIG:Deformeds(f)).

    One panel per ring, sharing the angle axis, the outermost ring on top; the zero level is
    drawn, compression shaded.

    Parameters
    ----------
    theta : array_like
        Angles in radians, shape ``(n_theta,)`` (e.g. :func:`femshell.post.wrinkle_count.ring_angles`).
    rings_values : array_like
        Field on the rings, shape ``(n_rings, n_theta)``
        (:func:`femshell.post.wrinkle_count.sample_rings`), units of ``p R``.
    radii : array_like
        Ring radii ``rho``, shape ``(n_rings,)``.
    counts : array_like, optional
        Wave number counted on each ring, shown in its panel.
    delta, tau : float, optional
        For the title.
    axes : sequence of Axes, optional
        One per ring (outermost first); default a new figure.
    ylabel : str
        Label of the stress axis.

    Returns
    -------
    matplotlib.figure.Figure
    """
    theta = np.asarray(theta, dtype=float)
    values = np.atleast_2d(np.asarray(rings_values, dtype=float))
    radii = np.atleast_1d(np.asarray(radii, dtype=float))
    if values.shape != (radii.size, theta.size):
        raise ValueError(f"rings_values must have shape (n_rings, n_theta) = ({radii.size}, "
                         f"{theta.size}), got {values.shape}")
    n = radii.size
    if n == 0:
        fig, ax = _axes(None)
        _no_data(ax, "no rings")
        return fig
    order = np.argsort(radii)[::-1]
    if axes is None:
        fig, axes = plt.subplots(n, 1, sharex=True, figsize=(6.4, 1.2 + 1.1 * n),
                                 layout="constrained", squeeze=False)
        axes = axes[:, 0]
    else:
        axes = list(axes)
        if len(axes) != n:
            raise ValueError(f"axes must hold one Axes per ring ({n}), got {len(axes)}")
        fig = axes[0].figure
    degrees = np.degrees(theta)
    colors = plt.get_cmap("viridis")(np.linspace(0.85, 0.1, n))
    for k, (ax, i) in enumerate(zip(axes, order)):
        ax.plot(degrees, values[i], color=colors[k], lw=1.0)
        ax.fill_between(degrees, values[i], 0.0, where=values[i] < 0, color=colors[k],
                        alpha=0.2, lw=0)
        ax.axhline(0.0, color="0.5", lw=0.6, ls="--")
        text = rf"$\rho = {radii[i]:.3g}$"
        if counts is not None:
            text += rf",  $m = {int(np.asarray(counts)[i])}$"
        ax.set_title(text, loc="right", fontsize=9, pad=2)
        ax.set_xlim(0.0, 360.0)
        ax.tick_params(labelsize=8)
    axes[-1].set_xticks(np.arange(0, 361, 45))
    axes[-1].set_xlabel(r"$\theta$ (degrees)")
    fig.supylabel(ylabel)
    title = ",  ".join(p for p in (rf"$\tau = {tau:g}$" if tau is not None else "",
                                  _delta_label(delta) if delta is not None else "") if p)
    if title:
        fig.suptitle(title)
    return fig


# --- FIG:MinPrincipal ----------------------------------------------------------------------

def plot_wave_number_profiles(rows_by_delta, tau, m_nt=None, theory_curves=True, ax=None,
                               m_nt_label=None):
    r"""Wave number against radius, one marker set per indentation depth (FIG:MinPrincipal).

    Dashed in the same colour: the far-from-threshold prediction eqn:radialM,
    ``m = tau^(1/2) rho (9.242 rho^2 / delta + 0.329 delta^(1/2) / rho^3)^(1/4)``, over the
    wrinkled zone ``1.17 delta^(-1/2) <= rho <= 1.19 delta^(1/2)``, for each depth that has
    wrinkled rings or lies beyond the membrane threshold ``delta_c^inf = 2.52``.

    Parameters
    ----------
    rows_by_delta : mapping
        ``{delta: rows}`` (module docstring).
    tau : float
        Dimensionless pressure of the run.
    m_nt : float, optional
        Near-threshold wave number at onset, drawn as a horizontal dash-dotted line (the paper:
        ``m_NT(188) = 18``).
    m_nt_label : str, optional
        Legend text of that line (default ``NT: m_NT``; a run's figures say ``2D onset: m_c``
        when the line is the run's own detected onset).
    theory_curves : bool
        Draw eqn:radialM.
    ax : Axes, optional
        Default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _axes(ax)
    steps = sorted(((float(d), rows) for d, rows in rows_by_delta.items()), key=lambda s: s[0])
    colors = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(steps), 1)))
    any_data = with_data = False
    rho_max = 0.0
    for k, (delta, rows) in enumerate(steps):
        rho, m, err = _wrinkled_rows(rows)
        color = colors[k]
        if rho.size:
            any_data = True
            rho_max = max(rho_max, rho.max())
            ax.errorbar(rho, m, yerr=err if np.any(err > 0) else None, ls="none",
                        marker=_MARKERS[k % len(_MARKERS)], ms=5, mfc="none", mec=color,
                        ecolor=color, elinewidth=0.6, capsize=0, label=_delta_label(delta))
        if theory_curves and delta > 0 and (rho.size or delta > theory.DELTA_C_INF):
            inner, outer = theory.wrinkled_zone(delta)
            if inner < outer:
                r = np.linspace(inner, outer, 200)
                ax.plot(r, theory.radial_wave_number(r, tau, delta), ls="--", color=color,
                        lw=1.2, label=None if rho.size else _delta_label(delta) + " (FT theory)")
                rho_max = max(rho_max, outer)
                with_data = with_data or bool(rho.size)
    if with_data:
        ax.plot([], [], ls="--", color="0.3", lw=1.2, label="FT theory, eqn. radialM")
    if m_nt is not None:
        label = m_nt_label or r"NT: $m_{NT}$"
        ax.axhline(m_nt, ls="-.", color="k", lw=1.0, label=rf"{label} $= {m_nt:g}$")
    if not any_data:
        _no_data(ax)
    ax.set_xlabel(r"$\rho = r / \ell_p$")
    ax.set_ylabel(r"wave number $m$")
    ax.set_title(rf"$\tau = {tau:g}$")
    ax.set_xlim(0.0, 1.05 * rho_max if rho_max > 0 else None)
    ax.set_ylim(bottom=0.0)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, frameon=False)
    return fig


def plot_ring_spectra(spectrum, rows=None, tau=None, floor=1e-30):
    r"""Azimuthal power of the MPS and of ``W - <W>`` over radius and wave number, one saved depth.

    Two heat maps of ``log10`` power (``rho`` across, ``m`` up), the counted ``m(rho)`` of
    ``wrinkles.csv`` over the MPS map and the FT prediction eqn:radialM (dashed) where the depth
    is past the membrane threshold.  Why: the count says which m wins on a ring, the map says by
    how much, and shows the mesh's imprint (rows at its rotation order) before the onset.

    Parameters
    ----------
    spectrum : mapping
        One depth of :func:`femshell.io.spectra.read_spectra`.
    rows : mapping, optional
        That depth's rows of ``wrinkles.csv`` (module docstring).
    tau : float, optional
        Dimensionless pressure, for the FT curve.
    floor : float
        Power drawn at ``log10(floor)`` where it is smaller (round-off of a unit field ~1e-32).

    Returns
    -------
    matplotlib.figure.Figure
    """
    delta = float(spectrum["delta"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained", sharey=True)
    for ax, key, title in ((axes[0], "mps", "MPS"), (axes[1], "w", r"$W - \langle W\rangle$")):
        power = np.asarray(spectrum[f"{key}_power"], dtype=float)
        rho = np.asarray(spectrum[f"{key}_rho"], dtype=float)
        m = np.arange(power.shape[1])
        shown = np.log10(np.maximum(np.nan_to_num(power[:, 1:], nan=floor), floor))
        mesh = ax.pcolormesh(rho, m[1:], shown.T, shading="nearest", cmap="magma")
        fig.colorbar(mesh, ax=ax, label=r"$\log_{10}$ power")
        ax.set_xlabel(r"$\rho = r / \ell_p$")
        ax.set_title(f"{title}, {_delta_label(delta)}")
    if rows is not None:
        r, counted, _ = _wrinkled_rows(rows)
        if r.size:
            axes[0].plot(r, counted, "o", ms=3, mfc="none", mec="c", label="counted m")
    if tau is not None and delta > theory.DELTA_C_INF:
        inner, outer = theory.wrinkled_zone(delta)
        if inner < outer:
            r = np.linspace(inner, outer, 200)
            axes[0].plot(r, theory.radial_wave_number(r, tau, delta), "w--", lw=1.0,
                         label="FT theory, eqn. radialM")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8, loc="upper left")
    axes[0].set_ylabel("wave number $m$")
    return fig


# --- FIG:normalization ---------------------------------------------------------------------

def plot_normalized(rows_by_case, nu=0.3, inset=True, ax=None):
    r"""Wave numbers in the universal normalization EQ:FFT_normalization (FIG:normalization).

    Main axes: ``m (t / delta_dim)^(1/2) = m [12 (1 - nu^2)]^(1/4) / (tau delta)^(1/2)`` against
    ``xi = rho / delta^(1/2)``, with the universal curve
    ``1.743 [12 (1 - nu^2)]^(1/4) xi^(3/2)`` (solid grey, up to the zone's edge ``xi = 1.19``);
    inset: the raw ``m`` against ``rho``.

    Parameters
    ----------
    rows_by_case : mapping
        ``{(tau, delta): rows}`` (module docstring), one entry per run and saved step.
    nu : float
        Poisson ratio.
    inset : bool
        Draw the raw data in an inset (upper left).
    ax : Axes, optional
        Default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _axes(ax)
    cases = sorted((float(t), float(d)) for t, d in rows_by_case)
    lookup = {(float(t), float(d)): rows for (t, d), rows in rows_by_case.items()}
    taus = sorted({t for t, _ in cases})
    colors = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(cases), 1)))
    xi = np.linspace(0.0, theory.ZONE_OUTER, 200)
    ax.plot(xi, theory.normalized_wave_number(xi, nu), color="0.6", lw=2.5, zorder=1,
            label=rf"$1.743\,[12(1-\nu^2)]^{{1/4}}\,\xi^{{3/2}}$")
    raw = ax.inset_axes((0.08, 0.56, 0.36, 0.38)) if inset else None
    any_data = False
    for k, (tau, delta) in enumerate(cases):
        rho, m, _ = _wrinkled_rows(lookup[(tau, delta)])
        if not rho.size:
            continue
        any_data = True
        label = (rf"$\tau = {tau:g}$, " if len(taus) > 1 else "") + _delta_label(delta)
        marker = _MARKERS[k % len(_MARKERS)]
        ax.plot(rho / np.sqrt(delta), theory.normalize_wave_number(m, tau, delta, nu),
                ls="none", marker=marker, ms=5, mfc="none", mec=colors[k], label=label, zorder=2)
        if raw is not None:
            raw.plot(rho, m, ls="none", marker=marker, ms=3, mfc="none", mec=colors[k])
    if not any_data:
        _no_data(ax)
    ax.axvline(theory.ZONE_OUTER, color="0.75", lw=0.8, ls=":")
    ax.set_xlabel(r"$\xi = \rho / \delta^{1/2}$")
    ax.set_ylabel(r"$m\,(t / \delta_{\mathrm{dim}})^{1/2}$")
    if len(taus) == 1:
        ax.set_title(rf"$\tau = {taus[0]:g}$,  $\nu = {nu:g}$")
    else:
        ax.set_title(rf"$\nu = {nu:g}$")
    ax.set_xlim(0.0, 1.1 * theory.ZONE_OUTER)
    ax.set_ylim(bottom=0.0)
    if raw is not None:
        raw.set_xlabel(r"$\rho$", fontsize=8, labelpad=1)
        raw.set_ylabel(r"$m$", fontsize=8, labelpad=1)
        raw.tick_params(labelsize=7)
        raw.set_ylim(bottom=0.0)
        raw.set_xlim(left=0.0)
    ax.legend(fontsize=8, frameon=False, loc="lower right")
    return fig


# --- FIG:all_scaling(a) --------------------------------------------------------------------

def _interpolate(rho, m, at):
    if rho.size < 2 or not rho[0] <= at <= rho[-1]:
        return np.nan
    return float(np.interp(at, rho, m))


def plot_wave_number_scaling(rows_by_delta, tau, xi=0.8, rho=None, ax=None):
    r"""Wave number against indentation depth at three kinds of position (FIG:all_scaling(a)).

    Points from the data, lines the far-from-threshold laws (TAB:m_FFT_scaling):

    * outer edge of the wrinkled rings, ``m_edge = TABLE_EDGE tau^(1/2) delta^(1/2)`` (solid);
    * fixed universal position ``xi``: ``m = 1.743 tau^(1/2) delta^(1/2) xi^(3/2)`` (dashed);
    * fixed radius ``rho``: ``m = 1.73 tau^(1/2) delta^(-1/4) rho^(3/2)`` (dotted).

    Values at fixed ``xi`` or ``rho`` are interpolated linearly between wrinkled rings (none
    where the position lies outside them).

    Parameters
    ----------
    rows_by_delta : mapping
        ``{delta: rows}`` (module docstring).
    tau : float
        Dimensionless pressure.
    xi : float
        Universal position ``rho / delta^(1/2)``.
    rho : float, optional
        Fixed radius; default 0.8 of the smallest outer wrinkled radius among the steps.
    ax : Axes, optional
        Default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _axes(ax)
    deltas, edge, at_xi, data = [], [], [], {}
    for delta, rows in sorted(((float(d), rows) for d, rows in rows_by_delta.items()),
                              key=lambda s: s[0]):
        r, m, _ = _wrinkled_rows(rows)
        if r.size:
            data[delta] = (r, m)
    if rho is None and data:
        rho = 0.8 * min(r[-1] for r, _ in data.values())
    at_rho = []
    for delta, (r, m) in data.items():
        deltas.append(delta)
        edge.append(m[-1])
        at_xi.append(_interpolate(r, m, xi * np.sqrt(delta)))
        at_rho.append(_interpolate(r, m, rho))
    if not deltas:
        _no_data(ax)
        ax.set_xlabel(r"$\delta$")
        ax.set_ylabel(r"wave number $m$")
        ax.set_title(rf"$\tau = {tau:g}$")
        return fig
    deltas = np.array(deltas)
    span = np.geomspace(deltas.min() / 1.3, deltas.max() * 1.3, 100)
    green, red, blue = "#2ca02c", "#d62728", "#1f77b4"
    ax.plot(deltas, edge, "o", color=green, mfc="none", label=r"outer edge $\rho_O$")
    ax.plot(span, theory.edge_wave_number(tau, span), "-", color=green, lw=1,
            label=rf"${theory.TABLE_EDGE:g}\,\tau^{{1/2}}\delta^{{1/2}}$")
    ax.plot(deltas, at_xi, "s", color=blue, mfc="none", label=rf"fixed $\xi = {xi:g}$")
    ax.plot(span, theory.universal_wave_number(xi, tau, span), "--", color=blue, lw=1,
            label=rf"$1.743\,\tau^{{1/2}}\delta^{{1/2}}\xi^{{3/2}}$")
    ax.plot(deltas, at_rho, "^", color=red, mfc="none", label=rf"fixed $\rho = {rho:.3g}$")
    ax.plot(span, theory.curvature_wave_number(rho, tau, span), ":", color=red, lw=1.2,
            label=r"$1.73\,\tau^{1/2}\delta^{-1/4}\rho^{3/2}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):  # plain numbers at 1, 2, 5 x 10^k
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        axis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(r"$\delta$")
    ax.set_ylabel(r"wave number $m$")
    ax.set_title(rf"$\tau = {tau:g}$")
    ax.legend(fontsize=8, frameon=False, ncol=1)
    return fig


# --- steps.csv -----------------------------------------------------------------------------

def plot_force_indentation(delta, force, tau=None, onset=None, ax=None):
    r"""Indentation force against depth, ``F / (p l_p^2)`` against ``delta``.

    Parameters
    ----------
    delta, force : array_like
        One value per converged indentation step (``steps.csv``), same shape.
    tau : float, optional
        For the title.
    onset : float, optional
        Wrinkling onset ``delta_c``, marked by a vertical line.
    ax : Axes, optional
        Default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    delta = np.asarray(delta, dtype=float).ravel()
    force = np.asarray(force, dtype=float).ravel()
    if delta.shape != force.shape:
        raise ValueError(f"delta and force must have one shape, got {delta.shape} and "
                         f"{force.shape}")
    fig, ax = _axes(ax)
    keep = np.isfinite(delta) & np.isfinite(force)
    order = np.argsort(delta[keep], kind="stable")
    d, f = delta[keep][order], force[keep][order]
    if d.size:
        ax.plot(d, f, "-", color="#1f4e79", lw=1.2, marker="o", ms=3.5, label="FE")
    else:
        _no_data(ax, "no indentation steps")
    if onset is not None and np.isfinite(onset):
        ax.axvline(onset, color="#d62728", ls="--", lw=1.0,
                   label=rf"wrinkling onset $\delta_c = {onset:.3g}$")
    ax.set_xlabel(r"indentation depth $\delta$")
    ax.set_ylabel(r"force $F \, / \, (p\,\ell_p^2)$")
    if tau is not None:
        ax.set_title(rf"$\tau = {tau:g}$")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=min(0.0, float(f.min())) if f.size else 0.0)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, frameon=False)
    return fig


# --- a run folder --------------------------------------------------------------------------

def _summary(run_dir):
    path = run_dir / "summary.json"
    if not path.exists():
        return {}
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        return {}
    return summary if isinstance(summary, dict) else {}


def _onset(summary):
    onset = summary.get("onset")
    if isinstance(onset, dict):
        return onset.get("delta_c"), onset.get("m_c")
    return None, None


def _published_m_nt(tau):
    for value, m in ((188.0, theory.M_NT_188), (1888.0, theory.M_NT_1888)):
        if tau is not None and np.isclose(tau, value, rtol=0.01):
            return m
    return None


def _ring_figure(run_dir, wrinkles, tau, field, n_rings, n_theta):
    """MPS on ``n_rings`` wrinkled rings of the deepest wrinkled saved step, or None."""
    import meshio

    from femshell.io.export import read_pvd
    from femshell.post.wrinkle_count import nearest_node_sampler, ring_angles, sample_rings

    pvd = run_dir / "shell.pvd"
    if not pvd.exists():
        return None
    entries = read_pvd(pvd)
    if not entries:
        return None
    wrinkled = {d: c for d, c in wrinkles.items() if _wrinkled_rows(c)[0].size}
    times = np.array([t for t, _ in entries])
    pick = None
    for delta in sorted(wrinkled, reverse=True):  # deepest wrinkled step with a saved field
        close = np.nonzero(np.isclose(times, delta, rtol=1e-9, atol=1e-9))[0]
        if close.size:
            pick = (delta, entries[close[-1]][1])
            break
    if pick is None:
        delta, fname = entries[-1]
        radii = None
    else:
        delta, fname = pick
        rho, m, _ = _wrinkled_rows(wrinkled[delta])
        index = np.unique(np.rint(np.linspace(0.1, 0.9, n_rings) * (rho.size - 1)).astype(int))
        radii, counts = rho[index], m[index]
    mesh = meshio.read(run_dir / fname)
    if field not in mesh.point_data:
        return None
    points = np.asarray(mesh.points)[:, :2]
    edge = float(np.hypot(points[:, 0], points[:, 1]).max())
    values = np.asarray(mesh.point_data[field], dtype=float)
    if radii is None:  # no counted wrinkles: rings across the compressed zone, else the predicted
        counts = None
        compressed = np.hypot(points[:, 0], points[:, 1])[values < 0]
        if compressed.size >= 2:
            inner, outer = np.percentile(compressed, (2.0, 98.0))
        elif delta > 0:
            inner, outer = theory.wrinkled_zone(delta)
            inner, outer = min(inner, outer), max(inner, outer)
        else:
            inner, outer = 0.2 * edge, 0.8 * edge
        radii = np.linspace(inner, min(outer, 0.95 * edge), n_rings + 2)[1:-1]
    sampler = nearest_node_sampler(points, values)
    theta = ring_angles(n_theta)
    values = sample_rings(sampler, radii, n_theta)
    return plot_mps_rings(theta, values, radii, counts=counts, delta=delta, tau=tau)


def figures_for_run(run_dir, out_dir=None, dpi: int = DPI, field: str = "mps",
                    n_rings: int = 4, n_theta: int = 2048) -> list[Path]:
    """Write every figure a run folder's contents allow, as PNGs.

    =================================  ======================================================
    file                               written when the folder has
    =================================  ======================================================
    ``force_indentation.png``          ``steps.csv`` with ``delta`` and ``force``
    ``wave_number_profiles.png``       ``wrinkles.csv`` (and ``tau`` in ``summary.json``)
    ``normalized_wave_number.png``     the same
    ``wave_number_scaling.png``        the same, with wrinkled rings at two depths or more
    ``mps_rings.png``                  ``shell.pvd`` whose steps hold ``field``
    ``ring_spectra.png``               ``spectra.npz`` (its deepest depth)
    =================================  ======================================================

    ``tau``, ``nu`` come from ``summary.json``'s ``parameters`` (``nu`` defaults to 0.3); the NT
    line of the profiles is the detected onset ``summary["onset"]["m_c"]``, else the paper's
    published value for ``tau = 188`` or ``1888``.  Steps of a stage named ``pressurize*`` are
    left out of the force curve.  The ring figure uses the deepest saved step with wrinkles and
    ``n_rings`` of its wrinkled rings spread over the zone (without counted wrinkles: the last
    step and rings across where ``field`` is negative, else across the predicted zone).

    Parameters
    ----------
    run_dir : path
        The run folder.
    out_dir : path, optional
        Default ``run_dir / "figures"``.
    dpi : int
        PNG resolution.
    field : str
        Point field of the VTK series shown on the rings.
    n_rings, n_theta : int
        Rings of the ring figure and samples per ring.

    Returns
    -------
    list of Path
        The PNGs written, in the order of the table.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder {run_dir} does not exist")
    out_dir = Path(out_dir) if out_dir is not None else run_dir / "figures"
    summary = _summary(run_dir)
    parameters = summary.get("parameters") or {}
    tau = parameters.get("tau")
    nu = parameters.get("nu", 0.3)
    delta_c, m_c = _onset(summary)
    written = []

    steps_path = run_dir / "steps.csv"
    if steps_path.exists():
        steps = read_steps(steps_path)
        if "delta" in steps and "force" in steps and steps["delta"].dtype.kind == "f":
            keep = np.ones(steps["delta"].shape, dtype=bool)
            if "stage" in steps:
                keep = ~np.char.startswith(np.char.lower(steps["stage"]), "press")
            fig = plot_force_indentation(steps["delta"][keep], steps["force"][keep], tau=tau,
                                         onset=delta_c)
            written.append(save_figure(fig, out_dir / "force_indentation.png", dpi))

    wrinkles_path = run_dir / "wrinkles.csv"
    wrinkles = read_wrinkles(wrinkles_path) if wrinkles_path.exists() else {}
    if wrinkles_path.exists() and tau is not None:
        m_nt = m_c if m_c else _published_m_nt(tau)
        fig = plot_wave_number_profiles(wrinkles, tau, m_nt=m_nt,
                                        m_nt_label=r"2D onset: $m_c$" if m_c else None)
        written.append(save_figure(fig, out_dir / "wave_number_profiles.png", dpi))
        cases = {(tau, d): rows for d, rows in wrinkles.items() if d > 0}
        fig = plot_normalized(cases, nu=nu)
        written.append(save_figure(fig, out_dir / "normalized_wave_number.png", dpi))
        if sum(1 for rows in wrinkles.values() if _wrinkled_rows(rows)[0].size) >= 2:
            fig = plot_wave_number_scaling(wrinkles, tau)
            written.append(save_figure(fig, out_dir / "wave_number_scaling.png", dpi))

    fig = _ring_figure(run_dir, wrinkles, tau, field, n_rings, n_theta)
    if fig is not None:
        written.append(save_figure(fig, out_dir / "mps_rings.png", dpi))
    from femshell.io.spectra import SPECTRA_FILE, read_spectra

    spectra = read_spectra(run_dir / SPECTRA_FILE)
    if spectra:
        deepest = spectra[-1]
        rows = next((r for d, r in wrinkles.items() if abs(d - float(deepest["delta"])) < 1e-9),
                    None)
        fig = plot_ring_spectra(deepest, rows, tau)
        written.append(save_figure(fig, out_dir / "ring_spectra.png", dpi))
    return written
