"""Work-precision study: error against wall time on the axisymmetric branch.

The paper's default cap (tau = 188.83, nu = 0.3, L / l_p = 14.967) is pressurized and indented by
a point indenter to delta = 1 (one depth only, to keep it cheap), for every deflection element
(Morley, Argyris) x in-plane element (P2, P1) x mesh level.  Each case records

* the wall time of ``pressurize`` + ``indent`` (``time.perf_counter``, a single run, including a
  retry at a looser Newton tolerance if the first one fails), and separately the set-up time
  (``ShellModel`` + ``clamped_edge``); the load average ``os.getloadavg()`` before and after;
* dofs, triangles, Newton iterations and indentation steps;
* the signed force error ``F_2D / F_1D - 1`` against :func:`femshell.reference.axisym.indentation_path`
  (converged to ~1e-8);
* the hoop-stress error ``max |sigma_tt,2D - sigma_tt,1D|`` on ``0.25 <= rho <= 6`` along the ray
  ``theta = 0``, relative to ``max |sigma_tt,1D|`` there (2D stress: the P1 L2 projection of
  ``ShellModel.probe``).

Meshes are those of ``validation/compare_1d.py`` (``indenter_recipe``, family ``resolved``, sized
for delta_max = 2), so the Morley/Argyris P2 forces can be checked against that study's table.
A case whose wall time, extrapolated from the previous level of the same variant as
``t_prev * (triangles / triangles_prev) ** 1.1`` (the exponent measured in compare_1d's Morley
point series), exceeds ``--max-predicted`` seconds is skipped; Argyris level 0 is skipped outright.

    python validation/work_precision.py [OUT_DIR] [--elements morley argyris] [--inplanes P2 P1]
        [--levels -2 -1 0] [--max-predicted 240] [--resume]

Writes ``report.json``, ``report.md`` and ``work_precision.png`` into OUT_DIR
(default ``validation/reports/work_precision``).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _load_compare_1d():
    spec = importlib.util.spec_from_file_location("compare_1d", HERE / "compare_1d.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


compare_1d = _load_compare_1d()

#: the default cap (compare_1d's E, t, R, p, L give these to round-off)
TAU = 188.83099019266635
NU = 0.3
CAP = 0.8 / 0.05345224838248488
DELTA = 1.0
INDENTER = "point"
PROFILE_RANGE = compare_1d.PROFILE_RANGE            # (0.25, 6.0)
N_PROBE = 400
#: time exponent in the number of triangles (compare_1d, Morley point, levels -1 -> 0 -> 1: 1.05, 1.06)
TIME_EXPONENT = 1.1
#: cases skipped without a prediction, and why
SKIP_ALWAYS = {("argyris", "P2", 0): "Argyris level 0 excluded by the study plan (run it with "
                                     "--no-plan-skips)",
               ("argyris", "P1", 0): "Argyris level 0 excluded by the study plan (run it with "
                                     "--no-plan-skips)"}


def reference(tau=TAU, nu=NU, cap=CAP, delta=DELTA):
    """The 1D reference at ``delta``: force and the hoop stress on the comparison ray."""
    from femshell.reference.axisym import indentation_path

    rho = np.linspace(PROFILE_RANGE[0], PROFILE_RANGE[1], N_PROBE)
    state = indentation_path([delta], tau, nu, cap_radius=cap, indenter=INDENTER)[0]
    return dict(delta=float(delta), force=float(state.force), rho=rho,
                sigma_tt=np.asarray(state.hoop_stress(rho), dtype=float))


def _warm_up():
    """Untimed: load the solver backend (MKL), build both elements once on the level -2 mesh."""
    from femshell.fem.mesh import polar_mesh
    from femshell.fem.model import ShellModel
    from femshell.solve.path import pressurize

    mesh = polar_mesh(compare_1d.indenter_recipe(CAP, TAU, -2, INDENTER))
    for element in ("morley", "argyris"):
        model = ShellModel(mesh, TAU, NU, element=element)
        pressurize(model, model.clamped_edge(), pressure_steps=1, rtol=1e-6)


def recipe(level):
    """compare_1d's resolved point-indenter recipe at ``level`` (sized for delta_max = 2)."""
    return compare_1d.indenter_recipe(CAP, TAU, level, INDENTER)


def run_case(element, inplane, level, ref=None, tau=TAU, nu=NU, cap=CAP, delta=DELTA):
    """One work-precision case; returns its record (a JSON-able dict)."""
    from femshell.fem.mesh import mesh_quality, polar_mesh
    from femshell.fem.model import ShellModel
    from femshell.solve.newton import NewtonFailure
    from femshell.solve.path import PathFailure, indent, pressurize

    if ref is None:
        ref = reference(tau, nu, cap, delta)
    rec = recipe(level)
    mesh = polar_mesh(rec)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    model = ShellModel(mesh, tau, nu, element=element, inplane=inplane)
    constraints = model.clamped_edge()
    t1 = time.perf_counter()
    counts = dict(newton=0, steps=0)

    def count(record, _x):
        counts["newton"] += int(record.get("newton_iterations", 0))
        counts["steps"] += 1

    attempts = 0
    for rtol in (1e-10, 1e-9):         # as compare_1d.run_case: Argyris can sit at a round-off floor
        attempts += 1
        counts.update(newton=0, steps=0)
        try:
            x_p = pressurize(model, constraints, rtol=rtol, on_step=count).state
            saved = indent(model, constraints, x_p, [delta], kind=INDENTER, rtol=rtol,
                           initial_step=0.5, on_step=count)
            break
        except (PathFailure, NewtonFailure):
            if rtol == 1e-9:
                raise
    wall = time.perf_counter() - t1
    load_after = os.getloadavg()
    (record, x), = saved
    force = float(record["force"])

    rho = np.asarray(ref["rho"])
    probed = model.probe(x, np.vstack([rho, 0 * rho]))     # theta = 0: hoop = yy
    sxx, syy, sxy = probed["stress"]
    stt = syy
    diff = np.abs(stt - np.asarray(ref["sigma_tt"]))
    scale = float(np.max(np.abs(ref["sigma_tt"])))
    k = int(np.argmax(diff))
    return dict(element=element, inplane=inplane, level=int(level), delta=float(delta),
                triangles=int(mesh_quality(mesh)["triangles"]), dofs=int(model.n_dofs),
                h_pole=float(rec.h_pole), setup_s=t1 - t0, wall_s=wall, rtol=rtol,
                attempts=attempts, newton_iterations=counts["newton"], path_steps=counts["steps"],
                loadavg_before=list(load_before), loadavg_after=list(load_after),
                force=force, force_1d=float(ref["force"]), force_error=force / ref["force"] - 1,
                hoop_error_abs=float(diff[k]), hoop_error=float(diff[k]) / scale,
                hoop_error_rho=float(rho[k]), hoop_scale_1d=scale)


def _predict(prev, level):
    """Wall time of ``level`` extrapolated from the previous level's record ``prev``."""
    from femshell.fem.mesh import mesh_quality, polar_mesh

    tri = mesh_quality(polar_mesh(recipe(level)))["triangles"]
    return prev["wall_s"] * (tri / prev["triangles"]) ** TIME_EXPONENT, int(tri)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=str(HERE / "reports" / "work_precision"))
    parser.add_argument("--elements", nargs="+", default=["morley", "argyris"])
    parser.add_argument("--inplanes", nargs="+", default=["P2", "P1"])
    parser.add_argument("--levels", type=int, nargs="+", default=[-2, -1, 0])
    parser.add_argument("--max-predicted", type=float, default=240.0,
                        help="skip a case whose predicted wall time exceeds this (s)")
    parser.add_argument("--resume", action="store_true",
                        help="reuse the cases already in OUT_DIR/report.json")
    parser.add_argument("--no-plan-skips", action="store_true",
                        help="run Argyris level 0 too (if its predicted time allows)")
    parser.add_argument("--report-only", action="store_true",
                        help="rewrite report.md and the figure from OUT_DIR/report.json")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "report.json"
    if args.report_only:
        old = json.loads(path.read_text())
        report(old["meta"], old["cases"], old["skipped"], out)
        return

    t_ref = time.perf_counter()
    ref = reference()
    t_ref = time.perf_counter() - t_ref
    meta = dict(tau=TAU, nu=NU, cap_radius=CAP, delta=DELTA, indenter=INDENTER,
                profile_range=list(PROFILE_RANGE), force_1d=ref["force"],
                hoop_scale_1d=float(np.max(np.abs(ref["sigma_tt"]))), reference_1d_s=t_ref,
                cpu_count=os.cpu_count(), machine=platform.platform(),
                python=platform.python_version(), time_exponent=TIME_EXPONENT,
                max_predicted_s=args.max_predicted,
                started=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    cases, skipped = [], []
    if args.resume and path.exists():
        old = json.loads(path.read_text())
        cases = old["cases"]
        meta["started"] = old["meta"].get("started", meta["started"])
    done = {(c["element"], c["inplane"], c["level"]) for c in cases}
    _warm_up()

    for el in args.elements:
        for ip in args.inplanes:
            prev = None
            for lv in sorted(args.levels):
                key = (el, ip, lv)
                if key in done:
                    prev = next(c for c in cases if (c["element"], c["inplane"], c["level"]) == key)
                    continue
                t_pred, tri = _predict(prev, lv) if prev is not None else (None, None)
                if key in SKIP_ALWAYS and not args.no_plan_skips:
                    reason = SKIP_ALWAYS[key]
                    if t_pred is not None:
                        reason += f"; predicted {t_pred:.0f} s on {tri} triangles"
                    skipped.append(dict(element=el, inplane=ip, level=lv, triangles=tri,
                                        predicted_s=t_pred, reason=reason))
                    continue
                if prev is not None:
                    if t_pred > args.max_predicted:
                        skipped.append(dict(element=el, inplane=ip, level=lv, triangles=tri,
                                            predicted_s=t_pred,
                                            reason=f"predicted {t_pred:.0f} s > "
                                                   f"{args.max_predicted:.0f} s"))
                        continue
                case = run_case(el, ip, lv, ref)
                cases.append(case)
                prev = case
                print(f"{el:8s} {ip} level {lv:2d} {case['triangles']:6d} tri {case['dofs']:7d} "
                      f"dofs  F err {case['force_error']:+.2e}  hoop err {case['hoop_error']:.2e}"
                      f"  {case['wall_s']:.1f} s (+{case['setup_s']:.1f} s setup)  load "
                      f"{case['loadavg_before'][0]:.2f}", flush=True)
                path.write_text(json.dumps(dict(meta=meta, cases=cases, skipped=skipped),
                                           indent=1))
    meta["finished"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    path.write_text(json.dumps(dict(meta=meta, cases=cases, skipped=skipped), indent=1))
    report(meta, cases, skipped, out)


def _fastest(cases, key, target):
    """Per variant, the cheapest case whose |error| in ``key`` is below ``target`` (or None)."""
    best = {}
    for c in cases:
        if abs(c[key]) <= target:
            v = (c["element"], c["inplane"])
            if v not in best or c["wall_s"] < best[v]["wall_s"]:
                best[v] = c
    return sorted(best.values(), key=lambda c: c["wall_s"])


def _choose(cases):
    """The 'what to choose' paragraph, derived from the numbers."""
    lines = []
    for key, name, targets in (("force_error", "force", (1e-2, 1e-3, 1e-4)),
                               ("hoop_error", "hoop stress", (1e-2, 5e-3))):
        for target in targets:
            winners = _fastest(cases, key, target)
            if not winners:
                lines.append(f"- {name} error <= {target:.0e}: reached by no case run.")
                continue
            w = winners[0]
            rest = ", ".join(f"{c['element']}/{c['inplane']} level {c['level']} {c['wall_s']:.0f} s"
                             for c in winners[1:])
            lines.append(f"- {name} error <= {target:.0e}: fastest {w['element']}/{w['inplane']} "
                         f"level {w['level']} ({abs(w[key]):.1e} in {w['wall_s']:.1f} s)"
                         + (f"; then {rest}" if rest else "") + ".")
    return lines


def report(meta, cases, skipped, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = [(e, i) for e in ("morley", "argyris") for i in ("P2", "P1")
                if any(c["element"] == e and c["inplane"] == i for c in cases)]
    rows = sorted(cases, key=lambda c: (variants.index((c["element"], c["inplane"])), c["level"]))
    lines = [f"# Work-precision: error against wall time (tau = {meta['tau']:.2f}, nu = {meta['nu']}, "
             f"L/l_p = {meta['cap_radius']:.3f}, point indenter, delta = {meta['delta']:g})", "",
             "Written by `validation/work_precision.py`.  Axisymmetric branch only: the 2D model "
             "against the converged 1D solution (`femshell.reference.axisym.indentation_path`, converged to "
             f"~1e-8; F_1D(delta = 1) = {meta['force_1d']:.8f}, computed in "
             f"{meta['reference_1d_s']:.1f} s).  Meshes: compare_1d's `resolved` point-indenter "
             "recipe (`indenter_recipe`, sized for delta_max = 2, pole spacing 0.25 tau^(-3/2) "
             "2^-level), so the P2 forces repeat compare_1d's delta = 1 column.", "",
             "**Timing caveat.**  Each wall time is a *single run* on a shared 2-core VM while "
             "other jobs ran (a long background run and more: load averages 4-5 on 2 cores, "
             "before each case in the table); `wall s` is `pressurize` + `indent` to delta = 1 (`time.perf_counter`), "
             "`setup s` the `ShellModel` construction + `clamped_edge` (assembly of the constant "
             "matrices), not in the plot.  The load changed little during the study, so ratios "
             "between variants are more trustworthy than absolute times (which a quiet machine "
             "would roughly halve).", "",
             f"Force error: signed F_2D / F_1D - 1.  Hoop error: max |sigma_tt,2D - sigma_tt,1D| on "
             f"{meta['profile_range'][0]} <= rho <= {meta['profile_range'][1]} along theta = 0, "
             f"relative to max |sigma_tt,1D| there (= {meta['hoop_scale_1d']:.4f} p R); 2D stress = "
             "P1 L2 projection (`ShellModel.probe`); `at rho` is where the max occurs.", "",
             "| element | in-plane | level | triangles | dofs | F error | hoop error | at rho | "
             "wall s | setup s | Newton its / steps | load avg (1, 5, 15 min) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in rows:
        la = c["loadavg_before"]
        lines.append(f"| {c['element']} | {c['inplane']} | {c['level']} | {c['triangles']} | "
                     f"{c['dofs']} | {c['force_error']:+.2e} | {c['hoop_error']:.2e} | "
                     f"{c['hoop_error_rho']:.2f} | {c['wall_s']:.1f} | {c['setup_s']:.1f} | "
                     f"{c['newton_iterations']} / {c['path_steps']} | "
                     f"{la[0]:.2f}, {la[1]:.2f}, {la[2]:.2f} |")
    lines.append("")
    if skipped:
        lines += ["Skipped:", ""]
        for s in skipped:
            lines.append(f"- {s['element']}/{s['inplane']} level {s['level']}: {s['reason']}.")
        lines.append("")

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    style = {("morley", "P2"): "o-", ("morley", "P1"): "o--",
             ("argyris", "P2"): "s-", ("argyris", "P1"): "s--"}
    for v in variants:
        vr = [c for c in rows if (c["element"], c["inplane"]) == v]
        t = np.array([c["wall_s"] for c in vr])
        for ax, key in zip(axes, ("force_error", "hoop_error")):
            e = np.array([abs(c[key]) for c in vr])
            line, = ax.loglog(t, e, style.get(v, "x-"), label=f"{v[0]} + {v[1]}")
            for c, ti, ei in zip(vr, t, e):
                ax.annotate(f"{c['level']}", (ti, ei), textcoords="offset points", xytext=(4, 4),
                            fontsize=8, color=line.get_color())
    axes[0].axhline(1e-3, color="0.6", lw=0.8, ls=":")
    axes[0].set_ylabel("|F_2D / F_1D - 1| at delta = 1")
    axes[1].set_ylabel("max |s_tt,2D - s_tt,1D| / max |s_tt,1D|")
    for ax, title in zip(axes, ("force at delta = 1", "hoop stress, theta = 0, 0.25 <= rho <= 6")):
        ax.set_xlabel("wall time of pressurize + indent, s (single run, loaded 2-core VM)")
        ax.set_title(title + " (labels: level)", fontsize=10)
        ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    fig.tight_layout()
    fig.savefig(out / "work_precision.png", dpi=130)
    plt.close(fig)
    lines += ["![error against wall time](work_precision.png)", "", "## What to choose", "",
              "Cheapest case per accuracy target (wall time of pressurize + indent):", ""]
    lines += _choose(cases)
    lines += [""]
    notes = out / "notes.md"
    if notes.exists():                      # hand-written reading of the numbers, kept on re-runs
        lines += [notes.read_text().strip(), ""]
    lines += ["## Wrinkled state", "",
              "The issue's second half -- m(rho) and the energy of a wrinkled state against a "
              "finest-mesh reference -- is `validation/work_precision_wrinkled.py` "
              "(report: `validation/reports/work_precision_wrinkled/`).", ""]
    (out / "report.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
