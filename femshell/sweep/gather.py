"""A sweep's gathered results: ``DIR/table.csv`` (one row per member) and ``DIR/figures/``.

The table is rewritten atomically after every member, so an interrupted sweep leaves the rows
it had.  Its columns: the grid values under their dotted keys, ``status`` ("complete" for a
finished member, a located onset included), ``run_status`` (the member's summary status),
``folder``, the onset ``delta_c`` and ``m_c``, the deepest converged ``delta`` and its
``force``, for each depth with counted wrinkles the m(rho) summary over the wrinkled rings
(``m_median@D``, ``m_min@D``, ``m_max@D``, ``rings@D``), ``wall_s`` and ``error``.

Figures (each only when the members hold its data): ``force.png``, the force against the depth
of every member; ``nt-scaling.png``, m_c and delta_c - delta_c^inf against tau with the 1D NT
analysis (:func:`femshell.reference.near_threshold.near_threshold_onset`, cached in
``DIR/nt_reference.json``) beside the 2D points (the paper's FIG:ScalingExperimentsNT);
``ft-scaling.png``, the counted m against tau at each fixed delta and against delta at each
fixed tau with the far-from-threshold scalings (FIG:all_scaling).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
from pathlib import Path

import numpy as np

from femshell.atomic import write_atomic
from femshell.io.rundir import RunDirError, read_step_rows, read_summary

__all__ = ["gather_results", "member_row", "nt_reference", "read_table", "sweep_figures",
           "write_table"]

log = logging.getLogger(__name__)

TABLE = "table.csv"
NT_CACHE = "nt_reference.json"


def _wrinkle_summary(folder: Path) -> dict:
    """``m_median@D, m_min@D, m_max@D, rings@D`` over the wrinkled rings of each saved depth."""
    path = folder / "wrinkles.csv"
    if not path.is_file():
        return {}
    from femshell.io.figures import read_wrinkles

    out = {}
    for delta, cols in read_wrinkles(path).items():
        m = np.asarray(cols["m"], dtype=float)
        keep = np.asarray(cols.get("wrinkled", m > 0), dtype=bool) & (m > 0)
        d = f"{delta:g}"
        out[f"rings@{d}"] = int(keep.sum())
        if keep.any():
            out.update({f"m_median@{d}": float(np.median(m[keep])),
                        f"m_min@{d}": int(m[keep].min()), f"m_max@{d}": int(m[keep].max())})
    return out


def member_row(member, out: Path, result: dict | None) -> dict:
    """The table row of one member, read from its run folder and its run's ``result``."""
    folder = out / "members" / member.name
    row = {key: value for key, value in member.values.items()}
    row.update(status=(result or {}).get("status", "pending"), run_status="",
               folder=f"members/{member.name}")
    try:
        summary = read_summary(folder)
    except RunDirError:
        summary = {}
    row["run_status"] = summary.get("status", "")
    onset = summary.get("onset") or {}
    row["delta_c"] = onset.get("delta_c", "")
    row["m_c"] = onset.get("m_c", "") if onset.get("m_c", 0) else ""
    steps = read_step_rows(folder, "indent")
    row["delta"] = float(steps[-1]["delta"]) if steps else ""
    row["force"] = float(steps[-1]["force"]) if steps else ""
    row.update(_wrinkle_summary(folder))
    wall = (result or {}).get("wall_s")
    row["wall_s"] = round(float(wall), 3) if wall not in (None, "") else ""
    row["error"] = (result or {}).get("error") or ""
    return row


def gather_results(sweep, out, results: dict[str, dict]) -> list[dict]:
    """One row per member, in grid order (a member not run yet: status "pending")."""
    return [member_row(m, Path(out), results.get(m.name)) for m in sweep.members]


def write_table(out, sweep, rows: list[dict]) -> Path:
    """Write ``out/table.csv`` atomically: the columns in first-seen order over the rows."""
    columns = list(sweep.keys)
    for row in rows:
        columns += [k for k in row if k not in columns]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    path = Path(out) / TABLE
    write_atomic(path, buf.getvalue())
    return path


def read_table(out) -> dict[str, dict]:
    """The rows of ``out/table.csv`` by member name (``{}`` without one)."""
    path = Path(out) / TABLE
    if not path.is_file():
        return {}
    with path.open(newline="", encoding="utf-8") as handle:
        return {r["folder"].rpartition("/")[2]: r for r in csv.DictReader(handle)}


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


# --- the 1D NT reference ---------------------------------------------------------------------

def _nt_key(scene) -> str:
    s, ind = scene.shell, scene.indenter
    return f"tau={s.tau!r} nu={s.nu!r} cap={s.cap_radius!r} {ind.kind} r={ind.radius!r}"


def nt_reference(out, scenes) -> dict:
    """The 1D NT onset of each scene's shell and indenter (``{key: {tau, delta_c, m_c}}``, or
    ``{key: {tau, error}}`` where the 1D analysis finds none) and the membrane threshold
    ``delta_c_inf`` of each nu; computed once, cached in ``out/nt_reference.json`` (each NT
    onset costs tens of seconds)."""
    from femshell.reference.axisym import delta_c_membrane
    from femshell.reference.near_threshold import near_threshold_onset

    path = Path(out) / NT_CACHE
    cache = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    for scene in scenes:
        key, nu = _nt_key(scene), f"delta_c_inf nu={scene.shell.nu!r}"
        if nu not in cache:
            cache[nu] = delta_c_membrane(scene.shell.nu)
        if key not in cache:
            ind = scene.indenter
            cache[key] = {"tau": scene.shell.tau}
            try:
                onset = near_threshold_onset(scene.shell.tau, scene.shell.nu,
                                             cap_radius=scene.shell.cap_radius,
                                             indenter=ind.kind, punch_radius=ind.radius or None)
                cache[key].update(delta_c=onset.delta_c, m_c=onset.m_c)
            except (RuntimeError, ValueError) as err:  # no 1D onset here: the 2D point alone
                cache[key]["error"] = f"{type(err).__name__}: {err}"
        write_atomic(path, json.dumps(cache, indent=2) + "\n")
    return cache


# --- figures ---------------------------------------------------------------------------------

def sweep_figures(sweep, out, rows: list[dict]) -> list[Path]:
    """Every figure the members' data allow, in ``out/figures``; returns their paths."""
    from femshell.io.figures import save_figure

    out = Path(out)
    written = []
    for name, draw in (("force.png", _force_figure), ("nt-scaling.png", _nt_figure),
                       ("ft-scaling.png", _ft_figure)):
        try:
            fig = draw(sweep, out, rows)
        except (ValueError, RuntimeError, KeyError, OSError) as err:  # the table stays
            log.warning("sweep: figure %s not drawn: %s: %s", name, type(err).__name__, err)
            continue
        if fig is not None:
            written.append(save_figure(fig, out / "figures" / name))
    return written


def _force_figure(sweep, out, rows):
    import matplotlib.pyplot as plt

    curves = [(m.name, read_step_rows(out / "members" / m.name, "indent"))
              for m in sweep.members]
    curves = [(n, r) for n, r in curves if r]
    if not curves:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 4.8), layout="constrained")
    for name, steps in curves:
        ax.plot([float(r["delta"]) for r in steps], [float(r["force"]) for r in steps],
                "o-", ms=3, label=name)
    ax.set_xlabel(r"indentation depth $\delta$")
    ax.set_ylabel(r"force $F / (p\, l_p^2)$")
    ax.set_title(f"sweep {sweep.name}")
    ax.legend(fontsize=7)
    return fig


def _nt_figure(sweep, out, rows):
    """m_c and delta_c - delta_c^inf against tau: the 2D onsets and the 1D NT analysis."""
    import matplotlib.pyplot as plt

    found = [(m, r) for m, r in zip(sweep.members, rows) if _number(r["m_c"]) > 0]
    if not found:
        return None
    ref = nt_reference(out, [m.scene for m, _ in found])
    tau = np.array([m.scene.shell.tau for m, _ in found])
    order = np.argsort(tau)
    inf = np.array([ref[f"delta_c_inf nu={m.scene.shell.nu!r}"] for m, _ in found])
    nt = [ref[_nt_key(m.scene)] for m, _ in found]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2), layout="constrained")
    a.loglog(tau[order], np.array([_number(r["m_c"]) for _, r in found])[order], "o",
             label="2D (this sweep)")
    a.loglog(tau[order], np.array([n.get("m_c", np.nan) for n in nt])[order], "s--",
             mfc="none", label="1D NT analysis")
    b.loglog(tau[order], (np.array([_number(r["delta_c"]) for _, r in found]) - inf)[order],
             "o", label="2D (this sweep)")
    b.loglog(tau[order], (np.array([n.get("delta_c", np.nan) for n in nt]) - inf)[order],
             "s--", mfc="none", label="1D NT analysis")
    a.set_ylabel(r"$m_c$")
    b.set_ylabel(r"$\delta_c - \delta_c^\infty$")
    for ax in (a, b):
        ax.set_xlabel(r"$\tau$")
        ax.legend()
    fig.suptitle(f"onset of wrinkling against tau (sweep {sweep.name})")
    return fig


def _ft_figure(sweep, out, rows):
    """The counted m (median and largest over the wrinkled rings) against tau at each delta
    and against delta at each tau, with m_edge = 2.26 tau^(1/2) delta^(1/2) and the crossover
    0.76 tau^(1/2) delta^(1/5)."""
    import matplotlib.pyplot as plt

    from femshell.reference.theory import crossover_wave_number, edge_wave_number

    points = []                                # (tau, delta, median, max)
    for member, row in zip(sweep.members, rows):
        for key, value in row.items():
            if isinstance(key, str) and key.startswith("m_median@"):
                d = key.partition("@")[2]
                points.append((member.scene.shell.tau, float(d), _number(value),
                               _number(row.get(f"m_max@{d}"))))
    if not points:
        return None
    pts = np.array(points)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2), layout="constrained")
    for ax, by, along in ((a, 1, 0), (b, 0, 1)):
        for fixed in np.unique(pts[:, by]):
            sel = pts[pts[:, by] == fixed]
            sel = sel[np.argsort(sel[:, along])]
            label = (r"$\delta$" if by == 1 else r"$\tau$") + f" = {fixed:g}"
            line, = ax.loglog(sel[:, along], sel[:, 3], "o", label=f"max m, {label}")
            ax.loglog(sel[:, along], sel[:, 2], "s", mfc="none", color=line.get_color(),
                      label=f"median m, {label}")
            tau, delta = (sel[:, 0], sel[:, 1])
            ax.loglog(sel[:, along], edge_wave_number(tau, delta), "-", color=line.get_color(),
                      lw=0.8)
            ax.loglog(sel[:, along], crossover_wave_number(tau, delta), ":",
                      color=line.get_color(), lw=0.8)
        ax.set_ylabel("m")
        ax.legend(fontsize=7, title="— m_edge, ··· crossover", title_fontsize=7)
    a.set_xlabel(r"$\tau$ (fixed $\delta$)")
    b.set_xlabel(r"$\delta$ (fixed $\tau$)")
    fig.suptitle(f"wrinkle number far from threshold (sweep {sweep.name})")
    return fig
