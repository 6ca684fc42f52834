"""Core timings: model set-up, residual, tangent, reduction, factorization and solve.

For Morley and Argyris on polar meshes of about 20k, 80k and 320k triangles (the default cap,
tau = 188.83, at a pressurized-and-indented state), the median of ``--repeat`` runs of each
stage; a table is printed and JSON written.  The naive path (scikit-fem forms + scipy spsolve) is
timed beside femshell's with ``--naive``, at every size up to ``--naive-max`` triangles
(default 100k: SuperLU's fill makes the naive solve minutes long past that).

    python benchmarks/bench_core.py [--sizes 20000 80000 320000] [--elements morley argyris]
                                    [--naive] [--naive-max 100000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np


def _median(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _mesh_for(triangles):
    """The polar default-cap mesh whose size is nearest ``triangles`` (varying level, m_max and
    sectors per wavelength): 20.4k, 86.8k, 360.7k triangles for the default sizes."""
    from femshell.fem.mesh import polar_mesh, recipe_for

    best = None
    for level in (-1, 0, 1):                   # (level 2 starts at 565k triangles)
        for m_max in (24, 96, 192, 384):
            for per_wavelength in (8, 12, 24):
                recipe = recipe_for(14.965, m_max, delta_max=5.0, tau=188.83, level=level,
                                    elements_per_wavelength=per_wavelength)
                err = abs(np.log(polar_mesh(recipe).t.shape[1] / triangles))
                if best is None or err < best[0]:
                    best = (err, recipe, level, m_max)
    return polar_mesh(best[1]), best[2], best[3]


def bench(element, triangles, repeat, naive=False):
    from femshell.solve.linalg import factorize, resolve_backend
    from femshell.fem.model import ShellModel

    mesh, level, m_max = _mesh_for(triangles)
    t0 = time.perf_counter()
    model = ShellModel(mesh, 188.83, 0.3, element=element)
    constraints = model.clamped_edge()
    setup = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    x = constraints.expand(1e-2 * rng.standard_normal(constraints.n_free))
    row = dict(element=element, triangles=int(mesh.t.shape[1]), level=level, m_max=m_max,
               dofs=int(model.n_dofs), free=int(constraints.n_free), setup_s=setup)
    row["residual_s"], _ = _median(lambda: model.residual(x), repeat)
    row["tangent_s"], K = _median(lambda: model.tangent(x), repeat)
    row["reduce_s"], Ky = _median(lambda: model.reduce_tangent(K, constraints), repeat)
    g = constraints.reduce_vector(model.residual(x))
    row["backend"] = resolve_backend("auto")
    row["factorize_s"], F = _median(lambda: factorize(Ky), repeat)
    row["solve_s"], _ = _median(lambda: F.solve(g), repeat)
    row["newton_iteration_s"] = (row["residual_s"] + row["tangent_s"] + row["reduce_s"]
                                 + row["factorize_s"] + row["solve_s"])
    if naive:
        from scipy.sparse.linalg import spsolve

        forms = ShellModel(mesh, 188.83, 0.3, element=element, assembly="forms")
        row["naive_assembly_s"], Kf = _median(
            lambda: (forms.residual(x), forms.tangent(x))[1], repeat)
        Kfy = constraints.reduce_matrix(Kf)
        row["naive_solve_s"], _ = _median(lambda: spsolve(Kfy.tocsc(), g), 1)
        row["naive_iteration_s"] = row["naive_assembly_s"] + row["naive_solve_s"]
        row["speedup"] = row["naive_iteration_s"] / row["newton_iteration_s"]
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[20000, 80000, 320000])
    parser.add_argument("--elements", nargs="+", default=["morley", "argyris"])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--naive", action="store_true",
                        help="also time scikit-fem forms + scipy spsolve (up to --naive-max)")
    parser.add_argument("--naive-max", type=int, default=100000,
                        help="largest mesh (triangles) the naive path is timed on")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "core.json"))
    args = parser.parse_args(argv)
    machine = dict(platform=platform.platform(), processor=platform.processor(),
                   cpus=os.cpu_count(), mkl_threads=os.environ.get("MKL_NUM_THREADS", "default"))
    print(f"machine: {machine}")
    rows = []
    for element in args.elements:
        for i, size in enumerate(sorted(args.sizes)):
            try:
                row = bench(element, size, args.repeat,
                            naive=args.naive and (i == 0 or size <= args.naive_max))
            except MemoryError as err:
                row = dict(element=element, triangles=size, error=f"MemoryError: {err}")
            rows.append(row)
            print(json.dumps(row), flush=True)
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps(dict(machine=machine, rows=rows), indent=2))
    cols = ["element", "triangles", "dofs", "setup_s", "residual_s", "tangent_s", "reduce_s",
            "factorize_s", "solve_s", "newton_iteration_s", "naive_iteration_s", "speedup"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(f"{r[c]:.3g}" if isinstance(r.get(c), float) else str(r.get(c, ""))
                                for c in cols) + " |")


if __name__ == "__main__":
    main()
