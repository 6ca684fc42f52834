r"""Mesh study and census of the wrinkle pattern: does ``m(rho)`` survive a change of mesh, and
which equilibria do the paths find at one depth?

A pattern is a result of the physics only if it survives a change of mesh.  This script reads
finished ``femshell run`` folders of one scene on different meshes or paths -- the reference
first, then e.g. the same scene one level finer (``[mesh] level``), with another rotation order
(``first_sectors``) or none (``jitter``, ``layout = "graded"``), or by dynamic relaxation
(``[solver] path = "dynamic"``, its ramp, noise and seed) -- and compares, at one saved depth:

- the mesh (triangles, dofs, the ``[mesh]`` keys of its ``scene.toml``), the path (``[solver]
  path`` and the ``[dynamic]`` keys that choose the trajectory) and the onset
  (``summary.json``: ``delta_c``, ``m_c``);
- the state at that depth: force, energy and its height above the lowest state found on the
  same mesh (the census: which equilibrium is lowest), negative eigenvalues (``steps.csv``;
  every reported state is an equilibrium whose inertia was counted: with ``[wrinkling]
  follow`` every step is checked, and the dynamic path polishes each saved depth by Newton);
- the counted wave numbers (``wrinkles.csv``): the set of ``m`` on the wrinkled rings, the
  wrinkled zone, and per ring the relative difference ``|m - m_ref| / m_ref`` from the
  reference on the rings wrinkled in both (rings matched by radius), its median and maximum;
- the median ``|m - m_FT| / m_FT`` against eqn:radialM
  (:func:`femshell.reference.theory.radial_wave_number`) over ``rho_bar < rho < 0.85 * 1.19
  delta^(1/2)`` (the curvature-dominated zone short of its edge's boundary layer).

Usage::

    python validation/mesh_study.py OUT_DIR REF_RUN RUN [RUN ...] [--depth 5]

Writes ``OUT_DIR/report.md``, ``OUT_DIR/report.json`` and ``OUT_DIR/m_profiles.png``.  The
issue's target: a per-ring median difference of at most 10 % from the reference.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ft_report import DEPTH_ATOL, _float, read_run  # noqa: E402  (validation/ft_report.py)

from femshell.reference import theory  # noqa: E402

try:
    import tomllib
except ModuleNotFoundError:          # Python 3.10
    import tomli as tomllib

#: The per-ring median difference from the reference a pattern of the physics stays within
TARGET = 0.10
#: The FT window's outer end, as a fraction of the wrinkled zone's edge 1.19 delta^(1/2)
FT_WINDOW_EDGE = 0.85
#: MESH_KEYS of a run's scene.toml shown in the table
MESH_KEYS = ("level", "layout", "first_sectors", "jitter", "seed", "m_max")
#: DYNAMIC_KEYS of a dynamic run's scene.toml shown as its path
DYNAMIC_KEYS = ("ramp_rate", "alpha", "noise", "seed")


def wrinkled_rings(run, delta):
    """``(rho, m)`` of the wrinkled rings of ``run`` at ``delta`` (sorted by rho), or None
    where the run saved no wrinkles there."""
    for d, columns in run["wrinkles"].items():
        if abs(d - delta) <= DEPTH_ATOL:
            rho, m = (np.asarray(columns[k], dtype=float) for k in ("rho", "m"))
            flag = (np.asarray(columns["wrinkled"], dtype=bool) if "wrinkled" in columns
                    else m > 0)
            keep = flag & (m > 0)
            order = np.argsort(rho[keep])
            return rho[keep][order], m[keep][order]
    return None


def ring_difference(ref, other, spacing):
    """Per-ring ``|m - m_ref| / m_ref`` on the reference's rings that ``other`` counts too:
    each reference ring matched to ``other``'s nearest ring within ``spacing / 2``.  Returns
    ``(rho, difference)`` arrays (empty where no ring matches)."""
    (rho_r, m_r), (rho_o, m_o) = ref, other
    if rho_o.size == 0:
        return np.zeros(0), np.zeros(0)
    nearest = np.abs(rho_r[:, None] - rho_o[None, :]).argmin(axis=1)
    match = np.abs(rho_o[nearest] - rho_r) <= 0.5 * spacing
    return rho_r[match], np.abs(m_o[nearest][match] - m_r[match]) / m_r[match]


def ft_error(rings, tau, delta):
    """Median ``|m / m_FT - 1|`` (eqn:radialM) over ``rho_bar < rho < FT_WINDOW_EDGE * 1.19
    delta^(1/2)``, and the number of rings there."""
    rho, m = rings
    lo, hi = theory.crossover_radius(delta), FT_WINDOW_EDGE * theory.ZONE_OUTER * delta ** 0.5
    window = (rho > lo) & (rho < hi)
    if not window.any():
        return float("nan"), 0
    err = np.abs(m[window] / theory.radial_wave_number(rho[window], tau, delta) - 1)
    return float(np.median(err)), int(window.sum())


def _scene(run):
    scene = Path(run["path"]) / "scene.toml"
    return tomllib.loads(scene.read_text(encoding="utf-8")) if scene.exists() else {}


def _mesh_keys(run):
    mesh = _scene(run).get("mesh", {})
    return {k: mesh[k] for k in MESH_KEYS if k in mesh}


def path_label(run):
    """The run's path: ``"quasi-static"``, or ``"dynamic"`` with its :data:`DYNAMIC_KEYS`."""
    scene = _scene(run)
    path = scene.get("solver", {}).get("path", "quasi-static")
    if path != "dynamic":
        return path
    dynamic = scene.get("dynamic", {})
    keys = ", ".join(f"{k} {dynamic[k]:g}" for k in DYNAMIC_KEYS if k in dynamic)
    return f"dynamic ({keys})" if keys else path


def energy_above_lowest(rows):
    """Each row's energy above the lowest of the rows on the same mesh (triangles and
    ``[mesh]`` keys), in place under ``energy_above_lowest``: the census's ranking."""
    def mesh_of(r):
        return r["triangles"], tuple(sorted(r["mesh"].items()))

    lowest = {}
    for r in rows:
        if np.isfinite(r["energy"]):
            lowest[mesh_of(r)] = min(lowest.get(mesh_of(r), np.inf), r["energy"])
    for r in rows:
        r["energy_above_lowest"] = r["energy"] - lowest.get(mesh_of(r), np.nan)


def _inertia(step):
    """The saved step's negative-eigenvalue count, marked where the follower found it to be the
    pattern's neutral rotation (``steps.csv`` column ``neutral``)."""
    count = step.get("negative_eigenvalues", "")
    neutral = str(step.get("neutral", "")).strip().lower() in ("true", "1")
    return f"{count} (neutral)" if neutral else count


def _ring_spacing(rings):
    rho = rings[0]
    return float(np.median(np.diff(rho))) if rho.size > 1 else np.inf


def compare(runs, delta):
    """The study's rows: one dict per run (the first is the reference)."""
    ref = wrinkled_rings(runs[0], delta)
    if ref is None:
        raise SystemExit(f"{runs[0]['path']}: no wrinkles saved at delta = {delta:g}")
    rows = []
    for run in runs:
        rings = wrinkled_rings(run, delta)
        step = next((r for d, r in run["saved_steps"].items() if abs(d - delta) <= DEPTH_ATOL),
                    {})
        onset = run["onset"] or {}
        row = dict(label=run["label"], path=run["path"], mesh=_mesh_keys(run),
                   route=path_label(run),
                   triangles=run["mesh"].get("triangles"), dofs=run["mesh"].get("dofs"),
                   min_angle=run["mesh"].get("min_angle"), delta_c=onset.get("delta_c"),
                   m_c=onset.get("m_c"), force=_float(step.get("force")),
                   energy=_float(step.get("energy")),
                   negative=_inertia(step), status=run["status"])
        if rings is None:
            rows.append(dict(row, problem=f"no wrinkles saved at delta = {delta:g}"))
            continue
        rho, diff = ring_difference(ref, rings, _ring_spacing(ref))
        ft, n_ft = ft_error(rings, run["tau"], delta)
        row.update(rings=int(rings[0].size), zone=[float(rings[0][0]), float(rings[0][-1])]
                   if rings[0].size else None,
                   m_set=sorted({int(v) for v in rings[1]}), matched=int(rho.size),
                   median_difference=float(np.median(diff)) if diff.size else float("nan"),
                   max_difference=float(diff.max()) if diff.size else float("nan"),
                   ft_median=ft, ft_rings=n_ft,
                   profile=[[float(a), float(b)] for a, b in zip(*rings)])
        rows.append(row)
    energy_above_lowest(rows)
    return rows


def _pct(x):
    return "-" if x is None or not np.isfinite(x) else f"{100 * x:.1f} %"


def markdown(rows, delta, tau):
    """The report's text: one table row per run, the verdict against :data:`TARGET`."""
    lines = [f"# Mesh study at delta = {delta:g} (tau = {tau:.4g})", "",
             "Generated by `validation/mesh_study.py`; the first run is the reference.", "",
             "| run | path | [mesh] keys | triangles | dofs | min angle | delta_c | m_c | force | "
             "energy | above the lowest on its mesh | negative eigenvalues | wrinkled rings | "
             "zone | m | per-ring median / max difference from the reference | FT median "
             "(rings) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        keys = ", ".join(f"{k} {v}" for k, v in r["mesh"].items()) or "-"
        zone = "-" if not r.get("zone") else f"{r['zone'][0]:.3g}..{r['zone'][1]:.3g}"
        lines.append(
            f"| {r['label']} | {r['route']} | {keys} | {r['triangles']} | {r['dofs']} | "
            f"{_float(r['min_angle']):.1f}° | {_float(r['delta_c']):.6g} | {r['m_c']} | "
            f"{r['force']:.8g} | {r['energy']:.10g} | {r['energy_above_lowest']:.2g} | "
            f"{r['negative']} | {r.get('rings', '-')} | "
            f"{zone} | {', '.join(map(str, r.get('m_set', []))) or '-'} | "
            f"{_pct(r.get('median_difference'))} / {_pct(r.get('max_difference'))} | "
            f"{_pct(r.get('ft_median'))} ({r.get('ft_rings', 0)}) |")
    others = [r for r in rows[1:] if np.isfinite(r.get("median_difference", np.nan))]
    worst = max((r["median_difference"] for r in others), default=float("nan"))
    verdict = ("met" if others and worst <= TARGET else "not met" if others else "not measured")
    lines += ["", f"Target (per-ring median difference <= {100 * TARGET:.0f} % on every mesh): "
              f"**{verdict}** (largest {_pct(worst)})."]
    return "\n".join(lines) + "\n"


def figure(rows, delta, tau, path):
    """``m(rho)`` of every run against eqn:radialM."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for k, r in enumerate(rows):
        if r.get("profile"):
            rho, m = np.array(r["profile"]).T
            ax.plot(rho, m, "os^vDx"[k % 6], ms=4, mfc="none", label=r["label"])
    lo, hi = theory.crossover_radius(delta), theory.ZONE_OUTER * delta ** 0.5
    rho = np.linspace(0.5 * lo, hi, 200)
    ax.plot(rho, theory.radial_wave_number(rho, tau, delta), "k-", lw=1, label="eqn:radialM")
    ax.axvspan(lo, FT_WINDOW_EDGE * hi, color="0.9", zorder=0, label="FT window")
    ax.set(xlabel=r"$\rho$", ylabel="m", title=f"counted m at delta = {delta:g}, tau = {tau:.4g}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("runs", nargs="+", type=Path, help="run folders, the reference first")
    ap.add_argument("--depth", type=float, default=5.0)
    args = ap.parse_args(argv)
    if len(args.runs) < 2:
        raise SystemExit("give the reference run folder and at least one other")
    runs = [read_run(p) for p in args.runs]
    for run in runs:
        for problem in run["problems"]:
            print(f"{run['path']}: {problem}", file=sys.stderr)
    rows = compare(runs, args.depth)
    tau = float(runs[0]["tau"])
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "report.md").write_text(markdown(rows, args.depth, tau), encoding="utf-8")
    (args.out_dir / "report.json").write_text(json.dumps(dict(delta=args.depth, tau=tau,
                                                              rows=rows), indent=2) + "\n")
    figure(rows, args.depth, tau, args.out_dir / "m_profiles.png")
    print((args.out_dir / "report.md").read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
