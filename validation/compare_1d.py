"""2D finite elements against the 1D axisymmetric solver, before the wrinkling threshold.

The paper's default cap (tau = 188.83, nu = 0.3, L / l_p = 14.967) is pressurized, then indented to
delta = 0.5, 1, 2 by a point indenter or the 5 mm flat punch (a = 0.0935 l_p).  On the axisymmetric
branch the 2D solution must agree with :mod:`femshell.reference.axisym` (its forces are converged to ~1e-8
relative: refine = 1 and 2 agree to 8 digits).  For each element, indenter, mesh family and level
this script records the indentation force F(delta), the pressurized pole deflection W_p(0), their
errors against 1D, the observed convergence rates, and the profiles W(rho), sigma_rr(rho),
sigma_tt(rho) along two rays (theta = 0 and an off-axis ray); it writes ``compare_1d.json``,
``compare_1d.md`` and PNG figures into OUT_DIR.

Mesh families (``--meshes``):

``resolved`` (default)
    :func:`femshell.fem.mesh.recipe_for` with the indenter's own length scale resolved at every level:
    point indenter ``h_pole = 0.25 tau^(-3/2) 2^-level`` (the Foppl core, where the membrane's
    ``sigma ~ rho^(-2/3)`` gives way to bending, at ``rho ~ tau^(-3/2)`` = 3.9e-4 here); flat punch
    rim spacing ``0.4 (2^(1/2) / tau) 2^-level`` (the bending boundary layer at the contact rim,
    width ``2^(1/2)/tau`` = 7.5e-3 here).  See :func:`indenter_recipe`.
``default``
    ``recipe_for`` as it is: ``h_pole = min(h_fine/4, 0.5/tau) 2^-level`` (2.65e-3 at level 0, 7x the
    core) and rim spacing ``a/4 2^-level`` (0.023 at level 0, 3x the layer).  Kept to document the
    stall it causes (Morley point force error -3.2e-3 at level 0 and -2.5e-3 at level 1).

    python validation/compare_1d.py OUT_DIR [--elements morley argyris] [--levels -2 -1 0]
        [--indenters point flat] [--meshes resolved default] [--only element:indenter:max_level ...]
        [--resume]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

DEPTHS = (0.5, 1.0, 2.0)
#: the paper's shell at 1 kPa: E = 7 GPa, t = 0.05 mm, R = 1 m, L = 0.8 m, punch radius 5 mm
E, T, R, NU, P, L, PUNCH = 7e9, 5e-5, 1.0, 0.3, 1e3, 0.8, 0.005
#: ring of comparison for the profiles (the point load's stresses are singular at the pole and the
#: P1-projected stresses are smeared over one element there)
PROFILE_RANGE = (0.25, 6.0)


def indenter_recipe(cap, tau, level, indenter, punch_radius=None, mesh="resolved", m_max=24,
                    delta_max=max(DEPTHS)):
    """The polar mesh recipe of one case (see the module notes for the two families)."""
    from femshell.fem.mesh import recipe_for

    a = punch_radius if indenter == "flat" else None
    if mesh == "resolved":           # recipe_for resolves the indenter zone itself now
        return recipe_for(cap, m_max, delta_max=delta_max, tau=tau, level=level, punch_radius=a)
    if mesh != "default":
        raise ValueError(f"mesh family {mesh!r} is not 'resolved' or 'default'")
    # "default": the earlier recipe (before this study), pole spacing min(h_fine/4, 0.5/tau)
    # 2^-level and rim spacing a/4 2^-level, kept to show the stall it caused
    recipe = recipe_for(cap, m_max, delta_max=delta_max, tau=tau, level=level, punch_radius=a,
                        punch_layer=False)
    if indenter == "point":
        h_fine0 = min(0.5 * tau ** (-1.0 / 3.0), 0.1)
        recipe = dataclasses.replace(recipe, h_pole=min(h_fine0 / 4, 0.5 / tau) * 2.0 ** -level)
    return recipe


def run_case(element, level, indenter, tau, nu, cap, punch, mesh_family):
    from femshell.fem.mesh import mesh_quality, polar_mesh
    from femshell.fem.model import ShellModel
    from femshell.solve.newton import NewtonFailure
    from femshell.solve.path import PathFailure, indent, pressurize

    a = punch if indenter == "flat" else None
    recipe = indenter_recipe(cap, tau, level, indenter, punch, mesh_family)
    mesh = polar_mesh(recipe)
    t0 = time.perf_counter()
    model = ShellModel(mesh, tau, nu, element=element)
    constraints = model.clamped_edge()
    for rtol in (1e-10, 1e-9):
        # Argyris from level 0 on can sit at a round-off floor just above 1e-10 (line search
        # fails at residual 1.8e-10): retry once, looser
        try:
            x_p = pressurize(model, constraints, rtol=rtol).state
            saved = indent(model, constraints, x_p, DEPTHS, kind=indenter, punch_radius=a,
                           rtol=rtol, initial_step=0.5)
            break
        except (PathFailure, NewtonFailure):
            if rtol == 1e-9:
                raise
    wall = time.perf_counter() - t0
    rho = np.linspace(0.0, 0.6 * cap, 400)
    theta2 = np.pi / 7                                    # off the mesh's symmetry lines
    rays = {"0": (rho, 0 * rho), "pi/7": (rho * np.cos(theta2), rho * np.sin(theta2))}
    profiles = []
    for _, x in saved:
        per_ray = {}
        for name, (px, py) in rays.items():
            probed = model.probe(x, np.vstack([px, py]))
            sxx, syy, sxy = probed["stress"]
            c, s = px / np.maximum(rho, 1e-300), py / np.maximum(rho, 1e-300)
            c[0], s[0] = 1.0, 0.0
            srr = c * c * sxx + s * s * syy + 2 * c * s * sxy
            stt = s * s * sxx + c * c * syy - 2 * c * s * sxy
            per_ray[name] = dict(W=probed["W"].tolist(), sigma_rr=srr.tolist(),
                                 sigma_tt=stt.tolist())
        profiles.append(per_ray)
    return dict(element=element, level=level, indenter=indenter, mesh=mesh_family,
                h_pole=recipe.h_pole, punch_rings=recipe.punch_rings,
                triangles=int(mesh_quality(mesh)["triangles"]), dofs=int(model.n_dofs),
                force=[float(r["force"]) for r, _ in saved],
                pole_pressurized=float(model.nodal_deflection(x_p)[0]),
                rtol=rtol, wall_s=wall, rho=rho.tolist(), profiles=profiles)


def reference_1d(indenter, tau, nu, cap, punch, rho):
    from femshell.reference.axisym import indentation_path

    refs = indentation_path(DEPTHS, tau, nu, cap_radius=cap, indenter=indenter,
                            punch_radius=punch if indenter == "flat" else None)
    return dict(force=[float(r.force) for r in refs],
                pole_pressurized=float(refs[0].W_pressurized_pole),
                profiles=[dict(W=r.deflection(rho).tolist(), sigma_rr=r.radial_stress(rho).tolist(),
                               sigma_tt=r.hoop_stress(rho).tolist()) for r in refs])


def _compare(case, ref):
    """Add the errors of a case against the 1D reference (in place)."""
    case["force_1d"] = ref["force"]
    case["pole_pressurized_1d"] = ref["pole_pressurized"]
    case["force_error"] = [f / g - 1 for f, g in zip(case["force"], ref["force"])]
    case["pole_error"] = case["pole_pressurized"] - ref["pole_pressurized"]
    rho = np.asarray(case["rho"])
    sel = (rho >= PROFILE_RANGE[0]) & (rho <= PROFILE_RANGE[1])
    errs = []
    for p2, p1 in zip(case["profiles"], ref["profiles"]):
        errs.append({q: max(float(np.max(np.abs(np.asarray(ray[q])[sel] - np.asarray(p1[q])[sel])))
                            for ray in p2.values()) for q in ("W", "sigma_rr", "sigma_tt")})
    case["profile_error"] = errs


def main(argv=None):
    from femshell.io.scene import capillary_length, dimensionless_pressure

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="validation/reports/compare_1d")
    parser.add_argument("--elements", nargs="+", default=["morley", "argyris"])
    parser.add_argument("--levels", type=int, nargs="+", default=[-2, -1, 0])
    parser.add_argument("--indenters", nargs="+", default=["point", "flat"])
    parser.add_argument("--meshes", nargs="+", default=["resolved"])
    parser.add_argument("--only", nargs="+", default=None,
                        help="element:indenter:mesh:levels cases, e.g. morley:point:resolved:-2,-1,0,1"
                             " (instead of the product of the lists above)")
    parser.add_argument("--resume", action="store_true",
                        help="reuse the cases already in OUT_DIR/compare_1d.json")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    lp = capillary_length(E, T, R, P)
    tau, nu, cap, punch = dimensionless_pressure(E, T, R, NU, P), NU, L / lp, PUNCH / lp
    if args.only:
        plan = []
        for spec in args.only:
            el, ind, fam, levels = spec.split(":")
            plan += [(el, ind, fam, int(lv)) for lv in levels.split(",")]
    else:
        plan = [(el, ind, fam, lv) for ind in args.indenters for el in args.elements
                for fam in args.meshes for lv in args.levels]
    results = []
    path = out / "compare_1d.json"
    if args.resume and path.exists():
        results = json.loads(path.read_text())["cases"]
    done = {(r["element"], r["indenter"], r["mesh"], r["level"]) for r in results}
    refs = {}
    rho = np.linspace(0.0, 0.6 * cap, 400)
    for ind in sorted({p[1] for p in plan} | {r["indenter"] for r in results}):
        refs[ind] = reference_1d(ind, tau, nu, cap, punch, rho)
    meta = dict(tau=tau, nu=nu, cap_radius=cap, punch_radius=punch, depths=list(DEPTHS),
                force_1d={k: v["force"] for k, v in refs.items()},
                pole_pressurized_1d=refs[next(iter(refs))]["pole_pressurized"])
    for el, ind, fam, lv in plan:
        if (el, ind, fam, lv) in done:
            continue
        case = run_case(el, lv, ind, tau, nu, cap, punch, fam)
        results.append(case)
        done.add((el, ind, fam, lv))
        print(f"{ind:5s} {el:8s} {fam:8s} level {lv:2d} {case['triangles']:7d} tri  force errors "
              f"{['%+.2e' % e for e in (np.array(case['force']) / refs[ind]['force'] - 1)]}  "
              f"{case['wall_s']:.0f} s", flush=True)
        path.write_text(json.dumps(dict(meta=meta, cases=results)))
    for case in results:
        _compare(case, refs[case["indenter"]])
    try:
        from femshell.reference.axisym import delta_c_membrane

        meta["delta_c_inf"] = float(delta_c_membrane(nu))
    except Exception as err:  # the report does not depend on it
        meta["delta_c_inf_error"] = repr(err)
    path.write_text(json.dumps(dict(meta=meta, cases=results)))
    _report(meta, results, refs, out)


def _rates(rows, k):
    """Observed rates between consecutive levels of the error at depth index ``k``."""
    e = [abs(r["force_error"][k]) for r in rows]
    return [float("nan")] + [math.log2(a / b) if a > 0 and b > 0 else float("nan")
                             for a, b in zip(e[:-1], e[1:])]


def _report(meta, results, refs, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = [f"# 2D vs 1D on the default cap (tau = {meta['tau']:.2f}, nu = {meta['nu']}, "
             f"L/l_p = {meta['cap_radius']:.3f}, punch a = {meta['punch_radius']:.4f} l_p)", "",
             "Written by `validation/compare_1d.py`.  Force errors are signed, F_2D / F_1D - 1; "
             "rates are log2 of the ratio of |errors| of consecutive levels (mesh size halves per "
             "level).  1D reference forces (femshell.reference.axisym, converged to ~1e-8): "
             + "; ".join(f"{k}: F(0.5, 1, 2) = " + ", ".join(f"{f:.8f}" for f in v["force"])
                         for k, v in refs.items())
             + f"; pressurized W_p(0) = {meta['pole_pressurized_1d']:.7f}.", ""]
    if "delta_c_inf" in meta:
        lines += [f"Membrane-limit onset of hoop compression (unbounded shell, 1D): "
                  f"delta_c^inf = {meta['delta_c_inf']:.4f} (paper: 2.5199).", ""]
    lines += ["Mesh families: `resolved` = `recipe_for` with the indenter zone resolved at every "
              "level (point: h_pole = 0.25 tau^(-3/2) 2^-level, the Foppl core at rho ~ tau^(-3/2) = "
              "3.9e-4; flat: rim spacing 0.4 (2^(1/2)/tau) 2^-level, the bending layer at the "
              "contact rim); `default` = `recipe_for` as it is (h_pole = min(h_fine/4, 0.5/tau) "
              "2^-level = 2.65e-3 at level 0; rim spacing a/4 2^-level = 0.023 at level 0).  "
              "Profile errors are max |2D - 1D| over both rays.", ""]
    lines += ["## Force errors", "",
              "| indenter | element | mesh | level | triangles | F error, delta = 0.5 / 1 / 2 | "
              "rate, delta = 0.5 / 1 / 2 | W_p(0) error | max profile error W, s_rr, s_tt "
              f"(delta = 1, {PROFILE_RANGE[0]} <= rho <= {PROFILE_RANGE[1]}) | wall s |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    keys = sorted({(r["indenter"], r["element"], r["mesh"]) for r in results},
                  key=lambda k: (k[0], k[1], k[2] != "resolved", k[2]))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for key in keys:
        rows = sorted((r for r in results if (r["indenter"], r["element"], r["mesh"]) == key),
                      key=lambda r: r["level"])
        rates = [_rates(rows, k) for k in range(len(DEPTHS))]
        for i, r in enumerate(rows):
            pe = r["profile_error"][1]
            lines.append(
                f"| {key[0]} | {key[1]} | {key[2]} | {r['level']} | {r['triangles']} | "
                + " / ".join(f"{v:+.2e}" for v in r["force_error"]) + " | "
                + " / ".join(f"{rates[k][i]:.2f}" for k in range(len(DEPTHS)))
                + f" | {r['pole_error']:+.1e} | {pe['W']:.1e}, {pe['sigma_rr']:.1e}, "
                f"{pe['sigma_tt']:.1e} | {r['wall_s']:.0f} |")
        h = np.array([2.0 ** -r["level"] for r in rows])
        e = np.array([abs(r["force_error"][1]) for r in rows])
        ax = axes[0 if key[2] == "resolved" else 1]
        ax.loglog(h, e, "o-" if key[0] == "point" else "s--", label=f"{key[1]}, {key[0]}")
    for ax, title in zip(axes, ("resolved indenter zone", "recipe_for default")):
        hh = np.array([0.25, 4.0])
        ax.loglog(hh, 2e-4 * hh, "k:", lw=0.8, label="slope 1")
        ax.loglog(hh, 2e-4 * hh ** 2, "k-.", lw=0.8, label="slope 2")
        ax.axhline(1e-3, color="0.6", lw=0.8)
        ax.set_xlabel("relative mesh size 2^-level")
        ax.set_title(title)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("|F_2D / F_1D - 1| at delta = 1")
    fig.tight_layout()
    fig.savefig(out / "force_convergence.png", dpi=130)
    plt.close(fig)
    lines += ["", "![force error against mesh size](force_convergence.png)", ""]

    lines += ["## Profiles", "",
              "Finest resolved level per element and indenter; 2D along theta = 0 and theta = pi/7 "
              "(the stresses are the P1 L2 projections of `ShellModel.probe`), 1D dotted.", ""]
    for key in keys:
        if key[2] != "resolved":
            continue
        finest = max((r for r in results if (r["indenter"], r["element"], r["mesh"]) == key),
                     key=lambda r: r["level"])
        rho = np.asarray(finest["rho"])
        fig, axes = plt.subplots(1, 3, figsize=(14, 4))
        for k, (p2, p1) in enumerate(zip(finest["profiles"], finest["profiles_1d"]
                                         if "profiles_1d" in finest else refs[key[0]]["profiles"])):
            for ax, q in zip(axes, ("W", "sigma_rr", "sigma_tt")):
                for j, (name, ray) in enumerate(p2.items()):
                    ax.plot(rho, ray[q], "-" if j == 0 else "--", color=f"C{k}", lw=1.2,
                            label=f"2D delta = {DEPTHS[k]}, theta = {name}" if q == "W" else None)
                ax.plot(rho, p1[q], "k:", lw=1.0)
        for ax, q in zip(axes, ("W", "sigma_rr", "sigma_tt")):
            ax.set_xlim(0, 3)
            ax.set_xlabel("rho")
            ax.set_title(q)
            if q != "W":
                ax.set_ylim(-0.3, 1.6)
                ax.axhline(0.0, color="0.5", lw=0.8, ls="-.")
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{key[1]}, {key[0]}, level {finest['level']} (1D dotted)")
        fig.tight_layout()
        name = f"profiles_{key[1]}_{key[0]}.png"
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
        lines += [f"![{key[1]} {key[0]} profiles]({name})", ""]
    (out / "compare_1d.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
