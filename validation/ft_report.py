r"""Far-from-threshold (FT) validation report: femshell's wrinkle numbers against the paper.

Taffetani & Vella 2017, sections 4-6.  For every run folder given (finished or partial) and every
saved depth with wrinkled rings, the report compares the counted wave number ``m(rho)``
(``wrinkles.csv``, column ``m``) with eqn:radialM,

    m_FT(rho) = tau^(1/2) rho (9.242 rho^2 / delta + 0.329 delta^(1/2) / rho^3)^(1/4)

(:func:`femshell.reference.theory.radial_wave_number`), ring by ring: the relative error
``m / m_FT - 1``, its median and maximum over the curvature-dominated region ``rho > rho_bar``
(``rho_bar = 0.513 delta^(3/10)``, :func:`femshell.reference.theory.crossover_radius`), pass/fail against
the target (every wrinkled ring with ``rho > rho_bar`` within 15 % of eqn:radialM; the target is
set for tau = 188 at delta = 5 and 15, the other cases are graded against it for information),
the local law eqn:localMlaw evaluated on femshell's own base state (the azimuthal means of the
saved state, :func:`femshell.post.fields.base_state`: the finite-delta FT prediction the paper
draws dashed in FIG:normalization, where the large-delta constants of eqn:radialM are not yet
reached; ``--no-local-law`` skips it), the wrinkled zone femshell finds against
:func:`femshell.reference.theory.wrinkled_zone`, the normalized
collapse (EQ:FFT_normalization, :func:`femshell.reference.theory.normalize_wave_number`) and the onset
(``summary.json`` "onset") against the 1D near-threshold analysis
(:func:`femshell.reference.near_threshold.near_threshold_onset`, same cap, indenter and tau) and the
paper's published ``m_NT``.

It never invents numbers: a paper case without a run folder is reported "not run", a run folder
whose ``summary.json`` status is not "complete" is reported partial (with the depths it did not
reach), a saved depth without wrinkled rings says so.

Usage::

    python validation/ft_report.py OUT_DIR RUN_DIR [RUN_DIR ...] [--run SCENE ...]
        [--target 0.15] [--no-nt]

``--run SCENE`` first runs each scene (``femshell run SCENE --out OUT_DIR/runs/<scene stem>``,
``--resume`` if that folder exists) and adds its folder to the report.  Writes
``OUT_DIR/report.md``, ``OUT_DIR/report.json`` and the PNGs next to them.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from femshell.reference import theory
from femshell.io.figures import plot_normalized, plot_wave_number_profiles, read_wrinkles, save_figure

#: The paper's FE study (section 4): (tau, delta).  tau as the paper's shell gives it.
PAPER_CASES = ((188.8, 5.0), (188.8, 15.0), (188.8, 33.0), (188.8, 60.0), (944.2, 5.0),
               (1888.3, 5.0))
#: Cases the 15 % target is set for (the issue): tau = 188 at delta = 5 and 15.
TARGET_CASES = ((188.8, 5.0), (188.8, 15.0))
#: The paper's packaged scene per case (femshell/scenes).
CASE_SCENES = {(188.8, 5.0): "default", (188.8, 15.0): "paper-tau188-d15",
               (188.8, 33.0): "paper-tau188-d33", (188.8, 60.0): "paper-tau188-d60",
               (944.2, 5.0): "paper-tau944-d5", (1888.3, 5.0): "paper-tau1888-d5"}
TAU_RTOL = 0.01
DEPTH_ATOL = 1e-9
DEFAULT_TARGET = 0.15


# --------------------------------------------------------------------------------------------
# reading a run folder
# --------------------------------------------------------------------------------------------

def _truthy(value) -> bool:
    return str(value).strip().lower() in ("1", "1.0", "true", "yes")


def _float(value, default=float("nan")) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


def read_run(path) -> dict:
    """Everything the report needs from one run folder (nothing computed, nothing guessed)."""
    path = Path(path)
    run = dict(path=str(path), label=path.name, problems=[], summary={}, steps=[],
               wrinkles={}, status="missing", scene=None, tau=None, nu=0.3, cap_radius=None,
               indenter=None, punch_radius=None, depths=[], mesh={}, onset=None, follow=False,
               delta_reached=0.0, saved_steps={}, not_reached=[])
    if not path.is_dir():
        run["problems"].append(f"run folder {path} does not exist")
        return run
    summary_path = path / "summary.json"
    if summary_path.exists():
        try:
            run["summary"] = json.loads(summary_path.read_text(encoding="utf-8"))
        except ValueError as err:
            run["problems"].append(f"summary.json is not valid JSON ({err})")
    else:
        run["problems"].append("no summary.json")
    summary = run["summary"]
    run["status"] = summary.get("status", "unknown")
    run["scene"] = summary.get("scene", path.name)
    params = summary.get("parameters") or {}
    run["tau"] = params.get("tau")
    run["nu"] = params.get("nu", 0.3)
    run["cap_radius"] = params.get("cap_radius")
    run["indenter"] = params.get("indenter")
    run["punch_radius"] = params.get("punch_radius") or None
    run["depths"] = [float(d) for d in params.get("depths", [])]
    run["mesh"] = summary.get("mesh") or {}
    run["onset"] = summary.get("onset") if isinstance(summary.get("onset"), dict) else None
    run["follow"] = bool((summary.get("wrinkling") or {}).get("follow"))
    if run["tau"] is None:
        run["problems"].append("summary.json has no parameters.tau: nothing can be compared")
    steps_path = path / "steps.csv"
    if steps_path.exists():
        with steps_path.open(newline="", encoding="utf-8") as handle:
            run["steps"] = [dict(r) for r in csv.DictReader(handle)]
    else:
        run["problems"].append("no steps.csv")
    wrinkles_path = path / "wrinkles.csv"
    if wrinkles_path.exists():
        try:
            run["wrinkles"] = read_wrinkles(wrinkles_path)
        except (ValueError, KeyError) as err:
            run["problems"].append(f"wrinkles.csv unreadable ({err})")
    else:
        run["problems"].append("no wrinkles.csv (the scene did not ask for wrinkles, or no depth "
                               "was saved yet)")
    indent = [r for r in run["steps"] if r.get("stage") == "indent"]
    run["delta_reached"] = max((_float(r.get("delta")) for r in indent), default=0.0)
    saved = {}
    for r in indent:
        if _truthy(r.get("saved")):
            saved[_float(r.get("delta"))] = r
    run["saved_steps"] = saved
    run["not_reached"] = [d for d in run["depths"]
                          if not any(abs(d - s) <= DEPTH_ATOL for s in saved)]
    return run


def path_cost(run) -> dict:
    """What the run's path cost, from ``steps.csv``: per stretch between saved depths (and the
    pressurization, and the steps past the last saved depth) the number of steps, Newton
    iterations, factorizations (where recorded), wall time (sum and the slowest step) and kicks.

    Returns ``dict(rows=[...], total={...}, timings=summary["timings"])``; each row has
    ``stretch`` (text), ``steps``, ``newton``, ``factorizations`` (None if not recorded),
    ``wall_s``, ``max_step_s``, ``kicks``, ``failed`` and ``failed_s`` (failed attempts, halved
    and retried, and their wall time: not in ``wall_s``; recorded since 2026-12-18).  Bisection
    points are part of the step that found the onset (``femshell run`` books them there), so they
    are not counted separately.
    """
    def row(stretch, steps):
        fact = [_float(r.get("factorizations")) for r in steps]
        kicks = [_float(r.get("kicks"), 0.0) for r in steps]
        walls = [_float(r.get("wall_s"), 0.0) for r in steps]
        lost = [_float(r.get("failed_wall_s"), 0.0) for r in steps]
        return dict(stretch=stretch, steps=len(steps),
                    failed=int(sum(_float(r.get("failed_attempts"), 0.0) for r in steps)),
                    failed_s=float(sum(x for x in lost if not math.isnan(x))),
                    newton=int(sum(_float(r.get("newton_iterations"), 0.0) for r in steps)),
                    factorizations=(None if not fact or any(math.isnan(f) for f in fact)
                                    else int(sum(fact))),
                    wall_s=float(sum(walls)), max_step_s=float(max(walls, default=0.0)),
                    kicks=int(sum(k for k in kicks if not math.isnan(k))))

    rows = []
    pressurize = [r for r in run["steps"] if r.get("stage") == "pressurize"]
    if pressurize:
        rows.append(row("pressurize", pressurize))
    indent = [r for r in run["steps"] if r.get("stage") == "indent"]
    start, stretch = 0.0, []
    for r in indent:
        stretch.append(r)
        if _truthy(r.get("saved")):
            rows.append(row(f"delta {start:g} -> {_float(r.get('delta')):g}", stretch))
            start, stretch = _float(r.get("delta")), []
    if stretch:
        rows.append(row(f"delta {start:g} -> {_float(stretch[-1].get('delta')):.4g} "
                        "(past the last saved depth)", stretch))
    total = row("total", pressurize + indent)
    return dict(rows=rows, total=total, timings=run["summary"].get("timings") or {})


def _step_at(run, delta):
    for d, row in run["saved_steps"].items():
        if abs(d - delta) <= DEPTH_ATOL:
            return row
    return None


# --------------------------------------------------------------------------------------------
# eqn:localMlaw on the run's own base state
# --------------------------------------------------------------------------------------------

def local_law(run) -> dict:
    """``{delta: {"rho", "m_local", "m_curv", "sigma_tt0", "W1", "m_W"}}`` for the saved depths
    with wrinkled rings: eqn:localMlaw, ``m = tau^1/2 rho (K_curv + K_tens)^1/4``, with
    ``K_curv = (1 - W0'')^2`` (eqn:Kcurv) and ``K_tens = sigma_rr0 (W1'/W1)^2`` (eqn:Ktens) from
    the azimuthal means of the saved state on the counting rings; ``m_curv`` drops ``K_tens``
    (the paper's edge argument).  ``m_W`` counts the troughs of the deflection itself on the
    same rings (:func:`femshell.post.wrinkle_count.count_troughs` of the vertex values, nearest node, the
    MPS count's criterion): the cross-check that the MPS count counts wrinkles.  Problems (no
    scene.toml, no state, a mesh that does not match the state) go to ``run["problems"]`` and the
    depth is left out."""
    from femshell.post.fields import base_state
    from femshell.run import build_model
    from femshell.io.scene import SceneError, load_scene
    from femshell.post.wrinkle_count import count_troughs, nearest_node_sampler, sample_rings

    path = Path(run["path"])
    states = {}
    for delta in sorted(run["wrinkles"]):
        row = _step_at(run, delta) if delta > 0 else None
        if row is None or not np.any(np.asarray(run["wrinkles"][delta].get("wrinkled", []),
                                                dtype=bool)):
            continue
        state = path / "states" / f"step_{int(_float(row.get('step'), -1)):05d}.npz"
        if state.exists():
            states[delta] = state
        else:
            run["problems"].append(f"local law at delta = {delta:g} not evaluated: no {state.name}")
    if not states:                     # nothing to evaluate: do not build the mesh
        return {}
    try:
        scene = load_scene(path / "scene.toml")
    except (OSError, SceneError) as err:
        run["problems"].append(f"local law not evaluated: scene.toml unreadable ({err})")
        return {}
    _, model, _, _ = build_model(scene)
    out = {}
    for delta, state in states.items():
        with np.load(state) as data:
            x = data["state"]
        if x.shape != (model.n_dofs,):
            run["problems"].append(f"local law at delta = {delta:g} not evaluated: the state has "
                                   f"{x.size} dofs, the scene's mesh {model.n_dofs} (an older "
                                   "run folder whose scene resolves to another mesh today)")
            continue
        rho = np.sort(np.asarray(run["wrinkles"][delta]["rho"], dtype=float))
        try:
            b = base_state(model, x, rho)
        except ValueError as err:
            run["problems"].append(f"local law at delta = {delta:g} not evaluated ({err})")
            continue
        k_curv = theory.curvature_stiffness(b["W0_rr"])
        k_tens = np.zeros_like(k_curv)     # 0 where W1 vanishes (K_tens undefined there)
        amplitude = b["W1"] > 0
        k_tens[amplitude] = theory.tension_stiffness(b["sigma_rr0"][amplitude],
                                                     b["W1"][amplitude], b["W1_r"][amplitude])
        k_tens = np.maximum(k_tens, 0.0)    # sigma_rr0 > 0 where wrinkled; guard round-off
        deflection = nearest_node_sampler(model.mesh.p, model.nodal_deflection(x))
        out[delta] = dict(
            rho=rho, sigma_tt0=b["sigma_tt0"], W1=b["W1"],
            m_W=count_troughs(sample_rings(deflection, rho, 2048)),
            m_local=theory.local_wave_number(rho, run["tau"], k_curv, k_tens),
            m_curv=theory.local_wave_number(rho, run["tau"], k_curv, np.zeros_like(k_curv)))
    return out


# --------------------------------------------------------------------------------------------
# one saved depth against eqn:radialM
# --------------------------------------------------------------------------------------------

def _stats(err, target):
    if err.size == 0:
        return dict(n=0, median_abs=None, max_abs=None, median=None, within=None)
    a = np.abs(err)
    return dict(n=int(err.size), median_abs=float(np.median(a)), max_abs=float(a.max()),
                median=float(np.median(err)), within=float(np.mean(a <= target)))


def analyse_depth(columns, tau, delta, nu=0.3, target=DEFAULT_TARGET, local=None) -> dict:
    """Compare the rings of one saved depth (``read_wrinkles`` columns) with eqn:radialM, and
    with eqn:localMlaw on the run's own base state where ``local`` (an entry of
    :func:`local_law`) is given."""
    rho_all = np.asarray(columns["rho"], dtype=float)
    m_all = np.asarray(columns["m"], dtype=float)
    if "wrinkled" in columns:
        flag = np.asarray(columns["wrinkled"], dtype=bool)
    else:
        flag = m_all > 0
    keep = flag & np.isfinite(m_all) & (m_all > 0) & np.isfinite(rho_all) & (rho_all > 0)
    order = np.argsort(rho_all[keep])
    rho = rho_all[keep][order]
    m = m_all[keep][order]
    m_fft = (np.asarray(columns["m_fft"], dtype=float)[keep][order] if "m_fft" in columns
             else np.full_like(m, np.nan))
    m_err = (np.asarray(columns["m_err"], dtype=float)[keep][order] if "m_err" in columns
             else np.full_like(m, np.nan))
    rho_bar = float(theory.crossover_radius(delta))
    inner_th, outer_th = (float(v) for v in theory.wrinkled_zone(delta))
    out = dict(delta=float(delta), tau=float(tau), nu=float(nu), rings_counted=int(rho_all.size),
               rings_wrinkled=int(rho.size), rho_bar=rho_bar,
               theory_zone=[inner_th, outer_th], target=target)
    if rho.size == 0:
        out.update(verdict="no wrinkled rings", rings=[], zone=None)
        return out
    m_th = theory.radial_wave_number(rho, tau, delta)
    err = m / m_th - 1.0
    if local is not None:
        m_loc = np.interp(rho, local["rho"], local["m_local"])
        err_loc = m / m_loc - 1.0
    else:
        m_loc = err_loc = np.full_like(m, np.nan)
    m_w = np.full_like(m, np.nan)
    if local is not None and "m_W" in local:       # counted on the same rings
        at = np.minimum(np.searchsorted(local["rho"], rho), local["rho"].size - 1)
        same = np.isclose(local["rho"][at], rho)
        m_w[same] = np.asarray(local["m_W"], dtype=float)[at[same]]
    err_fft = np.where(m_fft > 0, m_fft / m_th - 1.0, np.nan)
    xi = rho / math.sqrt(delta)
    norm = theory.normalize_wave_number(m, tau, delta, nu)
    norm_th = theory.normalized_wave_number(xi, nu)
    err_norm = norm / norm_th - 1.0
    curv = rho > rho_bar
    in_zone = (rho >= inner_th) & (rho <= outer_th)
    # the femshell zone: wrinkled rings; gaps = unwrinkled rings between the first and last
    inside = (rho_all >= rho[0]) & (rho_all <= rho[-1])
    gaps = int(np.sum(inside & ~keep))
    rings = [dict(rho=float(rho[i]), xi=float(xi[i]),
                  m=int(m[i]) if float(m[i]).is_integer() else float(m[i]),
                  m_fft=None if not np.isfinite(m_fft[i]) else int(round(m_fft[i])),
                  m_err=None if not np.isfinite(m_err[i]) else float(m_err[i]),
                  m_W=None if not np.isfinite(m_w[i]) else int(m_w[i]),
                  m_ft=float(m_th[i]), error=float(err[i]),
                  m_local=None if not np.isfinite(m_loc[i]) else float(m_loc[i]),
                  error_local=None if not np.isfinite(err_loc[i]) else float(err_loc[i]),
                  error_fft=None if not np.isfinite(err_fft[i]) else float(err_fft[i]),
                  normalized=float(norm[i]), normalized_ft=float(norm_th[i]),
                  region="curvature" if curv[i] else "tension", in_theory_zone=bool(in_zone[i]))
             for i in range(rho.size)]
    curv_stats = _stats(err[curv], target)
    # how much of the predicted curvature-dominated annulus the compared rings span
    lo, hi = max(rho_bar, inner_th), outer_th
    if curv.any() and hi > lo:
        span = min(rho[curv].max(), hi) - max(rho[curv].min(), lo)
        coverage = float(np.clip(span / (hi - lo), 0.0, 1.0))
    else:
        coverage = 0.0
    fft_ok = np.isfinite(err_fft) & curv
    out.update(
        rings=rings,
        zone=[float(rho[0]), float(rho[-1])], zone_gaps=gaps,
        zone_ratio=[float(rho[0] / inner_th), float(rho[-1] / outer_th)],
        curvature=curv_stats,
        tension=_stats(err[~curv], target),
        all_rings=_stats(err, target),
        curvature_fft=_stats(err_fft[fft_ok], target),
        local_law=_stats(err_loc[np.isfinite(err_loc)], target),
        local_law_curvature=_stats(err_loc[np.isfinite(err_loc) & curv], target),
        normalized_curvature=_stats(err_norm[curv], target),
        outside_theory_zone=int(np.sum(~in_zone)),
        deflection_count=dict(n=int(np.isfinite(m_w).sum()), equal=int(np.sum(m_w == m))),
        coverage=coverage,
    )
    if curv_stats["n"] == 0:
        out["verdict"] = "not assessed (no wrinkled ring beyond rho_bar)"
    else:
        out["verdict"] = "PASS" if curv_stats["max_abs"] <= target else "FAIL"
        if coverage < 0.5:
            out["verdict"] += (f" (weak: {curv_stats['n']} ring(s) spanning "
                               f"{100 * coverage:.0f} % of the predicted rho_bar .. outer edge)")
    return out


def explain(result, onset=None, nt=None, step=None) -> list[str]:
    """Plain statements, computed from the numbers, on where and why m(rho) departs from FT."""
    notes = []
    delta = result["delta"]
    if step is not None:
        neg = step.get("negative_eigenvalues")
        branch = step.get("branch")
        if branch:
            text = f"saved step: branch '{branch}'"
            if neg not in (None, "", "nan"):
                n = int(_float(neg, 0))
                text += (f", {n} negative eigenvalue(s) of the tangent: a saddle, not a stable "
                         "state" if n > 0 else ", stable (no negative eigenvalue)")
            notes.append(text + ".")
    delta_c = (onset or {}).get("delta_c") or (nt or {}).get("delta_c")
    if delta_c:
        ratio = delta / delta_c
        if ratio < 1.0:
            notes.append(f"delta / delta_c = {ratio:.2f}: below the onset, the axisymmetric state "
                         "is stable and no wrinkles are expected.")
        elif ratio < 2.0:
            m_c = (onset or {}).get("m_c") or (nt or {}).get("m_c")
            text = (f"delta / delta_c = {ratio:.2f}: near threshold, not far from it. eqn:radialM "
                    "is the delta >> 1 tension-field limit (section 5.3); just past the onset the "
                    "NT picture (one wave number ~ m_c across a narrow zone) applies instead")
            if m_c and result["rings_wrinkled"]:
                med = float(np.median([r["m"] for r in result["rings"]]))
                text += f" (median counted m = {med:g}, m_c = {m_c})"
            notes.append(text + ".")
    if delta < 10:
        notes.append(f"delta = {delta:g} is not >> 1: the FT constants (9.242, 0.329, the zone "
                     "1.17 delta^-1/2 .. 1.19 delta^1/2) are large-delta asymptotes of the "
                     "tension-field base state, approached only as delta grows.")
    if delta >= 33:
        notes.append("the paper reports the FT agreement breaking down for delta >~ 33, with "
                     "crumples and fewer wrinkles than FT at the outer edge of the zone (section "
                     "6, FIG:normalization; section 7 suspects finite size / shallow-shell limits).")
    if result["rings_wrinkled"] == 0:
        return notes
    c = result["curvature"]
    if c["n"]:
        bias = ("as many wrinkles as" if abs(c["median"]) < 0.005 else
                "more wrinkles than" if c["median"] > 0 else "fewer wrinkles than")
        notes.append(f"over rho > rho_bar femshell counts {bias} eqn:radialM "
                     f"(median error {100 * c['median']:+.1f} %, {100 * c['within']:.0f} % of "
                     f"{c['n']} rings within {100 * result['target']:.0f} %).")
        worst = max((r for r in result["rings"] if r["region"] == "curvature"),
                    key=lambda r: abs(r["error"]))
        where = worst["rho"] / result["theory_zone"][1]
        notes.append(f"largest error {100 * worst['error']:+.1f} % at rho = {worst['rho']:.3g} "
                     f"({where:.2f} of the predicted outer edge; m = {worst['m']}, "
                     f"m_FT = {worst['m_ft']:.1f})"
                     + ("; near the outer edge the wrinkle amplitude fades: a boundary layer "
                        "where the FT slaving assumption (radial derivatives O(1)) fails and "
                        "eqn:radialM drops the edge factor of K_tens (paper, section 7)"
                        if where > 0.85 else "")
                     + ("; this ring is close to rho_bar, where K_tens is still comparable "
                        "to K_curv" if worst["rho"] < 1.3 * result["rho_bar"] else "") + ".")
    loc = result.get("local_law") or {}
    if loc.get("n"):
        rings = [r for r in result["rings"] if r["m_local"] is not None]
        lo, hi = min(r["m_local"] for r in rings), max(r["m_local"] for r in rings)
        ft_lo, ft_hi = min(r["m_ft"] for r in rings), max(r["m_ft"] for r in rings)
        notes.append(f"eqn:localMlaw on femshell's own base state (finite delta) gives m = "
                     f"{lo:.0f} .. {hi:.0f} over the wrinkled rings (eqn:radialM: {ft_lo:.0f} .. "
                     f"{ft_hi:.0f}); femshell's count is within {100 * loc['median_abs']:.1f} % "
                     f"of it at the median (max {100 * loc['max_abs']:.0f} %, "
                     f"{100 * loc['within']:.0f} % of {loc['n']} rings within "
                     f"{100 * result['target']:.0f} %)"
                     + ("; the spread of the local law across the zone against a constant count "
                        "says the pattern has not adapted its wave number to the local stiffness "
                        "(one mode carried from the onset)"
                        if len({r['m'] for r in rings}) == 1 and hi > 1.3 * lo else "") + ".")
    f = result["curvature_fft"]
    if f["n"] and c["n"] and f["median_abs"] < 0.5 * c["median_abs"]:
        notes.append(f"the dominant Fourier mode m_fft is closer (median |error| "
                     f"{100 * f['median_abs']:.1f} % vs {100 * c['median_abs']:.1f} %): the trough "
                     "count is low on partly wrinkled rings.")
    r0, r1 = result["zone_ratio"]
    notes.append(f"femshell's wrinkled rings span rho = {result['zone'][0]:.3g} .. "
                 f"{result['zone'][1]:.3g}, {r0:.2f} and {r1:.2f} x the predicted inner and outer "
                 f"radii; {result['outside_theory_zone']} ring(s) lie outside the predicted zone"
                 + (f", {result['zone_gaps']} unwrinkled ring(s) inside it" if result["zone_gaps"]
                    else "") + ".")
    distinct = sorted({r["m"] for r in result["rings"]})
    if len(distinct) == 1 and result["rings_wrinkled"] > 1:
        notes.append(f"every wrinkled ring has the same m = {distinct[0]:g}: one azimuthal mode "
                     "across the zone, not an m(rho) profile; where eqn:radialM crosses that "
                     "value the rings agree by construction of the crossing, which validates "
                     "nothing about the FT radial law.")
    m_min = min(r["m"] for r in result["rings"])
    if m_min < 20:
        notes.append(f"m is an integer count (smallest {m_min}): one wrinkle is "
                     f"{100 / m_min:.0f} % there.")
    return notes


# --------------------------------------------------------------------------------------------
# the onset against the 1D NT analysis
# --------------------------------------------------------------------------------------------

_NT_CACHE: dict = {}


def near_threshold_reference(run) -> dict:
    """1D NT onset for the run's cap, indenter and tau (computed once per parameter set)."""
    from femshell.reference.near_threshold import near_threshold_onset

    key = (run["tau"], run["nu"], run["cap_radius"], run["indenter"], run["punch_radius"])
    if key not in _NT_CACHE:
        t0 = time.perf_counter()
        try:
            nt = near_threshold_onset(run["tau"], nu=run["nu"], cap_radius=run["cap_radius"],
                                      indenter=run["indenter"] or "point",
                                      punch_radius=run["punch_radius"])
            _NT_CACHE[key] = dict(delta_c=float(nt.delta_c), m_c=int(nt.m_c),
                                  wall_s=time.perf_counter() - t0)
        except Exception as err:  # noqa: BLE001 - reported, not fatal
            _NT_CACHE[key] = dict(error=f"{type(err).__name__}: {err}")
    out = dict(_NT_CACHE[key])
    m_2d = (run["onset"] or {}).get("m_c")
    if "error" not in out and m_2d and int(m_2d) >= 2 and int(m_2d) != out["m_c"]:
        # the 1D neutral depth of the mode femshell picked: separates "wrong m" from "wrong delta"
        from femshell.reference.near_threshold import critical_depth

        try:
            out["delta_c_at_m_2d"] = float(critical_depth(
                run["tau"], int(m_2d), nu=run["nu"], cap_radius=run["cap_radius"],
                indenter=run["indenter"] or "point", punch_radius=run["punch_radius"]))
            out["m_2d"] = int(m_2d)
        except Exception as err:  # noqa: BLE001 - reported, not fatal
            out["delta_c_at_m_2d_error"] = f"{type(err).__name__}: {err}"
    return out


def published_m_nt(tau):
    for value, m in ((188.8, theory.M_NT_188), (1888.3, theory.M_NT_1888)):
        if tau is not None and math.isclose(tau, value, rel_tol=TAU_RTOL):
            return m
    return None


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------

def figure_for_run(run, results, out_dir, m_nt=None) -> Path | None:
    import matplotlib.pyplot as plt

    with_rings = {r["delta"]: run["wrinkles"][_wrinkle_key(run, r["delta"])]
                  for r in results if r["rings_wrinkled"]}
    if not with_rings:
        return None
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained")
    plot_wave_number_profiles(with_rings, run["tau"], m_nt=m_nt, ax=ax0)
    ax0.set_title(rf"{run['label']}: $\tau = {run['tau']:.4g}$, counted $m$ vs eqn. radialM")
    colors = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(with_rings), 1)))
    for k, r in enumerate(sorted((r for r in results if r["rings_wrinkled"]),
                                 key=lambda r: r["delta"])):
        pts = [(g["rho"], g["m_local"]) for g in r["rings"] if g["m_local"] is not None]
        if pts:
            ax0.plot(*zip(*pts), ":", color=colors[k], lw=2.0,
                     label=(r"eqn. localMlaw on own base state (dotted)" if k == 0 else None))
    if any(g["m_local"] is not None for r in results for g in r.get("rings", [])):
        ax0.legend(fontsize=7, frameon=False)
    target = results[0]["target"]
    ax1.axhspan(-100 * target, 100 * target, color="0.9", zorder=0,
                label=rf"$\pm{100 * target:.0f}\,\%$ target")
    ax1.axhline(0.0, color="0.5", lw=0.8)
    for k, r in enumerate(sorted((r for r in results if r["rings_wrinkled"]),
                                 key=lambda r: r["delta"])):
        rho = np.array([g["rho"] for g in r["rings"]])
        err = np.array([g["error"] for g in r["rings"]])
        ax1.plot(rho, 100 * err, "o-", ms=4, mfc="none", color=colors[k], lw=0.8,
                 label=rf"$\delta = {r['delta']:.4g}$")
        ax1.axvline(r["rho_bar"], color=colors[k], ls=":", lw=1.0)
    ax1.set_xlabel(r"$\rho = r / \ell_p$   (dotted: $\bar\rho = 0.513\,\delta^{3/10}$)")
    ax1.set_ylabel(r"$m / m_{FT} - 1$  (%)")
    ax1.set_title("relative error per ring")
    ax1.legend(fontsize=8, frameon=False)
    return save_figure(fig, Path(out_dir) / f"profiles_{run['label']}.png")


def _wrinkle_key(run, delta):
    for d in run["wrinkles"]:
        if abs(d - delta) <= DEPTH_ATOL:
            return d
    raise KeyError(delta)


def collapse_figure(runs, out_dir) -> Path | None:
    cases = {}
    nus = set()
    for run in runs:
        for d, cols in run["wrinkles"].items():
            if run["tau"] is None or d <= 0:
                continue
            if np.any(np.asarray(cols.get("wrinkled", cols["m"] > 0), dtype=bool)):
                cases[(run["tau"], d)] = cols
                nus.add(run["nu"])
    if not cases:
        return None
    nu = nus.pop() if len(nus) == 1 else 0.3
    fig = plot_normalized(cases, nu=nu)
    return save_figure(fig, Path(out_dir) / "normalized_collapse.png")


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------

def _deflection_agreement(result):
    d = result.get("deflection_count") or {}
    if not d.get("n"):
        return "-"
    return f"{d['equal']} of {d['n']}"


def _pct(x, signed=False):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{100 * x:+.1f} %" if signed else f"{100 * x:.1f} %"


def _g(x, fmt=".3g"):
    return "-" if x is None else format(x, fmt)


def match_cases(runs) -> list[dict]:
    rows = []
    for tau, delta in PAPER_CASES:
        found = []
        for run in runs:
            if run["tau"] is None or not math.isclose(run["tau"], tau, rel_tol=TAU_RTOL):
                continue
            if not any(abs(d - delta) <= DEPTH_ATOL for d in run["depths"]):
                continue
            result = next((r for r in run["results"] if abs(r["delta"] - delta) <= DEPTH_ATOL),
                          None)
            if result is None:
                reached = run["delta_reached"]
                state = (f"partial: delta = {delta:g} not reached (status {run['status']}, "
                         f"deepest converged delta = {reached:.4g})")
                if _step_at(run, delta) is not None:
                    state = f"saved at delta = {delta:g} but not counted (no wrinkles.csv rows)"
            else:
                state = (f"{result['verdict']}" if result["rings_wrinkled"]
                         else "run, but no wrinkled rings at this depth")
                if run["status"] != "complete":
                    state += f" (run {run['status']})"
            if run["indenter"] != "flat":
                state += f" ({run['indenter']} indenter; the paper's runs used the 5 mm flat punch)"
            found.append(dict(run=run["label"], state=state))
        rows.append(dict(tau=tau, delta=delta, target=(tau, delta) in TARGET_CASES,
                         scene=CASE_SCENES[(tau, delta)], runs=found))
    return rows


def markdown(report) -> str:
    target = report["target"]
    lines = ["# femshell far-from-threshold (FT) validation report", "",
             f"Generated {report['generated']} by `validation/ft_report.py` from "
             f"{len(report['runs'])} run folder(s).", "",
             "Counted wave number m(rho) (`wrinkles.csv`, wrinkled rings only) against eq. radialM "
             "`m_FT = tau^1/2 rho (9.242 rho^2/delta + 0.329 delta^1/2/rho^3)^1/4`; error = "
             "m / m_FT - 1. Target (set for tau = 188 at delta = 5 and 15): every wrinkled ring "
             f"with rho > rho_bar = 0.513 delta^0.3 within {100 * target:.0f} % of eq. radialM. "
             "Other cases are graded against the same number for information only.", "",
             "## The paper's cases", "",
             "| tau | delta | target case | packaged scene | run folder(s) and result |",
             "|---|---|---|---|---|"]
    for case in report["paper_cases"]:
        found = "; ".join(f"`{f['run']}`: {f['state']}" for f in case["runs"]) or "**not run**"
        lines.append(f"| {case['tau']:g} | {case['delta']:g} | {'yes' if case['target'] else 'no'}"
                     f" | `{case['scene']}` | {found} |")
    lines.append("")
    if report.get("collapse_figure"):
        lines += ["## Normalized collapse (EQ:FFT_normalization)", "",
                  "`m (t/delta_dim)^1/2 = m [12(1-nu^2)]^1/4 / (tau delta)^1/2` against "
                  "`xi = rho/delta^1/2`, every run and depth; grey: "
                  "`1.743 [12(1-nu^2)]^1/4 xi^3/2`.", "",
                  f"![normalized collapse]({report['collapse_figure']})", ""]
    for run in report["runs"]:
        lines += _run_markdown(run, target)
    return "\n".join(lines) + "\n"


def _machine(run) -> str:
    m = run["summary"].get("machine") or {}
    parts = [str(m["processor"])] if m.get("processor") else []
    if m.get("cpus"):
        parts.append(f"{m['cpus']} CPUs")
    if m.get("threads"):
        parts.append(f"threads {m['threads']}")
    return ", ".join(parts)


def _run_markdown(run, target) -> list[str]:
    lines = [f"## Run `{run['label']}`", "", f"Folder `{run['path']}`."]
    if run["status"] != "complete":
        lines.append(f"**Partial run: status `{run['status']}`**"
                     + (f" ({run['summary'].get('error')})" if run["summary"].get("error") else "")
                     + f"; deepest converged delta = {run['delta_reached']:.4g}.")
    for p in run["problems"]:
        lines.append(f"- note: {p}")
    if run["tau"] is None:
        return lines + [""]
    mesh = run["mesh"]
    lines += ["", f"tau = {run['tau']:.6g}, nu = {run['nu']:g}, cap radius L/l_p = "
              f"{_g(run['cap_radius'], '.4g')}, indenter {run['indenter']}"
              + (f" (radius {run['punch_radius']:.4g} l_p)" if run["punch_radius"] else "")
              + f"; mesh {mesh.get('triangles', '?')} triangles, {mesh.get('dofs', '?')} dofs, "
              f"m_max {mesh.get('m_max', '?')} ({mesh.get('sectors', '?')} sectors); "
              f"branch following {'on' if run['follow'] else 'off'}.",
              f"Scene depths {run['depths']}; "
              + (f"not reached: {run['not_reached']}." if run["not_reached"] else
                 "all reached.")]
    cost = run.get("cost")
    if cost and cost["rows"]:
        lines += ["", "### Path cost", "",
                  "From steps.csv: steps, Newton iterations, factorizations (Newton's and the "
                  "stability checks', bisection and switch included), wall time"
                  + (f"; machine: {_machine(run)}" if _machine(run) else "") + ".", "",
                  "| stretch | steps | Newton | factorizations | wall s | slowest step s | kicks "
                  "| failed attempts (s) |",
                  "|---|---|---|---|---|---|---|---|"]
        for c in cost["rows"] + [cost["total"]]:
            name = f"**{c['stretch']}**" if c is cost["total"] else c["stretch"]
            lines.append(f"| {name} | {c['steps']} | {c['newton']} | "
                         f"{'-' if c['factorizations'] is None else c['factorizations']} | "
                         f"{c['wall_s']:.0f} | {c['max_step_s']:.0f} | {c['kicks']} | "
                         + (f"{c['failed']} ({c['failed_s']:.0f})" if c["failed"] else "0")
                         + " |")
        t = cost["timings"]
        if t.get("total_s"):
            lines += ["", f"Whole run (summary.json timings): {t['total_s']:.0f} s"
                      + (f", of which pressurize {t['pressurize_s']:.0f} s" if t.get("pressurize_s")
                         else "")
                      + (f", indent {t['indent_s']:.0f} s" if t.get("indent_s") else "") + "."]
    # onset
    lines += ["", "### Onset", ""]
    onset, nt = run["onset"], run.get("nt")
    lines += ["| | delta_c | m_c | bracket |", "|---|---|---|---|"]
    if onset:
        br = onset.get("bracket")
        lines.append(f"| femshell 2D (summary.json) | {_g(onset.get('delta_c'), '.5g')} | "
                     f"{onset.get('m_c', '-')} | "
                     f"{'-' if not br else f'[{br[0]:.8g}, {br[1]:.8g}]'} |")
    else:
        lines.append("| femshell 2D (summary.json) | not located (no \"onset\" in summary.json: "
                     "not a follow run, or not yet past the threshold) | - | - |")
    if nt is None:
        lines.append("| 1D NT, same cap | not computed (--no-nt) | - | - |")
    elif "error" in nt:
        lines.append(f"| 1D NT, same cap | failed: {nt['error']} | - | - |")
    else:
        lines.append(f"| 1D NT, same cap (`near_threshold_onset`) | {nt['delta_c']:.5g} | "
                     f"{nt['m_c']} | - |")
        if "delta_c_at_m_2d" in nt:
            lines.append(f"| 1D NT neutral depth of femshell's m = {nt['m_2d']} | "
                         f"{nt['delta_c_at_m_2d']:.5g} | {nt['m_2d']} | - |")
    pub = published_m_nt(run["tau"])
    if pub is not None:
        lines.append(f"| paper, published m_NT | - | {pub} | - |")
    if onset and nt and "error" not in nt and onset.get("delta_c"):
        text = (f"2D vs 1D: delta_c {100 * (onset['delta_c'] / nt['delta_c'] - 1):+.2f} %, "
                f"m_c {onset.get('m_c')} vs {nt['m_c']}")
        if "delta_c_at_m_2d" in nt:
            text += (f"; for the same m = {nt['m_2d']} the 1D neutral depth is "
                     f"{nt['delta_c_at_m_2d']:.5g}, so the 2D mode goes unstable "
                     f"{100 * (1 - onset['delta_c'] / nt['delta_c_at_m_2d']):.1f} % earlier than "
                     "the 1D analysis of the same cap: the 2D discretization is softer in that mode; a "
                     "mesh study ([mesh] level) would show whether it is resolution"
                     if onset["delta_c"] < nt["delta_c_at_m_2d"] else
                     f"; for the same m = {nt['m_2d']} the 1D neutral depth is "
                     f"{nt['delta_c_at_m_2d']:.5g}")
        lines += ["", text + "."]
    # per depth
    for r in run["results"]:
        lines += ["", f"### delta = {r['delta']:g}", ""]
        if r["rings_wrinkled"] == 0:
            lines.append(f"**No wrinkled rings** at delta = {r['delta']:g} "
                         f"({r['rings_counted']} rings counted); nothing to compare.")
            for n in r["notes"]:
                lines.append(f"- {n}")
            continue
        c, t, n = r["curvature"], r["tension"], r["normalized_curvature"]
        lines += [f"**{r['verdict']}** against the {100 * target:.0f} % target"
                  + ("" if r["target_case"] else " (information: not a target case)") + ".", "",
                  "| quantity | femshell | theory |", "|---|---|---|",
                  f"| wrinkled rings / counted | {r['rings_wrinkled']} / {r['rings_counted']} | - |",
                  f"| zone inner radius | {r['zone'][0]:.3g} | {r['theory_zone'][0]:.3g} "
                  "(1.17 delta^-1/2) |",
                  f"| zone outer radius | {r['zone'][1]:.3g} | {r['theory_zone'][1]:.3g} "
                  "(1.19 delta^1/2) |",
                  f"| rho_bar | - | {r['rho_bar']:.3g} |",
                  f"| rings with rho > rho_bar | {c['n']} | - |",
                  f"| span of those rings / predicted rho_bar .. outer edge | "
                  f"{_pct(r['coverage'])} | - |",
                  f"| median / max abs error, rho > rho_bar | {_pct(c['median_abs'])} / "
                  f"{_pct(c['max_abs'])} | - |",
                  f"| median signed error, rho > rho_bar | {_pct(c['median'], True)} | - |",
                  f"| rings within target, rho > rho_bar | {_pct(c['within'])} | - |",
                  f"| median / max abs error, rho <= rho_bar | {_pct(t['median_abs'])} / "
                  f"{_pct(t['max_abs'])} | - |",
                  f"| vs eqn:localMlaw on femshell's base state: median / max abs error, all "
                  f"wrinkled rings | {_pct(r['local_law']['median_abs'])} / "
                  f"{_pct(r['local_law']['max_abs'])} | - |",
                  f"| same, rho > rho_bar | {_pct(r['local_law_curvature']['median_abs'])} / "
                  f"{_pct(r['local_law_curvature']['max_abs'])} | - |",
                  f"| m_fft: median abs error, rho > rho_bar | "
                  f"{_pct(r['curvature_fft']['median_abs'])} | - |",
                  f"| rings where the troughs of W - <W> (m_W) equal the MPS count | "
                  f"{_deflection_agreement(r)} | - |",
                  f"| collapse m (t/delta_dim)^1/2 vs 1.743 [12(1-nu^2)]^1/4 xi^3/2: median "
                  f"signed error, rho > rho_bar | {_pct(n['median'], True)} | - |",
                  "", "Per ring (region: rho vs rho_bar; the collapse law is the curvature-only "
                  "EQ:FFT_normalization, so it undershoots eq. radialM in the tension region):", "",
                  "| rho | xi | region | m | m_fft | m_err | m_W | m_FT (radialM) | error | "
                  "m_local (localMlaw, own base state) | error | "
                  "m (t/delta_dim)^1/2 | collapse law |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for g in r["rings"]:
            flag = "" if g["in_theory_zone"] else " (outside zone)"
            lines.append(f"| {g['rho']:.3f} | {g['xi']:.3f} | {g['region']}{flag} | {g['m']:.4g} | "
                         f"{_g(g['m_fft'], 'd')} | {_g(g['m_err'], '.2g')} | "
                         f"{_g(g.get('m_W'), 'd')} | {g['m_ft']:.1f} | "
                         f"{_pct(g['error'], True)} | {_g(g['m_local'], '.1f')} | "
                         f"{_pct(g['error_local'], True)} | {g['normalized']:.3f} | "
                         f"{g['normalized_ft']:.3f} |")
        lines += ["", "Why it differs (computed from the numbers above):", ""]
        lines += [f"- {n}" for n in r["notes"]]
    if run.get("figure"):
        lines += ["", f"![m(rho) and errors, {run['label']}]({run['figure']})"]
    lines.append("")
    return lines


def build_report(run_dirs, out_dir, target=DEFAULT_TARGET, nt=True, local=True) -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = []
    for path in run_dirs:
        run = read_run(path)
        labels = {r["label"] for r in runs}
        if run["label"] in labels:  # two folders of one name: keep labels (and figures) apart
            run["label"] = f"{run['label']}-{len(runs)}"
        run["results"] = []
        run["cost"] = path_cost(run)
        if run["tau"] is not None:
            run["nt"] = near_threshold_reference(run) if nt and run["indenter"] in (
                "point", "flat") else None
            run["local_law"] = local_law(run) if local else {}
            for delta in sorted(run["wrinkles"]):
                if delta <= 0:
                    continue
                result = analyse_depth(run["wrinkles"][delta], run["tau"], delta, run["nu"],
                                       target, local=run["local_law"].get(delta))
                result["target_case"] = any(
                    math.isclose(run["tau"], t, rel_tol=TAU_RTOL) and abs(delta - d) <= DEPTH_ATOL
                    for t, d in TARGET_CASES)
                result["notes"] = explain(result, run["onset"], run.get("nt"),
                                          _step_at(run, delta))
                run["results"].append(result)
            counted = set(run["wrinkles"])
            for d in sorted(run["saved_steps"]):
                if d > 0 and not any(abs(d - c) <= DEPTH_ATOL for c in counted):
                    run["problems"].append(f"saved depth delta = {d:g} has no rows in "
                                           "wrinkles.csv (not counted)")
            m_nt = (run["onset"] or {}).get("m_c") or published_m_nt(run["tau"])
            fig = figure_for_run(run, run["results"], out_dir, m_nt=m_nt)
            run["figure"] = fig.name if fig else None
        runs.append(run)
    collapse = collapse_figure(runs, out_dir)
    report = dict(generated=datetime.datetime.now().isoformat(timespec="seconds"),
                  target=target, runs=runs, paper_cases=match_cases(runs),
                  collapse_figure=collapse.name if collapse else None)
    (out_dir / "report.md").write_text(markdown(report), encoding="utf-8")
    (out_dir / "report.json").write_text(json.dumps(_jsonable(report), indent=2) + "\n",
                                         encoding="utf-8")
    return report


def _jsonable(value):
    from femshell.io.rundir import _jsonable as plain

    return plain(value, drop=("wrinkles", "steps", "saved_steps", "summary", "local_law"))


def run_scenes(scenes, out_dir) -> list[Path]:
    """Run each scene with ``femshell run`` (a subprocess, one at a time); their folders."""
    folders = []
    for scene in scenes:
        folder = Path(out_dir) / "runs" / Path(scene).stem
        cmd = [sys.executable, "-m", "femshell.cli", "run", str(scene), "--out", str(folder)]
        if (folder / "scene.toml").exists():
            cmd.append("--resume")
        print("running:", " ".join(cmd), flush=True)
        rc = subprocess.call(cmd)
        if rc != 0:
            print(f"femshell run {scene} exited with {rc}; its folder is reported as it is",
                  file=sys.stderr)
        folders.append(folder)
    return folders


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="output folder of the report")
    parser.add_argument("runs", type=Path, nargs="*", help="run folders (femshell run --out)")
    parser.add_argument("--run", nargs="+", default=[], metavar="SCENE",
                        help="run these scenes first (femshell run), into OUT/runs/")
    parser.add_argument("--target", type=float, default=DEFAULT_TARGET,
                        help="relative error target over rho > rho_bar (default 0.15)")
    parser.add_argument("--no-nt", action="store_true",
                        help="skip the 1D near-threshold onset (it solves 1D problems)")
    parser.add_argument("--no-local-law", action="store_true",
                        help="skip eqn:localMlaw on the saved states (it rebuilds each run's mesh)")
    args = parser.parse_args(argv)
    run_dirs = list(args.runs) + run_scenes(args.run, args.out)
    if not run_dirs:
        parser.error("give at least one RUN_DIR or --run SCENE")
    report = build_report(run_dirs, args.out, target=args.target, nt=not args.no_nt,
                          local=not args.no_local_law)
    print(f"wrote {args.out / 'report.md'} and report.json ({len(report['runs'])} run(s))")
    return 0


if __name__ == "__main__":
    sys.exit(main())
