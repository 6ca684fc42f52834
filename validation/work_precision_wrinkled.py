"""Work-precision study on a wrinkled state: error against wall time past the wrinkling threshold.

The small cap of tests/test_follow.py (tau = 60, nu = 0.3, L / l_p = 6; 1D near-threshold onset
delta_c = 3.636, m_c = 10) is pressurized and indented by a point indenter to delta = 5 with
``[wrinkling] follow = true``: femshell locates the onset, leaves the axisymmetric branch there and
follows a wrinkled minimum to delta = 5.  The scene (``scene_text``) is run by
:func:`femshell.run.run_scene` for every deflection element (Morley, Argyris) x in-plane element
(P2, P1) x mesh level of the study plan (``PLAN``).  Each case records

* the wall time of ``run_scene`` (``time.perf_counter``, a single run: mesh (cached per run folder),
  model, pressurize, indent with the follower, the wrinkle counts of the saved depths), and the load
  average ``os.getloadavg()`` before and after;
* triangles, dofs, Newton iterations: the sum of ``steps.csv``'s ``newton_iterations``
  (converged steps, including the damped Newton after a perturbation; failed attempts whose step
  was halved and the onset bisection's solves are not counted), the onset (``delta_c``, ``m_c`` of
  ``summary.json``);
* at each saved depth: energy and force (``steps.csv``), the wave number of the state, and the
  ring-by-ring wrinkle count m(rho) (``wrinkles.csv``), its wrinkled zone and dominant m.

The errors are taken against the *reference*: the finest Morley + P2 case that finished (or
``--reference-level``): relative energy error ``|E - E_ref| / |E_ref|``, relative force error, and
the m(rho) error -- the median over the rings both runs call wrinkled of ``|m - m_ref| / m_ref``
(:func:`m_rho_error`; the rings are the same in every run: ``wrinkle_radii(delta, cap)``).  The
reference is chosen, and the errors computed, when the report is written, so a reference run added
later (``--resume``) updates every row.

Run folders are kept under WORK (default ``/tmp/wpw``), one per case (``morley-P2-L0`` ...), each
with a ``wp_case.json`` holding the timing; ``--report-only`` rebuilds report.json, report.md and
the figure from those folders without running anything.  A case whose predicted wall time
(``t_prev * (triangles / triangles_prev) ** 1.1`` from the previous level of the variant, or the
Morley + P2 case of the same level times ``VARIANT_COST``) exceeds ``--max-predicted`` seconds, or
would end after ``--deadline``, is skipped; a case whose run fails is reported with its message.

    python validation/work_precision_wrinkled.py [OUT_DIR] [--work /tmp/wpw]
        [--cases morley:P2:-1 morley:P2:0 ...] [--max-predicted 2400] [--deadline 23:55]
        [--reference-level 1] [--resume] [--report-only]

Writes ``report.json``, ``report.md`` and ``work_precision_wrinkled.png`` into OUT_DIR
(default ``validation/reports/work_precision_wrinkled``).
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import platform
import statistics
import time
from collections import Counter
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

TAU = 60.0
NU = 0.3
CAP = 6.0
INDENTER = "point"
DEPTHS = (4.0, 5.0)
DELTA = 5.0                     # the compared wrinkled state
#: the scene's m_max: the smallest femshell accepts for wrinkles at delta = 5 on this cap (the
#: edge prediction 2.26 tau^(1/2) delta^(1/2) = 40; tests/test_follow.py's 24 is refused there)
M_MAX = 40
#: 1D near-threshold onset of this cap (near_threshold_onset(60, 0.3, cap_radius=6))
NT_DELTA_C, NT_M_C = 3.6358, 10
#: the study plan, cheapest first within a variant (element, inplane, level)
PLAN = [("morley", "P2", -1), ("argyris", "P2", -1), ("morley", "P2", 0), ("morley", "P2", 1),
        ("morley", "P1", -1), ("morley", "P1", 0), ("argyris", "P2", 0), ("morley", "P1", 1),
        ("morley", "P2", 2)]
#: time exponent in the number of triangles (validation/work_precision.py, from compare_1d)
TIME_EXPONENT = 1.1
#: wall-time factor of a variant against Morley + P2 on the same mesh, for a first prediction
#: (work_precision: Argyris 3-3.6x Morley; P1 in-plane about as costly as P2)
VARIANT_COST = {("morley", "P2"): 1.0, ("morley", "P1"): 1.0, ("argyris", "P2"): 3.5,
                ("argyris", "P1"): 3.5}
#: tolerance of matching two runs' rings by radius (they come from the same wrinkle_radii)
RHO_RTOL = 1e-6


def scene_text(element, inplane, level, depths=DEPTHS):
    """The TOML text of one case (tests/test_follow.py's tau = 60 follow scene, to delta = 5)."""
    return f"""
name = "wpw-{element}-{inplane}-L{level}"
[shell]
tau = {TAU}
nu = {NU}
cap_radius = {CAP}
[indenter]
kind = "{INDENTER}"
depths = [{", ".join(f"{d:.1f}" for d in depths)}]
[mesh]
element = "{element}"
inplane = "{inplane}"
level = {int(level)}
m_max = {M_MAX}
[solver]
initial_step = 1.0
max_step = 1.5
[outputs]
wrinkles = true
fiber = "bottom"
vtk = false
plots = false
stability = false
[wrinkling]
follow = true
onset_tol = 1e-2
"""


def parse(element, inplane, level):
    import tomllib

    from femshell.io.scene import parse_scene

    return parse_scene(tomllib.loads(scene_text(element, inplane, level)))


def energy_pressurized_1d(tau=TAU, nu=NU, cap=CAP):
    """Energy of the pressurized (delta = 0) cap by the converged 1D solver (~1 s): an exact
    value for the 2D ``E_p``, which every case's total energy carries."""
    from femshell.reference.axisym import solve_cap

    return float(solve_cap(tau, nu, cap, 0.0).energy)


def case_dir(work, element, inplane, level) -> Path:
    return Path(work) / f"{element}-{inplane}-L{int(level)}"


# --------------------------------------------------------------------------------------------
# Pure comparison functions (tested in tests/test_work_precision_wrinkled.py)
# --------------------------------------------------------------------------------------------

def _truthy(value) -> bool:
    return str(value).strip().lower() in ("true", "1", "yes")


def rings_at(rows, delta):
    """The wrinkles.csv rows of depth ``delta`` as ``(rho, m, wrinkled)`` arrays."""
    sel = [r for r in rows if abs(float(r["delta"]) - delta) <= 1e-9]
    rho = np.array([float(r["rho"]) for r in sel])
    m = np.array([int(float(r["m"])) for r in sel])
    wrinkled = np.array([_truthy(r["wrinkled"]) for r in sel], dtype=bool)
    return rho, m, wrinkled


def dominant_m(rows, delta):
    """The most frequent m over the wrinkled rings at ``delta`` (ties: the smaller m), or None."""
    _, m, w = rings_at(rows, delta)
    if not w.any():
        return None
    counts = Counter(m[w].tolist())
    top = max(counts.values())
    return int(min(k for k, v in counts.items() if v == top))


def zone(rows, delta):
    """``(inner, outer)`` radius of the wrinkled rings at ``delta`` (nan, nan if none)."""
    rho, _, w = rings_at(rows, delta)
    if not w.any():
        return (math.nan, math.nan)
    return (float(rho[w].min()), float(rho[w].max()))


def m_rho_error(rows, ref_rows, delta):
    """The m(rho) error at ``delta`` of a wrinkles table against the reference table.

    Rings are matched by radius (relative ``RHO_RTOL``); over the rings *both* tables call
    wrinkled, returns ``dict(median=median |m - m_ref| / m_ref, max=..., rings=n_common,
    exact=fraction with m == m_ref, only_run=n, only_ref=n)`` (the last two: rings wrinkled in one
    table only).  ``median`` is nan when no ring is wrinkled in both.
    """
    rho, m, w = rings_at(rows, delta)
    rho_r, m_r, w_r = rings_at(ref_rows, delta)
    rel, only_run, only_ref = [], 0, 0
    matched_ref = set()
    for r, mi, wi in zip(rho, m, w):
        j = np.flatnonzero(np.abs(rho_r - r) <= RHO_RTOL * max(abs(r), 1.0))
        if j.size == 0:
            only_run += int(wi)
            continue
        j = int(j[0])
        matched_ref.add(j)
        if wi and w_r[j]:
            rel.append(abs(int(mi) - int(m_r[j])) / int(m_r[j]))
        elif wi:
            only_run += 1
        elif w_r[j]:
            only_ref += 1
    only_ref += sum(1 for j in range(rho_r.size) if j not in matched_ref and w_r[j])
    if not rel:
        return dict(median=math.nan, max=math.nan, rings=0, exact=math.nan, only_run=only_run,
                    only_ref=only_ref)
    return dict(median=float(statistics.median(rel)), max=float(max(rel)), rings=len(rel),
                exact=float(np.mean(np.array(rel) == 0.0)), only_run=only_run, only_ref=only_ref)


def relative_error(value, ref):
    """``|value - ref| / |ref|`` (nan if either is missing)."""
    if value is None or ref is None or not math.isfinite(value) or not math.isfinite(ref):
        return math.nan
    return abs(value - ref) / abs(ref)


def choose_reference(cases, level=None):
    """The reference case: Morley + P2 at ``level``, else the finest finished Morley + P2."""
    ok = [c for c in cases if c.get("status") == "complete"
          and (c["element"], c["inplane"]) == ("morley", "P2")]
    if level is not None:
        ok = [c for c in ok if c["level"] == level]
    return max(ok, key=lambda c: c["level"]) if ok else None


# --------------------------------------------------------------------------------------------
# Reading a run folder
# --------------------------------------------------------------------------------------------

def _read_csv(path):
    with Path(path).open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _float(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def read_run(folder):
    """The measured record of one run folder (summary.json, steps.csv, wrinkles.csv,
    wp_case.json); JSON-able, without the errors against the reference."""
    folder = Path(folder)
    timing = json.loads((folder / "wp_case.json").read_text())
    rec = dict(timing)
    summary_path = folder / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    mesh = summary.get("mesh", {})
    rec.update(triangles=mesh.get("triangles"), dofs=mesh.get("dofs"),
               sectors=mesh.get("sectors"), summary_status=summary.get("status"),
               timings=summary.get("timings", {}))
    onset = summary.get("onset") or {}
    rec["onset"] = {k: onset.get(k) for k in ("delta_c", "m_c", "bracket", "mode_delta",
                                              "negative", "m_departure", "wall_s")} \
        if onset else None
    steps = _read_csv(folder / "steps.csv") if (folder / "steps.csv").exists() else []
    rec["newton_iterations"] = int(sum(_float(r.get("newton_iterations")) for r in steps
                                       if math.isfinite(_float(r.get("newton_iterations")))))
    indent_rows = [r for r in steps if r.get("stage") == "indent"]
    press = [r for r in steps if r.get("stage") == "pressurize"]
    rec["energy_pressurized"] = _float(press[-1]["energy"]) if press else math.nan
    rec["indent_steps"] = len(indent_rows)
    rec["kicks"] = int(sum(_float(r.get("kicks")) for r in indent_rows
                           if math.isfinite(_float(r.get("kicks")))))
    rec["saddles_kept"] = sum(1 for r in indent_rows if r.get("minimum") == "False")
    wrinkles = _read_csv(folder / "wrinkles.csv") if (folder / "wrinkles.csv").exists() else []
    rec["depths"] = {}
    for d in DEPTHS:
        row = next((r for r in indent_rows if abs(_float(r["delta"]) - d) <= 1e-9), None)
        if row is None:
            continue
        inner, outer = zone(wrinkles, d)
        _, m, w = rings_at(wrinkles, d)
        rec["depths"][f"{d:g}"] = dict(
            energy=_float(row.get("energy")), force=_float(row.get("force")),
            wave_number=row.get("wave_number"), branch=row.get("branch"),
            minimum=row.get("minimum"), dominant_m=dominant_m(wrinkles, d), zone=[inner, outer],
            wrinkled_rings=int(w.sum()), rings=int(m.size),
            m_values=sorted(set(m[w].tolist())))
    rec["wrinkles"] = wrinkles          # dropped from report.json (kept in the run folder)
    return rec


def compare(case, ref):
    """Errors of ``case`` against the reference record ``ref`` at every common saved depth."""
    errs = {}
    if case.get("status") != "complete" or ref is None:
        return errs
    for key, d in case["depths"].items():
        r = ref["depths"].get(key)
        if r is None:
            continue
        m_err = m_rho_error(case["wrinkles"], ref["wrinkles"], float(key))
        work = d["energy"] - case["energy_pressurized"]
        work_ref = r["energy"] - ref["energy_pressurized"]
        errs[key] = dict(energy_error=relative_error(d["energy"], r["energy"]),
                         work_error=relative_error(work, work_ref),
                         force_error=relative_error(d["force"], r["force"]),
                         m_error=m_err["median"], m_error_max=m_err["max"],
                         m_rings=m_err["rings"], m_exact=m_err["exact"],
                         m_only_run=m_err["only_run"], m_only_ref=m_err["only_ref"],
                         dominant_agrees=(d["dominant_m"] is not None
                                          and d["dominant_m"] == r["dominant_m"]))
    return errs


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------

def run_case(element, inplane, level, work, predicted_s=None):
    """Run one case into its folder under ``work``; write ``wp_case.json`` there; return
    :func:`read_run` of it.  A failed run is recorded with its message (status "failed")."""
    from femshell.run import run_scene

    folder = case_dir(work, element, inplane, level)
    scene = parse(element, inplane, level)
    load_before = os.getloadavg()
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    status, error = "complete", None
    try:
        run_scene(scene, folder, overwrite=True)
    except Exception as err:            # noqa: BLE001 -- the failure goes into the report
        status, error = "failed", f"{type(err).__name__}: {err}"
    wall = time.perf_counter() - t0
    timing = dict(element=element, inplane=inplane, level=int(level), status=status, error=error,
                  wall_s=wall, predicted_s=predicted_s, loadavg_before=list(load_before),
                  loadavg_after=list(os.getloadavg()), started=started,
                  threads=dict(MKL_NUM_THREADS=os.environ.get("MKL_NUM_THREADS"),
                               OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS")))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "wp_case.json").write_text(json.dumps(timing, indent=1))
    return read_run(folder)


def _triangles(element, inplane, level):
    from femshell.fem.mesh import load_or_build, mesh_quality
    from femshell.run import mesh_recipe

    return int(mesh_quality(load_or_build(mesh_recipe(parse(element, inplane, level))))
               ["triangles"])


def predict(key, cases):
    """Predicted wall time of ``key`` from the finished cases (None if nothing to go by)."""
    el, ip, lv = key
    ok = [c for c in cases if c.get("status") == "complete" and c.get("triangles")]
    same = [c for c in ok if (c["element"], c["inplane"]) == (el, ip) and c["level"] < lv]
    tri = _triangles(el, ip, lv)
    if same:
        prev = max(same, key=lambda c: c["level"])
        return prev["wall_s"] * (tri / prev["triangles"]) ** TIME_EXPONENT, tri
    base = [c for c in ok if (c["element"], c["inplane"]) == ("morley", "P2")]
    if base:
        prev = min(base, key=lambda c: abs(c["level"] - lv))
        factor = VARIANT_COST.get((el, ip), 1.0)
        return factor * prev["wall_s"] * (tri / prev["triangles"]) ** TIME_EXPONENT, tri
    return None, tri


def _deadline(text):
    """Today's ``HH:MM`` UTC as an aware datetime (None for None)."""
    if text is None:
        return None
    hh, mm = (int(v) for v in text.split(":"))
    now = datetime.datetime.now(datetime.timezone.utc)
    return now.replace(hour=hh, minute=mm, second=0, microsecond=0)


def _records(work, keys):
    """The records of the cases whose run folders (with wp_case.json) exist under ``work``."""
    out = []
    for key in keys:
        folder = case_dir(work, *key)
        if (folder / "wp_case.json").exists():
            out.append(read_run(folder))
    return out


def _write(out, meta, cases, skipped, reference_level):
    ref = choose_reference(cases, reference_level)
    for c in cases:
        c["errors"] = compare(c, ref) if ref is not None and c is not ref else {}
    meta["reference"] = (None if ref is None else
                         dict(element=ref["element"], inplane=ref["inplane"], level=ref["level"],
                              triangles=ref["triangles"], wall_s=ref["wall_s"]))
    slim = [{k: v for k, v in c.items() if k != "wrinkles"} for c in cases]
    (Path(out) / "report.json").write_text(json.dumps(dict(meta=meta, cases=slim, skipped=skipped),
                                                      indent=1, default=_json_default))
    report(meta, cases, skipped, ref, Path(out))


def _json_default(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    raise TypeError(type(v))


def _key(text):
    el, ip, lv = text.split(":")
    return (el, ip, int(lv))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?",
                        default=str(HERE / "reports" / "work_precision_wrinkled"))
    parser.add_argument("--work", default="/tmp/wpw", help="folder of the kept run folders")
    parser.add_argument("--cases", nargs="+", type=_key,
                        default=PLAN, help="element:inplane:level, in the order to run")
    parser.add_argument("--max-predicted", type=float, default=2400.0,
                        help="skip a case whose predicted wall time exceeds this (s)")
    parser.add_argument("--deadline", default=None,
                        help="HH:MM UTC today: skip a case predicted to end after it")
    parser.add_argument("--reference-level", type=int, default=None,
                        help="Morley + P2 level of the reference (default: finest finished)")
    parser.add_argument("--resume", action="store_true",
                        help="reuse the cases already in OUT_DIR/report.json (their run folders)")
    parser.add_argument("--report-only", action="store_true",
                        help="rebuild report.json, report.md and the figure from the run folders")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "report.json"
    work = Path(args.work)
    os.environ.setdefault("FEMSHELL_MESH_CACHE", str(work / "meshes"))
    old = json.loads(path.read_text()) if path.exists() and (args.resume or args.report_only) \
        else None
    meta = dict(tau=TAU, nu=NU, cap_radius=CAP, indenter=INDENTER, depths=list(DEPTHS),
                delta=DELTA, m_max=M_MAX, nt_delta_c=NT_DELTA_C, nt_m_c=NT_M_C, work=str(work),
                cpu_count=os.cpu_count(), machine=platform.platform(),
                processor=platform.processor(), python=platform.python_version(),
                time_exponent=TIME_EXPONENT, max_predicted_s=args.max_predicted,
                deadline=args.deadline, scene_template=scene_text("ELEMENT", "INPLANE", 0),
                started=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    meta["energy_pressurized_1d"] = (old["meta"].get("energy_pressurized_1d") if old else None) \
        or energy_pressurized_1d()
    if old is not None:
        meta["started"] = old["meta"].get("started", meta["started"])
        meta["finished"] = old["meta"].get("finished")
    keys = list(dict.fromkeys(list(args.cases) + [k for k in PLAN if k not in args.cases]))
    if old is not None:
        keys += [(c["element"], c["inplane"], c["level"]) for c in old["cases"]
                 if (c["element"], c["inplane"], c["level"]) not in keys]
    if args.report_only:
        cases = _records(work, keys)
        skipped = old["skipped"] if old else []
        done = {(c["element"], c["inplane"], c["level"]) for c in cases}
        skipped = [s for s in skipped if (s["element"], s["inplane"], s["level"]) not in done]
        _write(out, meta, cases, skipped, args.reference_level)
        return

    cases, skipped = [], []
    if args.resume:         # the cases of report.json, and any run folder finished since
        cases = _records(work, keys)
        skipped = [s for s in (old or {}).get("skipped", [])
                   if (s["element"], s["inplane"], s["level"]) not in
                   {(c["element"], c["inplane"], c["level"]) for c in cases}]
    done = {(c["element"], c["inplane"], c["level"]) for c in cases}
    deadline = _deadline(args.deadline)
    for key in args.cases:
        if key in done:
            continue
        t_pred, tri = predict(key, cases)
        now = datetime.datetime.now(datetime.timezone.utc)
        reason = None
        if t_pred is not None and t_pred > args.max_predicted:
            reason = f"predicted {t_pred:.0f} s on {tri} triangles > {args.max_predicted:.0f} s"
        elif (t_pred is not None and deadline is not None
              and now + datetime.timedelta(seconds=t_pred) > deadline):
            reason = (f"predicted {t_pred:.0f} s on {tri} triangles would end after the "
                      f"deadline {args.deadline} UTC (started at {now:%H:%M} UTC)")
        if reason is not None:
            skipped = [s for s in skipped if (s["element"], s["inplane"], s["level"]) != key]
            skipped.append(dict(element=key[0], inplane=key[1], level=key[2], triangles=tri,
                                predicted_s=t_pred, reason=reason))
            print(f"skip {key}: {reason}", flush=True)
            _write(out, meta, cases, skipped, args.reference_level)
            continue
        print(f"run {key}: {tri} triangles, predicted "
              f"{'?' if t_pred is None else f'{t_pred:.0f}'} s", flush=True)
        case = run_case(*key, work, predicted_s=t_pred)
        cases.append(case)
        skipped = [s for s in skipped if (s["element"], s["inplane"], s["level"]) != key]
        d = case["depths"].get(f"{DELTA:g}", {})
        print(f"{key[0]:8s} {key[1]} level {key[2]:2d} {case['triangles']} tri {case['dofs']} "
              f"dofs {case['status']} {case['wall_s']:.1f} s  E {d.get('energy')}  "
              f"m {d.get('dominant_m')}  onset {case['onset'] and case['onset']['delta_c']}  "
              f"load {case['loadavg_before'][0]:.2f}" + (f"  {case['error']}" if case['error']
                                                           else ""), flush=True)
        _write(out, meta, cases, skipped, args.reference_level)
    meta["finished"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    _write(out, meta, cases, skipped, args.reference_level)


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------

def _fmt(v, spec=".2e"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def report(meta, cases, skipped, ref, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = [("morley", "P2"), ("morley", "P1"), ("argyris", "P2"), ("argyris", "P1")]
    rows = sorted(cases, key=lambda c: (order.index((c["element"], c["inplane"])), c["level"]))
    dk = f"{meta['delta']:g}"
    loads = [c["loadavg_before"][0] for c in cases] + [c["loadavg_after"][0] for c in cases]
    lines = [f"# Work-precision on a wrinkled state (tau = {meta['tau']:g}, nu = {meta['nu']}, "
             f"L/l_p = {meta['cap_radius']:g}, point indenter, delta = {meta['delta']:g})", "",
             "Written by `validation/work_precision_wrinkled.py` (the wrinkled-state half of the "
             "performance issue's work-precision item; the axisymmetric half is "
             "`validation/reports/work_precision/`).  The scene is tests/test_follow.py's tau = 60 "
             f"follow scene, but with `m_max = {meta.get('m_max', M_MAX)}` (the smallest "
             "femshell accepts for wrinkle counts at delta = 5; the test's 24 is refused), "
             "`initial_step = 1`, `max_step = 1.5`, "
             "`onset_tol = 1e-2`, indented to delta = 5 with `[wrinkling] follow = true`, "
             "`[outputs] wrinkles = true`, `fiber = \"bottom\"`; saved depths "
             f"{meta['depths']}.  1D near-threshold onset of this cap: delta_c = "
             f"{meta['nt_delta_c']}, m_c = {meta['nt_m_c']}.  Run folders: `{meta['work']}/`.", ""]
    if ref is None:
        lines += ["**No reference**: no Morley + P2 case finished.", ""]
    else:
        lines += [f"**Reference**: Morley + P2 level {ref['level']} ({ref['triangles']} triangles, "
                  f"{ref['dofs']} dofs, {ref['wall_s']:.0f} s), the finest Morley + P2 case that "
                  "finished.  Errors at delta = 5: energy `|E - E_ref| / |E_ref|`, the same for "
                  "the indentation work `E(5) - E_p` (E_p: the pressurized state's energy; "
                  "E(5) itself passes through zero near delta = 4.85, which inflates the relative "
                  "energy error); `E_p - E_p,1D`: the pressurized state's energy minus "
                  f"the converged 1D solver's ({meta.get('energy_pressurized_1d', math.nan):.6f}), "
                  "an exact check of the offset every total energy carries; force error "
                  "`|F - F_ref| / |F_ref|` (steps.csv); m(rho): the median over the rings both "
                  "runs call wrinkled of `|m - m_ref| / m_ref` (wrinkles.csv; `rings` = how many; "
                  "`+run/+ref` = rings wrinkled in one run only); `dom. m` = the most frequent m "
                  "over the wrinkled rings (`ok` if it equals the reference's); `Newton its`: the sum of steps.csv's "
                  "`newton_iterations` (converged steps with their post-perturbation damped "
                  "Newton; failed, halved attempts and the onset bisection not counted -- the wall "
                  "time has them); `state at 5`: "
                  "whether the follower ended on a minimum or kept a saddle (steps.csv "
                  "`minimum`).", ""]
    lines += [f"**Timing caveat.**  Each wall time is a *single run* of `run_scene` "
              f"(`time.perf_counter`: mesh, model, pressurize, the followed indentation with its "
              f"inertia checks and onset bisection, wrinkle counts) on a shared "
              f"{meta['cpu_count']}-core machine ({meta['machine']}) while other heavy jobs ran "
              f"(1-min load average {min(loads):.2f}-{max(loads):.2f} before/after the cases, "
              "table column `load`), with MKL_NUM_THREADS = OMP_NUM_THREADS = 1.  Ratios between "
              "variants are more trustworthy than absolute times." if cases else
              "No case was run.", ""]
    lines += ["| element | in-plane | level | triangles | dofs | status | wall s | Newton its / "
              "indent steps | delta_c | m_c | E_p - E_p,1D | E(5) | E error | E(5) - E_p error | F error | m(rho) error (rings, "
              "+run/+ref) | dom. m | zone rho | state at 5 | load before / after |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in rows:
        la, lb = c["loadavg_before"], c["loadavg_after"]
        load = f"{la[0]:.2f} / {lb[0]:.2f}"
        if c["status"] != "complete":
            lines.append(f"| {c['element']} | {c['inplane']} | {c['level']} | "
                         f"{c.get('triangles') or '-'} | {c.get('dofs') or '-'} | **failed**: "
                         f"{c['error']} | {c['wall_s']:.0f} | - | - | - | - | - | - | - | - | - | - | - "
                         f"| - | {load} |")
            continue
        d = c["depths"].get(dk, {})
        e = c["errors"].get(dk, {})
        is_ref = ref is not None and c is ref
        on = c["onset"] or {}
        m_txt = ("reference" if is_ref else
                 f"{_fmt(e.get('m_error'), '.3f')} ({e.get('m_rings', '-')}, "
                 f"+{e.get('m_only_run', '-')}/+{e.get('m_only_ref', '-')})")
        dom = d.get("dominant_m")
        dom_txt = f"{dom}" + ("" if is_ref or not e else (" ok" if e.get("dominant_agrees")
                                                          else " **differs**"))
        z = d.get("zone", [math.nan, math.nan])
        lines.append(
            f"| {c['element']} | {c['inplane']} | {c['level']} | {c['triangles']} | {c['dofs']} | "
            f"{c['status']} | {c['wall_s']:.0f} | {c['newton_iterations']} / {c['indent_steps']} "
            f"| {_fmt(on.get('delta_c'), '.4f')} | {on.get('m_c', '-')} | "
            f"{_fmt(c['energy_pressurized'] - meta.get('energy_pressurized_1d', math.nan), '+.4f')} | "
            f"{_fmt(d.get('energy'), '.7g')} | "
            f"{'reference' if is_ref else _fmt(e.get('energy_error'))} | "
            f"{'reference' if is_ref else _fmt(e.get('work_error'))} | "
            f"{'reference' if is_ref else _fmt(e.get('force_error'))} | {m_txt} | {dom_txt} | "
            f"{_fmt(z[0], '.2f')}-{_fmt(z[1], '.2f')} | "
            f"{'minimum' if d.get('minimum') == 'True' else '**saddle**'} | {load} |")
    lines.append("")
    planned = [k for k in PLAN if k not in {(c["element"], c["inplane"], c["level"])
                                            for c in cases}]
    skipped_keys = {(s["element"], s["inplane"], s["level"]) for s in skipped}
    if skipped or planned:
        lines += ["Not run:", ""]
        for s in skipped:
            lines.append(f"- {s['element']}/{s['inplane']} level {s['level']}: {s['reason']}.")
        for k in planned:
            if k not in skipped_keys:
                lines.append(f"- {k[0]}/{k[1]} level {k[2]}: not run (not reached in this "
                             "study's time budget).")
        lines.append("")
    # m(rho) per ring at delta = 5, one line per case (a compact view of the wave numbers)
    lines += ["Wave numbers at delta = 5 (the distinct m of the wrinkled rings; saddles: indentation "
              "steps kept as saddles after `max_kicks` perturbations, `minimum = False` in "
              "steps.csv):", ""]
    for c in rows:
        if c["status"] != "complete":
            continue
        d = c["depths"].get(dk, {})
        lines.append(f"- {c['element']}/{c['inplane']} level {c['level']}: m in "
                     f"{d.get('m_values')} on {d.get('wrinkled_rings')} of {d.get('rings')} "
                     f"rings; m at delta = 4: "
                     f"{c['depths'].get('4', {}).get('m_values')}; {c['kicks']} perturbations, "
                     f"{c['saddles_kept']} saddles kept")
    lines.append("")

    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8))
    style = {("morley", "P2"): "o-", ("morley", "P1"): "o--",
             ("argyris", "P2"): "s-", ("argyris", "P1"): "s--"}
    floor = {}
    for v in order:
        vr = [c for c in rows if (c["element"], c["inplane"]) == v and c["status"] == "complete"
              and c is not ref and c["errors"].get(dk)]
        if not vr:
            continue
        t = np.array([c["wall_s"] for c in vr])
        for ax, key in zip(axes, ("energy_error", "m_error", "work_error")):
            e = np.array([c["errors"][dk][key] for c in vr], dtype=float)
            zero = ~(e > 0)
            e_plot = e.copy()
            if zero.any():          # exact (0) or undefined: drawn at a floor, open marker
                floor[key] = floor.get(key, 1e-3)
                e_plot[zero] = floor[key]
            line, = ax.loglog(t, e_plot, style.get(v, "x-"), label=f"{v[0]} + {v[1]}")
            if zero.any():
                ax.loglog(t[zero], e_plot[zero], "o", mfc="white", color=line.get_color())
            for c, ti, ei in zip(vr, t, e_plot):
                saddle = c["depths"].get(dk, {}).get("minimum") != "True"
                ax.annotate(f"L{c['level']}" + (" (saddle)" if saddle else ""), (ti, ei),
                            textcoords="offset points",
                            xytext=(4, 4), fontsize=8, color=line.get_color())
    ref_txt = "no reference" if ref is None else f"ref: Morley + P2 level {ref['level']}"
    axes[0].set_ylabel("|E - E_ref| / |E_ref| at delta = 5")
    axes[1].set_ylabel("median over rings |m - m_ref| / m_ref at delta = 5")
    axes[2].set_ylabel("rel. error of E(5) - E_pressurized")
    for ax, title in zip(axes, ("energy", "wrinkle count m(rho)", "indentation work")):
        ax.set_xlabel("wall time of run_scene, s (single run, loaded 2-core VM)")
        ax.set_title(f"{title} ({ref_txt}; labels: level)", fontsize=10)
        if ax.lines:
            ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
        ax.margins(0.2)
    if "m_error" in floor:
        axes[1].text(0.02, 0.02, f"open markers at {floor['m_error']:g}: error 0 (m(rho) equal "
                     "on every common ring)", transform=axes[1].transAxes, fontsize=8)
    if "work_error" in floor:
        axes[2].text(0.02, 0.02, f"open markers at {floor['work_error']:g}: error 0",
                     transform=axes[2].transAxes, fontsize=8)
    if "energy_error" in floor:
        axes[0].text(0.02, 0.02, f"open markers at {floor['energy_error']:g}: error 0",
                     transform=axes[0].transAxes, fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "work_precision_wrinkled.png", dpi=130)
    plt.close(fig)
    lines += ["![error against wall time](work_precision_wrinkled.png)", ""]
    notes = out / "notes.md"
    if notes.exists():                      # hand-written reading of the numbers, kept on re-runs
        lines += [notes.read_text().strip(), ""]
    lines += [f"Study started {meta.get('started')}, finished {meta.get('finished') or '-'} "
              "(UTC).  Regenerate this report from the kept run folders with "
              f"`python validation/work_precision_wrinkled.py --work {meta['work']} "
              "--report-only`.", ""]
    (out / "report.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
