"""The mesh's imprint on the discrete axisymmetric state: polar mesh against the graded one.

A polar mesh invariant under the rotation by ``2 pi / n`` has discrete "axisymmetric" states
that are only invariant under that rotation: their deflection carries the harmonics ``m = n,
2n, ...`` (``n = 8`` by default), which seed wrinkles of those wave numbers and lock the pattern
onto them.  This script measures that imprint on a small cap (tau = 60, radius 6, level -1,
point indenter; the 1D NT onset is delta_c = 3.6358 with m_c = 10):

1. builds the cap on ``layout = "polar"`` and ``layout = "graded"``
   (:func:`femshell.fem.mesh.recipe_for`), reports triangles, mesh quality and the rotation
   order (:func:`femshell.wrinkling.mesh_rotation`);
2. pressurizes and indents along the axisymmetric path (damped Newton, no follower) to the
   depths, below the onset;
3. on rings of vertices near the radii, the azimuthal power of ``W - <W>`` per wave number
   (:func:`femshell.wrinkling.diagnostics.ring_spectrum`): the largest at ``1 <= m <= m_max``
   and its ``m``, and the same up to ``m_show`` (default 64), beyond the wave numbers the mesh
   is made to resolve;
4. optionally (``--onset``) the onset on both meshes (:func:`femshell.wrinkling.find_onset`);
5. writes ``report.md``, ``report.json`` and ``imprint.png`` (power against m on two rings,
   both meshes, at the deepest depth) into the output folder.

Run::

    python validation/mesh_lock.py validation/reports/mesh_lock [--onset]
"""

import argparse
import json
import logging
import pathlib
import time

import numpy as np

from femshell.fem.mesh import mesh_quality, polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.solve.path import indent, pressurize
from femshell.wrinkling import find_onset, mesh_rotation
from femshell.wrinkling.diagnostics import ring_spectrum

#: 1D NT onset of the tau = 60, radius 6 cap under a point load
#: (femshell.reference.near_threshold.near_threshold_onset; validation/reports/onset_band_tau60).
NT_DELTA_C, NT_M_C = 3.63579, 10
#: Power below this is drawn at it on the log axis (round-off of W^2 ~ 1 is ~1e-32).
FLOOR = 1e-36


def imprint(model, states, radii, m_max, m_show):
    """Per depth, per ring: the largest power of ``W - <W>`` at ``1 <= m <= m_max`` and its m,
    and the same up to ``m_show`` (beyond the wave numbers the mesh is made to resolve)."""
    rows = []
    for delta, x in states:
        rings, counts, power = ring_spectrum(model.mesh.p, model.nodal_deflection(x), radii,
                                             max(m_max, m_show))
        band = np.nan_to_num(power[:, 1:m_max + 1], nan=0.0)
        wide = np.nan_to_num(power[:, 1:], nan=0.0)
        rows.append(dict(delta=float(delta), radii=rings.tolist(), counts=counts.tolist(),
                         max_power=band.max(axis=1).tolist(),
                         max_m=(1 + band.argmax(axis=1)).tolist(),
                         max_power_shown=wide.max(axis=1).tolist(),
                         max_m_shown=(1 + wide.argmax(axis=1)).tolist(), power=power.tolist()))
    return rows


def run_mesh(layout, args):
    """Mesh, axisymmetric path, imprint and (optionally) onset on one layout."""
    t0 = time.perf_counter()
    recipe = recipe_for(args.cap, args.m_max, delta_max=4.0, tau=args.tau, level=args.level,
                        onset_band=True, layout=layout)
    mesh = polar_mesh(recipe)
    model = ShellModel(mesh, args.tau, 0.3)
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, pressure_steps=2).state
    path = indent(model, constraints, x_p, args.depths, kind="point")
    states = [(0.0, x_p)] + [(record["delta"], x) for record, x in path]
    out = dict(layout=layout, quality=mesh_quality(mesh), rotation=mesh_rotation(mesh)[0],
               imprint=imprint(model, states, args.radii, args.m_max, args.m_show))
    if args.onset:
        t1 = time.perf_counter()
        onset = find_onset(model, constraints, x_p, 1.1 * NT_DELTA_C, tol=1e-2,
                           check_from=args.depths[-1], initial_step=0.25, max_step=0.6)
        out["onset"] = dict(delta_c=onset.delta_c, m_c=onset.m_c, bracket=list(onset.bracket),
                            error=onset.delta_c / NT_DELTA_C - 1,
                            wall_s=time.perf_counter() - t1)
    out["wall_s"] = time.perf_counter() - t0
    return out


def figure(results, path, m_max, rings=(0.6, 1.0)):
    """Power against m at the deepest depth on two rings, both meshes, log scale (dotted:
    ``m_max``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rings), figsize=(5 * len(rings), 3.6), sharey=True)
    for ax, r in zip(axes, rings):
        for res, style in zip(results, ("o-", "s--")):
            last = res["imprint"][-1]
            k = int(np.argmin(np.abs(np.array(last["radii"]) - r)))
            power = np.array(last["power"][k], dtype=float)[1:]
            m = np.arange(1, power.size + 1)
            shown = np.isfinite(power)  # NaN: beyond the ring's resolution
            ax.semilogy(m[shown], np.maximum(power[shown], FLOOR), style, ms=3,
                        label=f"{res['layout']} (rotation order {res['rotation']}, "
                              f"{last['counts'][k]} vertices)")
        ax.axvline(m_max, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"ring rho = {last['radii'][k]:.3f}, delta = {last['delta']:g}")
        ax.set_xlabel("azimuthal wave number m")
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("power |c_m|^2 of W - <W>")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def report(results, args):
    """Markdown of the imprint table (and the onsets)."""
    lines = [f"# Mesh imprint on the axisymmetric state (tau = {args.tau:g}, cap {args.cap:g}, "
             f"level {args.level}, point, m_max {args.m_max})", "",
             "Written by `validation/mesh_lock.py`.  Power `|c_m|^2` of `W - <W>` on rings of "
             "vertices (exact DFT at the ring's vertices; `A^2/4` for `A cos m theta`), largest "
             f"over `1 <= m <= {args.m_max}`, and its m, on the axisymmetric path (damped Newton, "
             f"no follower).  1D NT onset: delta_c = {NT_DELTA_C}, m_c = {NT_M_C}.", "",
             "| mesh | triangles | min / max angle (deg) | max aspect | rotation order |",
             "|---|---|---|---|---|"]
    for res in results:
        q = res["quality"]
        lines.append(f"| {res['layout']} | {q['triangles']} | {q['min_angle']:.1f} / "
                     f"{q['max_angle']:.1f} | {q['max_aspect_ratio']:.2f} | {res['rotation']} |")
    radii = results[0]["imprint"][0]["radii"]
    lines += ["", "Largest power at 1 <= m <= m_max (its m) per ring:", "",
              "| mesh | delta | " + " | ".join(f"rho {r:.3f}" for r in radii) + " |",
              "|---|---|" + "---|" * len(radii)]
    for res in results:
        for row in res["imprint"]:
            cells = " | ".join(f"{p:.1e} (m {m})" for p, m in zip(row["max_power"], row["max_m"]))
            lines.append(f"| {res['layout']} | {row['delta']:g} | {cells} |")
    lines += ["", f"Largest power at 1 <= m <= {args.m_show} (its m) per ring, at the deepest "
              "depth (beyond m_max: the polar mesh's harmonics of its local sector counts, the "
              "graded mesh's multiples of its order):", "",
              "| mesh | delta | " + " | ".join(f"rho {r:.3f}" for r in radii) + " |",
              "|---|---|" + "---|" * len(radii)]
    for res in results:
        row = res["imprint"][-1]
        cells = " | ".join(f"{p:.1e} (m {m})"
                           for p, m in zip(row["max_power_shown"], row["max_m_shown"]))
        lines.append(f"| {res['layout']} | {row['delta']:g} | {cells} |")
    if "onset" in results[0]:
        lines += ["", f"Onset (`find_onset`, tol 1e-2) against the 1D NT delta_c = {NT_DELTA_C} "
                  f"(m_c = {NT_M_C}):", "", "| mesh | delta_c | error | m_c | bracket | wall s |",
                  "|---|---|---|---|---|---|"]
        for res in results:
            o = res["onset"]
            lines.append(f"| {res['layout']} | {o['delta_c']:.4f} | {o['error']:+.2%} | "
                         f"{o['m_c']} | {o['bracket'][0]:.4f} .. {o['bracket'][1]:.4f} | "
                         f"{o['wall_s']:.0f} |")
    lines += ["", f"Wall time per mesh (s): "
              + ", ".join(f"{r['layout']} {r['wall_s']:.0f}" for r in results), "",
              "![power per m](imprint.png)", ""]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=pathlib.Path)
    parser.add_argument("--tau", type=float, default=60.0)
    parser.add_argument("--cap", type=float, default=6.0)
    parser.add_argument("--level", type=int, default=-1)
    parser.add_argument("--m-max", type=int, default=24)
    parser.add_argument("--depths", type=float, nargs="+", default=[1.0, 2.0, 3.0, 3.4])
    parser.add_argument("--radii", type=float, nargs="+", default=[0.3, 0.6, 1.0, 1.5, 2.0, 3.0])
    parser.add_argument("--m-show", type=int, default=64,
                        help="largest m of the figure and of the wide table")
    parser.add_argument("--onset", action="store_true", help="also locate the onset")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for layout in ("polar", "graded"):
        results.append(run_mesh(layout, args))
        print(f"{layout}: {results[-1]['quality']['triangles']} triangles, "
              f"{results[-1]['wall_s']:.0f} s", flush=True)
    slim = [{k: v for k, v in r.items()} for r in results]
    (args.out / "report.json").write_text(json.dumps(dict(args={k: v for k, v in vars(args).items()
                                                                if k != "out"},
                                                          results=slim), indent=1))
    figure(results, args.out / "imprint.png", args.m_max)
    (args.out / "report.md").write_text(report(results, args))


if __name__ == "__main__":
    main()
