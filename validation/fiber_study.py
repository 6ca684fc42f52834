"""Which fiber and which sampling count wrinkles most robustly: a measurement on wrinkled states.

For every saved depth of a run folder (``femshell run`` with ``[outputs] wrinkles``), the
wrinkles are counted on the minimum principal stress (MPS) of the mid-surface (membrane
stress), the top (outer) and the bottom (inner) fiber, each sampled by P1 interpolation ("fe")
and at the nearest vertex ("nearest", as the paper's griddata), ring by ring
(:func:`femshell.post.fields.wrinkles_of_state`).  The reference of each ring is the dominant
azimuthal mode (m >= 1) of the deflection ``W`` itself on that ring -- the wrinkle, by
definition -- P1-interpolated from its vertex values at 4096 points.  Per variant: rings counted
wrinkled, rings whose count equals the reference (exact / within 1), the median uncertainty
``m_err``; rings where the reference itself is weak (the dominant mode's amplitude below 5 %
of its largest over the rings) are not compared.

    python validation/fiber_study.py OUT_DIR RUN_DIR [RUN_DIR ...]

Writes ``OUT_DIR/fiber_study.md`` and ``fiber_study.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

FIBERS = ("mid", "top", "bottom")
SAMPLINGS = ("fe", "nearest")


def deflection_modes(model, x, radii, n_theta=4096):
    """Dominant azimuthal mode ``m >= 1`` of ``W`` on each ring, and its amplitude relative to
    the largest over the rings."""
    theta = np.arange(n_theta) * 2 * np.pi / n_theta
    pts = np.vstack([(radii[:, None] * np.cos(theta)).ravel(),
                     (radii[:, None] * np.sin(theta)).ravel()])
    # W at the vertices (Morley's and Argyris' vertex values are point values), P1-interpolated
    # (matplotlib's triangle finder: skfem's probes allocate n_points x n_elements)
    import matplotlib.tri as mtri

    mesh = model.mesh
    tri = mtri.Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
    w = mtri.LinearTriInterpolator(tri, model.nodal_deflection(x))(*pts)
    w = np.ma.filled(w, np.nan).reshape(radii.size, n_theta)
    amp = np.abs(np.fft.rfft(w, axis=1))[:, 1:]
    m = 1 + np.argmax(amp, axis=1)
    peak = amp.max(axis=1)
    return m, peak / max(peak.max(), 1e-300)


def study_run(run_dir: Path) -> list[dict]:
    from femshell.post.fields import wrinkles_of_state
    from femshell.run import build_model
    from femshell.io.scene import load_scene

    scene = load_scene(run_dir / "scene.toml")
    _, model, _, _ = build_model(scene)
    rows = list(csv.DictReader((run_dir / "steps.csv").open()))
    saved = [r for r in rows if r.get("stage") == "indent" and r.get("saved") == "True"]
    out = []
    for r in saved:
        delta = float(r["delta"])
        x = np.load(run_dir / "states" / f"step_{int(r['step']):05d}.npz")["state"]
        counts = {(f, s): wrinkles_of_state(model, x, delta, fiber=f, sampling=s)
                  for f in FIBERS for s in SAMPLINGS}
        radii = counts[("mid", "fe")].rho
        m_ref, power = deflection_modes(model, x, radii)
        strong = power > 0.05
        for (f, s), c in counts.items():
            wr = c.wrinkled & strong
            n = int(wr.sum())
            out.append(dict(run=run_dir.name, delta=delta, fiber=f, sampling=s,
                            rings=int(radii.size), wrinkled=int(c.wrinkled.sum()),
                            compared=n,
                            exact=int(np.sum(c.m[wr] == m_ref[wr])),
                            within_1=int(np.sum(np.abs(c.m[wr] - m_ref[wr]) <= 1)),
                            median_m_err=float(np.median(c.m_err[wr])) if n else float("nan"),
                            m_values=sorted(set(int(v) for v in c.m[c.wrinkled])),
                            m_reference=sorted(set(int(v) for v in m_ref[wr]))))
    return out


def write_report(rows, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    (out / "fiber_study.json").write_text(json.dumps(rows, indent=2))
    lines = ["# Which fiber counts wrinkles most robustly", "",
             "Reference per ring: the dominant azimuthal mode m >= 1 of the deflection W on the "
             "ring (rings where that mode's amplitude is below 5 % of its largest over the rings are not compared). "
             "`exact` / `within 1`: rings counted wrinkled whose trough count equals the "
             "reference (or is within 1), out of `compared`.", "",
             "| run | delta | fiber | sampling | wrinkled rings | compared | exact | within 1 "
             "| median m_err | counted m | W's m |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['run']} | {r['delta']:g} | {r['fiber']} | {r['sampling']} | "
                     f"{r['wrinkled']} / {r['rings']} | {r['compared']} | {r['exact']} | "
                     f"{r['within_1']} | {r['median_m_err']:.3g} | {r['m_values']} | "
                     f"{r['m_reference']} |")
    path = out / "fiber_study.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("runs", type=Path, nargs="+")
    args = ap.parse_args(argv)
    rows = []
    for run in args.runs:
        rows += study_run(run)
    print(write_report(rows, args.out).read_text())


if __name__ == "__main__":
    main()
