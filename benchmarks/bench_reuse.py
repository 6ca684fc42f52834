"""Fewer factorizations: Newton with and without reuse of the last factorization as a GMRES
preconditioner (``femshell.solve.newton.newton(reuse=True)``), side by side in one run.

Cases: pressurizing the cap (2 load steps) and indenting it by a few continuation steps
(``femshell.solve.path.indent``), on the tau = 188 default-cap geometry with a point indenter, at a
mesh size given by ``--m-max`` / ``--level``.  Medians of ``--repeat`` runs; machine and thread
count printed; JSON written to ``benchmarks/results/``.

    python benchmarks/bench_reuse.py [--m-max 40] [--level 0] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from _results import write_result   # (benchmarks/_results.py)

TAU, NU, CAP = 188.83099019266635, 0.3, 14.966629547095765


def run_case(model, constraints, reuse):
    from femshell.solve.path import indent, pressurize

    cache = {}
    options = dict(reuse=reuse, reuse_cache=cache, rtol=1e-9)
    t0 = time.perf_counter()
    x_p = pressurize(model, constraints, **options).state
    t1 = time.perf_counter()
    saved = indent(model, constraints, x_p, [0.5, 1.0, 1.5, 2.0], initial_step=0.5, **options)
    t2 = time.perf_counter()
    force = saved[-1][0]["force"]
    return dict(pressurize_s=t1 - t0, indent_s=t2 - t1, force=force,
                newton=sum(r["newton_iterations"] for r, _ in saved))


def main():
    from femshell.solve.linalg import resolve_backend
    from femshell.fem.mesh import polar_mesh, recipe_for
    from femshell.fem.model import ShellModel

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--m-max", type=int, default=40)
    ap.add_argument("--level", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    mesh = polar_mesh(recipe_for(CAP, args.m_max, delta_max=2.0, tau=TAU, level=args.level))
    model = ShellModel(mesh, TAU, NU)
    constraints = model.clamped_edge()
    machine = dict(platform=platform.platform(), cpus=os.cpu_count(),
                   threads=os.environ.get("OMP_NUM_THREADS", "default"),
                   solver=resolve_backend("auto"), load=os.getloadavg()[0])
    print(f"{mesh.t.shape[1]} triangles, {model.n_dofs} dofs; {machine}")
    rows = {False: [], True: []}
    for _ in range(args.repeat):
        for reuse in (False, True):       # interleaved: the same machine state for both
            rows[reuse].append(run_case(model, constraints, reuse))
    out = dict(machine=machine, triangles=int(mesh.t.shape[1]), dofs=int(model.n_dofs))
    print(f"{'variant':<26}{'pressurize s':>14}{'indent s':>11}{'force(2)':>14}")
    for reuse, runs in rows.items():
        med = {k: float(np.median([r[k] for r in runs])) for k in ("pressurize_s", "indent_s")}
        name = "reuse factor (GMRES)" if reuse else "factorize every iteration"
        print(f"{name:<26}{med['pressurize_s']:>14.2f}{med['indent_s']:>11.2f}"
              f"{runs[0]['force']:>14.9f}")
        out["reuse" if reuse else "factorize"] = dict(median=med, runs=runs)
    ratio = out["factorize"]["median"]["indent_s"] / out["reuse"]["median"]["indent_s"]
    print(f"indent speed-up from reuse: {ratio:.2f}x")
    write_result(f"reuse_{out['triangles']}", out)


if __name__ == "__main__":
    main()
