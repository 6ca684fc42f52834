"""Near-threshold band of the mesh: the 2D onset against the 1D NT analysis, per radial spacing.

Why the band exists (femshell.fem.mesh.ONSET_SPACING): on a mesh too coarse in the band where the
wrinkles appear at onset (0.4 < rho < 1.3 for tau = 60 ... 1888), the discrete wrinkling modes
of Morley + P2 lock -- they cannot follow the curved shell without stretching -- and the
axisymmetric branch stays stable far past the 1D ``delta_c``; on a finer band Morley's own
(nonconforming) error makes it slightly too soft.  This script measures both, cheaply: it walks
the 2D axisymmetric branch (damped Newton to the first depth, below the onset, then plain
Newton from secant predictors, which stays on the branch past ``delta_c``) and counts the negative
eigenvalues of the constrained tangent (PARDISO inertia) at depths ``f * delta_c^1D``, beside
the 1D count (twice the number of unstable m: cos/sin pairs).  One row per band spacing.

Run::

    python validation/onset_band.py OUT_DIR [--tau 188.83] [--cap 14.966] [--flat 0.09354]
        [--m-max 88] [--h-band 0.087 0.04 0.026] [--factors 0.98 0.99 1.0 1.01]

``--h-band recipe`` uses :func:`femshell.fem.mesh.recipe_for` with ``onset_band=True`` as it is,
``none`` without the band (``onset_band=False``: ``h_fine`` there, ``max_radial_aspect = 4``), a
number replaces the recipe's ``h_band`` (keeping its ``max_radial_aspect = 2``).
Writes ``onset_band.json`` and ``onset_band.md`` in OUT_DIR.
"""

import argparse
import dataclasses
import json
import logging
import pathlib
import time

import numpy as np

from femshell.reference.axisym import Indentation
from femshell.fem.mesh import polar_mesh, recipe_for, ring_radii, ring_sectors
from femshell.fem.model import ShellModel
from femshell.reference.near_threshold import _DepthScan, near_threshold_onset
from femshell.solve.path import indent, indenter_dofs, pressurize
from femshell.wrinkling import axisymmetric_newton
from femshell.wrinkling.onset import equilibrium_stability


def unstable_1d(scan, delta, m_top):
    """Wave numbers the 1D NT analysis finds unstable at ``delta``."""
    forms = scan.at(delta)
    return [m for m in range(2, m_top) if not forms.stable(m)]


def branch_inertia(model, constraints, x_p, depths, kind, punch_radius):
    """Stability records and states of the 2D axisymmetric branch at ``depths`` (increasing),
    as two lists: the first
    by the damped-Newton path (it is below the onset), the others by plain Newton from secant
    predictors (measured: a plain-Newton jump of 0.5 from below landed on another, unstable
    equilibrium on the no-band mesh -- 95 negative eigenvalues, energy 5e-4 higher)."""
    first = depths[0] - 0.25
    (_, xa), (_, xb) = indent(model, constraints, x_p, [first, depths[0]], kind=kind,
                              punch_radius=punch_radius, initial_step=0.5)
    history = [(first, xa), (depths[0], xb)]
    dofs, s = indenter_dofs(model, kind, punch_radius)
    records, states = [], []
    for k, delta in enumerate(depths):
        cons = constraints.with_prescribed(dofs, x_p[dofs] - delta * s[dofs])
        if k == 0:
            x, iterations, residual = xb, 0, 0.0
        else:
            (da, xa), (db, xb) = history[-2:]
            guess = xb + (delta - db) / (db - da) * (xb - xa)
            x, iterations, residual = axisymmetric_newton(model, cons, guess, rtol=1e-10,
                                                          max_iter=30)
            history.append((delta, x))
        rec, vals, _ = equilibrium_stability(model, cons, x, 6, None, eigen=True)
        rec.update(delta=delta, newton_iterations=iterations, residual=float(residual),
                   lowest=vals.tolist())
        records.append(rec)
        states.append(x)
    return records, states


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=pathlib.Path)
    parser.add_argument("--tau", type=float, default=188.83099019266635)
    parser.add_argument("--cap", type=float, default=14.966629547095765)
    parser.add_argument("--flat", type=float, default=0.09354143466934854,
                        help="flat punch radius (l_p); 0 for a point load")
    parser.add_argument("--m-max", type=int, default=88)
    parser.add_argument("--h-band", nargs="+", default=["recipe"])
    parser.add_argument("--factors", type=float, nargs="+", default=[0.98, 0.99, 1.0, 1.01])
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    kind, a = ("flat", args.flat) if args.flat > 0 else ("point", None)
    nu = 0.3
    nt = near_threshold_onset(args.tau, nu, cap_radius=args.cap, indenter=kind, punch_radius=a,
                              delta_start=2.0, delta_step=0.2, tol=1e-5)
    scan = _DepthScan(Indentation(args.tau, nu, args.cap, kind, a, False, 1.0, None))
    depths = [f * nt.delta_c for f in sorted(args.factors)]
    m_top = int(3 * args.tau ** (2 / 3)) + 40
    counts_1d = [unstable_1d(scan, d, m_top) for d in depths]
    rows = []
    for h in args.h_band:
        recipe = recipe_for(args.cap, args.m_max, delta_max=5.0, tau=args.tau, punch_radius=a,
                            punch_layer=False, onset_band=h != "none")
        if h not in ("recipe", "none"):
            recipe = dataclasses.replace(recipe, h_band=float(h))
        h_band = recipe.h_band or recipe.h_fine
        radii = ring_radii(recipe)
        sectors = ring_sectors(recipe, radii)
        at = {r: int(sectors[np.searchsorted(radii[1:], r)]) for r in (0.5, 0.7, 1.0)}
        t0 = time.perf_counter()
        model = ShellModel(polar_mesh(recipe), args.tau, nu)
        constraints = model.clamped_edge()
        x_p = pressurize(model, constraints, pressure_steps=2).state
        records, _ = branch_inertia(model, constraints, x_p, depths, kind, a)
        row = dict(h_band=h_band, band=recipe.h_band is not None,
                   max_radial_aspect=recipe.max_radial_aspect,
                   h_sqrt_tau=h_band * args.tau ** 0.5, h_tau_third=h_band * args.tau ** (1 / 3),
                   sectors=at,
                   triangles=int(model.mesh.t.shape[1]), dofs=int(model.n_dofs),
                   records=records, wall_s=time.perf_counter() - t0)
        stable = [r["delta"] for r in records if r["negative_eigenvalues"] == 0]
        unstable = [r["delta"] for r in records if r["negative_eigenvalues"] > 0]
        row["bracket"] = [max(stable) / nt.delta_c if stable else None,
                          min(unstable) / nt.delta_c if unstable else None]
        rows.append(row)
        print(f"h_band {h_band:.4f}: {row['triangles']} triangles, negatives "
              + ", ".join(f"{r['delta']:.4f}: {r['negative_eigenvalues']} (m {r['lowest_wave_number']})"
                          for r in records) + f"  {row['wall_s']:.0f} s", flush=True)
    result = dict(tau=args.tau, cap=args.cap, indenter=kind, punch_radius=a, m_max=args.m_max,
                  nt=dict(delta_c=nt.delta_c, m_c=nt.m_c), depths=depths,
                  unstable_1d=counts_1d, rows=rows)
    (args.out / "onset_band.json").write_text(json.dumps(result, indent=2))
    head = " | ".join(f"{d / nt.delta_c:.2f} δ_c" for d in depths)
    lines = [f"# Near-threshold band: 2D onset vs 1D NT (tau = {args.tau:g}, cap {args.cap:g}, "
             f"{kind}{'' if a is None else f' a = {a:.4g}'}, Morley + P2)", "",
             f"1D NT: delta_c = {nt.delta_c:.5f}, m_c = {nt.m_c}.  Cells: negative eigenvalues of "
             "the 2D constrained tangent on the axisymmetric branch (lowest mode's m); the 1D row "
             "is twice the number of unstable m.", "",
             f"| h in the band | h tau^1/2 | h tau^1/3 | max radial aspect | sectors at rho "
             f"0.5/0.7/1.0 | triangles | {head} |",
             "|---|---|---|---|---|---|" + "---|" * len(depths),
             "| 1D NT | | | | | | " + " | ".join(
                 f"{2 * len(u)}" + (f" (m {u[0]}..{u[-1]})" if u else "") for u in counts_1d) + " |"]
    for row in rows:
        lines.append(
            f"| {row['h_band']:.4f}{'' if row['band'] else ' (no band)'} | "
            f"{row['h_sqrt_tau']:.2f} | {row['h_tau_third']:.3f} | {row['max_radial_aspect']:g} | "
            + "/".join(str(v) for v in row["sectors"].values()) + f" | {row['triangles']} | "
            + " | ".join(f"{r['negative_eigenvalues']} (m {r['lowest_wave_number']})"
                         for r in row["records"]) + " |")
    lines += ["", "Wall time per row (s): " + ", ".join(f"{r['wall_s']:.0f}" for r in rows), ""]
    (args.out / "onset_band.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return result


if __name__ == "__main__":
    main()
