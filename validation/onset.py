"""Onset of wrinkling in 2D against the 1D near-threshold (NT) analysis: the default cap.

Taffetani & Vella, section 3: the axisymmetric indented cap loses stability at ``delta_c`` to a
mode with ``m_c`` wrinkles.  For the default cap (tau = 188.83, nu = 0.3, clamped at L = 14.965,
point indenter) the 1D NT analysis (:func:`femshell.reference.near_threshold.near_threshold_onset`) gives
``delta_c = 2.994017``, ``m_c = 18``, with a very flat neutral curve (``delta_c(17, 18, 19) =
2.99516, 2.99402, 2.99598``).  This script

1. builds the polar mesh: :func:`femshell.fem.mesh.recipe_for` at a level, optionally with the fine
   zone replaced by a finer radial spacing ``h_fine`` out to ``fine_radius`` -- the hoop
   compression lives in a narrow band ``0.5 < rho < 1.5``, and a mesh that smears it is too
   stable (measured: ``recipe_for(level=0)``, h = 0.087, is still stable at delta = 3.2);
2. pressurizes, walks the indentation path with a stability check (inertia) at every step from
   ``check_from`` on, and bisects for ``delta_c`` (:func:`femshell.wrinkling.find_onset`);
3. switches to the wrinkled branch at the unstable end of the bracket by injecting the
   critical mode (amplitude 1e-2 delta) and reports the energy drop, wave number and stability
   of the wrinkled state (:func:`femshell.wrinkling.switch_branch`);
4. writes ``onset.json`` and ``onset.md`` (and the per-step stability trace ``onset_steps.csv``)
   into the output folder.

Run::

    python validation/onset.py OUT_DIR [--level -1] [--h-fine 0.04] [--fine-radius 1.8]
        [--epw 16] [--tol 1e-4] [--delta-max 3.3] [--check-from 2.6] [--no-switch]
"""

import argparse
import csv
import dataclasses
import json
import logging
import pathlib
import time

import numpy as np

from femshell.fem.mesh import polar_mesh, recipe_for
from femshell.fem.model import ShellModel
from femshell.solve.path import indenter_dofs, pressurize
from femshell.wrinkling import find_onset, switch_branch

TAU, NU, CAP = 188.83, 0.3, 14.965
#: 1D NT reference (femshell.reference.near_threshold.near_threshold_onset(TAU, NU, cap_radius=CAP)).
NT_DELTA_C, NT_M_C = 2.994017, 18


def build(level, h_fine, fine_radius, epw, m_max=18, delta_max=3.2):
    """Mesh recipe and model; ``h_fine`` / ``fine_radius`` None keep the recipe's values."""
    recipe = recipe_for(CAP, m_max, delta_max=delta_max, tau=TAU, level=level,
                        elements_per_wavelength=epw)
    if h_fine:
        recipe = dataclasses.replace(recipe, h_fine=h_fine,
                                     fine_radius=fine_radius or recipe.fine_radius)
    mesh = polar_mesh(recipe)
    return recipe, ShellModel(mesh, TAU, NU)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=pathlib.Path)
    parser.add_argument("--level", type=int, default=-1)
    parser.add_argument("--h-fine", type=float, default=0.04)
    parser.add_argument("--fine-radius", type=float, default=1.8)
    parser.add_argument("--epw", type=float, default=16.0,
                        help="elements per wavelength of m_max = 18 before the level scaling")
    parser.add_argument("--tol", type=float, default=1e-4)
    parser.add_argument("--delta-max", type=float, default=3.3)
    parser.add_argument("--check-from", type=float, default=2.6)
    parser.add_argument("--no-switch", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(message)s")
    logging.getLogger("femshell.wrinkling").setLevel(logging.INFO)
    args.out.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    recipe, model = build(args.level, args.h_fine, args.fine_radius, args.epw)
    constraints = model.clamped_edge()
    timings = {"model_s": time.perf_counter() - t0}
    t = time.perf_counter()
    x_p = pressurize(model, constraints, pressure_steps=1).state
    timings["pressurize_s"] = time.perf_counter() - t
    t = time.perf_counter()
    onset = find_onset(model, constraints, x_p, args.delta_max, tol=args.tol,
                       check_from=args.check_from, initial_step=0.25, max_step=0.6)
    timings["onset_s"] = time.perf_counter() - t

    result = dict(tau=TAU, nu=NU, cap_radius=CAP, indenter="point", element=model.element_name,
                  recipe=dataclasses.asdict(recipe), triangles=int(model.mesh.t.shape[1]),
                  n_dofs=int(model.n_dofs), onset=onset.summary(),
                  nt=dict(delta_c=NT_DELTA_C, m_c=NT_M_C),
                  delta_c_error=onset.delta_c / NT_DELTA_C - 1, m_c_error=onset.m_c - NT_M_C)
    if not args.no_switch:
        t = time.perf_counter()
        dofs, s = indenter_dofs(model)
        delta = onset.mode_delta
        cons = constraints.with_prescribed(dofs, x_p[dofs] - delta * s[dofs])
        _, info = switch_branch(model, cons, onset.state, onset.mode, amplitude=1e-2 * delta)
        timings["switch_s"] = time.perf_counter() - t
        result["switch"] = dict(delta=delta, **{k: v for k, v in info.items()})
    timings["total_s"] = time.perf_counter() - t0
    result["timings"] = timings

    (args.out / "onset.json").write_text(json.dumps(result, indent=2, default=_plain))
    with open(args.out / "onset_steps.csv", "w", newline="") as f:
        keys = sorted({k for s in onset.steps for k in s})
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(onset.steps)
    lines = [
        "# Wrinkling onset, 2D vs 1D NT (default cap)", "",
        f"tau = {TAU}, nu = {NU}, L = {CAP}, point indenter, {model.element_name}; mesh level "
        f"{args.level}, h_fine = {recipe.h_fine:g} to rho = {recipe.fine_radius:g}, "
        f"{recipe.n_sectors} sectors, {result['triangles']} triangles, {result['n_dofs']} dofs", "",
        "| | 2D | 1D NT | difference |", "|---|---|---|---|",
        f"| delta_c | {onset.delta_c:.5f} (bracket {onset.bracket[0]:.5f}, "
        f"{onset.bracket[1]:.5f}) | {NT_DELTA_C} | {100 * result['delta_c_error']:+.2f} % |",
        f"| m_c | {onset.m_c} (departure: {onset.m_departure}) | {NT_M_C} | "
        f"{result['m_c_error']:+d} |", "",
        f"Lowest eigenpairs at delta = {onset.mode_delta:.6f} ({onset.negative} negative): "
        + ", ".join(f"m = {m}: {v:.3e}" for m, v in zip(onset.wave_numbers, onset.eigenvalues)),
        "",
    ]
    if "switch" in result:
        sw = result["switch"]
        lines += [f"Branch switch at delta = {sw['delta']:.5f} (mode injection, amplitude "
                  f"{sw['imperfection']['amplitude']:.3g}): energy drop {sw['energy_drop']:.3e}, "
                  f"m = {sw['wave_number']}, wrinkle amplitude {sw['wrinkle_amplitude']:.3g}, "
                  f"negative eigenvalues {sw['negative_eigenvalues']} "
                  f"({'a minimum' if sw['minimum'] else 'not a minimum'}), newton "
                  f"{sw['newton_iterations']}.", ""]
    lines += ["Timings (s): " + ", ".join(f"{k} {v:.0f}" for k, v in timings.items()), ""]
    (args.out / "onset.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return result


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


if __name__ == "__main__":
    main()
