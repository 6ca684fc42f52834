"""2D onset (delta_c, m_c by bisection) on the default cap per element and mesh, against the 1D NT.

The issue's acceptance for the onset: on the default tau = 188 cap (flat 5 mm punch, clamped at
L / l_p = 14.967) the 2D FE onset and the 1D near-threshold analysis of the same cap agree, m_c
within +-1 and delta_c within 1 %.  The 1D NT neutral curve there is very flat (delta_c(m) =
2.74124 at m = 18, 2.74425 at m = 20: 0.11 % apart), so the 2D pick of m_c is decided by
differences far below the discretization error of delta_c itself.  This script measures, per
variant of the mesh recipe (``femshell.fem.mesh.recipe_for(..., onset_band=True)`` at a ``level``,
with recipe fields replaced) and deflection element:

1. the 2D axisymmetric branch at ``f * delta_c^1D`` for the given factors (damped Newton to the
   first depth, plain Newton from secant predictors after it:
   ``validation/onset_band.py::branch_inertia``), its inertia;
2. between the last stable and the first unstable of those depths, ``locate_onset`` (bisection
   on the inertia, down to one ``cos / sin`` pair), the lowest eigenpairs at the bracket's
   unstable end and their wave numbers.

Run::

    python validation/onset_elements.py OUT_DIR VARIANT [VARIANT ...] [--factors 0.99 1.0 ...]

with VARIANT one of :data:`VARIANTS`.  Each variant writes ``OUT_DIR/<variant>.json``; the report
``OUT_DIR/onset_elements.md`` tabulates every JSON in OUT_DIR.
"""

import argparse
import dataclasses
import importlib.util
import json
import logging
import pathlib
import platform
import sys
import time

import numpy as np

from femshell.fem.mesh import mesh_quality, polar_mesh, recipe_for, ring_radii, ring_sectors
from femshell.fem.model import ShellModel
from femshell.solve.path import pressurize
from femshell.wrinkling import locate_onset

HERE = pathlib.Path(__file__).resolve().parent

#: The default cap (femshell/scenes/default.toml) and its 1D NT onset
#: (femshell.reference.near_threshold.near_threshold_onset(TAU, 0.3, cap_radius=CAP, indenter="flat",
#: punch_radius=PUNCH)).
TAU, CAP, PUNCH, M_MAX = 188.83099019266635, 14.966629547095765, 0.09354143466934854, 88
DELTA_C_1D, M_C_1D = 2.74124, 18

#: name -> (deflection element, recipe level, recipe fields replaced)
VARIANTS = {
    "morley-0": ("morley", 0, {}),
    "morley-0-aspect3": ("morley", 0, dict(max_radial_aspect=3.0)),
    "morley-0-band013": ("morley", 0, dict(h_band=0.013072846844857267)),
    "argyris-1-aspect4": ("argyris", -1, dict(max_radial_aspect=4.0)),
}


def _load(name):
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def variant_recipe(variant):
    """The mesh recipe of a variant (the default scene's, ``onset_band=True``, at its level)."""
    element, level, changes = VARIANTS[variant]
    recipe = recipe_for(CAP, M_MAX, delta_max=5.0, tau=TAU, punch_radius=PUNCH,
                        elements_per_wavelength=6.0, onset_band=True, punch_layer=False,
                        level=level)
    return element, dataclasses.replace(recipe, **changes)


def onset_of(variant, factors=(0.99, 1.0)):
    """Measure one variant: a dict with the mesh, the inertia at the factors and the onset."""
    element, recipe = variant_recipe(variant)
    mesh = polar_mesh(recipe)
    radii = ring_radii(recipe)
    sectors = ring_sectors(recipe, radii)
    t0 = time.perf_counter()
    model = ShellModel(mesh, TAU, 0.3, element=element)
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, pressure_steps=2).state
    depths = [f * DELTA_C_1D for f in sorted(factors)]
    records, states = _load("onset_band").branch_inertia(model, constraints, x_p, depths,
                                                         "flat", PUNCH)
    out = dict(variant=variant, element=element, level=VARIANTS[variant][1],
               changes=VARIANTS[variant][2], triangles=mesh_quality(mesh)["triangles"],
               dofs=int(model.n_dofs), h_band=recipe.h_band,
               sectors={str(r): int(sectors[np.searchsorted(radii[1:], r)])
                        for r in (0.4, 0.5, 0.7, 1.0)},
               inertia={f"{d / DELTA_C_1D:.3f}": r["negative_eigenvalues"]
                        for d, r in zip(depths, records)})
    lo = hi = None
    for d, r, x in zip(depths, records, states):
        if r["negative_eigenvalues"] == 0:
            lo = (d, x)
        elif hi is None:
            hi = (d, x)
    if lo is None or hi is None or hi[0] < lo[0]:
        out.update(located=False, wall_s=time.perf_counter() - t0)
        return out
    onset = locate_onset(model, constraints, x_p, lo, hi, kind="flat", punch_radius=PUNCH,
                         tol=1e-3, k=8)
    out.update(located=True, delta_c=float(onset.delta_c), bracket=[float(b) for b in
                                                                    onset.bracket],
               m_c=int(onset.m_c), rel=float(onset.delta_c / DELTA_C_1D - 1),
               eigenvalues=[float(v) for v in onset.eigenvalues],
               wave_numbers=[int(w) for w in onset.wave_numbers],
               wall_s=time.perf_counter() - t0)
    return out


def report(out_dir):
    rows = [json.loads(p.read_text()) for p in sorted(pathlib.Path(out_dir).glob("*.json"))]
    lines = ["# 2D onset per element and mesh on the default cap, against the 1D NT", "",
             f"tau = {TAU:.5g}, cap L/l_p = {CAP:.5g}, flat punch a = {PUNCH:.4g} l_p, clamped; "
             f"1D NT of the same cap: delta_c = {DELTA_C_1D}, m_c = {M_C_1D} (neutral depths "
             "2.7507 / 2.74124 / 2.74425 at m = 16 / 18 / 20).  Acceptance: m_c within +-1, "
             "delta_c within 1 %.  Written by `validation/onset_elements.py`.", "",
             "| variant | element | level | recipe changes | h_band | sectors at rho 0.4/0.5/0.7/1.0 "
             "| triangles | dofs | inertia at f delta_c^1D | delta_c (bracket) | vs 1D | m_c "
             "| lowest pairs (m) | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        inertia = ", ".join(f"{k}: {v}" for k, v in r["inertia"].items())
        if r.get("located"):
            pairs = "/".join(str(m) for m in r["wave_numbers"][::2])
            onset = (f"{r['delta_c']:.5f} [{r['bracket'][0]:.5f}, {r['bracket'][1]:.5f}] | "
                     f"{100 * r['rel']:+.3f} % | {r['m_c']} | {pairs}")
        else:
            onset = "not bracketed by the factors | - | - | -"
        lines.append(f"| {r['variant']} | {r['element']} | {r['level']} | {r['changes'] or '-'} | "
                     f"{r['h_band']:.4f} | {'/'.join(str(v) for v in r['sectors'].values())} | "
                     f"{r['triangles']} | {r['dofs']} | {inertia} | {onset} | "
                     f"{r['wall_s']:.0f} |")
    lines += ["", f"Machine: {platform.platform()}; wall times are single runs, 1 MKL thread, "
              "on a shared 2-core VM (load 2-4).", ""]
    text = "\n".join(lines)
    (pathlib.Path(out_dir) / "onset_elements.md").write_text(text)
    return text


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=pathlib.Path)
    parser.add_argument("variants", nargs="*", metavar="VARIANT",
                        help="any of " + ", ".join(sorted(VARIANTS)) + " (none: report only)")
    parser.add_argument("--factors", type=float, nargs="+", default=[0.99, 1.0])
    args = parser.parse_args(argv)
    unknown = sorted(set(args.variants) - set(VARIANTS))
    if unknown:
        parser.error(f"unknown variant(s) {unknown}; choose from {sorted(VARIANTS)}")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    for name in ("skfem", "femshell.fem.assembly"):
        logging.getLogger(name).setLevel(logging.WARNING)
    args.out.mkdir(parents=True, exist_ok=True)
    for variant in args.variants:
        result = onset_of(variant, args.factors)
        (args.out / f"{variant}.json").write_text(json.dumps(result, indent=2))
    print(report(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
