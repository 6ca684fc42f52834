"""PARDISO's numerical factorization under its options, on a run's own tangent.

Is there a cheaper factorization of the shell's tangent than femshell's (Bunch-Kaufman pivoting,
the classic algorithm, METIS)?  Loads a saved state of a run folder, builds its reduced tangent
under the indenter at that depth, equilibrates it as femshell does
(:func:`femshell.solve.linalg.equilibrated`), and times PARDISO's phases per variant, side by side
in one process: the analysis (phase 11, once per variant), the numerical factorization (phase
22, best of ``--repeat``), one solve (phase 33), the solve's relative residual and the inertia
PARDISO reports (``iparm(22)``, ``iparm(23)``; a variant that reports none is no use to the
stability check).  Writes ``benchmarks/results/pardiso_options_<triangles>.json``.

    python benchmarks/bench_pardiso_options.py RUN_DIR --step N [--repeat 2]

``RUN_DIR`` is a finished ``femshell run`` folder (its ``scene.toml`` and ``states/``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp

from _results import cpu_name, write_result   # (benchmarks/_results.py)

#: femshell's own settings (femshell.solve.linalg._IPARM, symmetric), Intel's 1-based numbers
BASE = {1: 1, 2: 2, 10: 8, 11: 0, 13: 0, 18: -1, 21: 1, 24: 0}
#: (label, matrix type, iparm changes)
VARIANTS = [
    ("femshell (Bunch-Kaufman, classic)", -2, {}),
    ("two-level factorization, iparm(24) = 1", -2, {24: 1}),
    ("improved two-level, iparm(24) = 10", -2, {24: 10}),
    ("1x1 diagonal pivots, iparm(21) = 0", -2, {21: 0}),
    ("parallel METIS, iparm(2) = 3", -2, {2: 3}),
    ("Cholesky (mtype 2; positive definite only)", 2, {}),
]


def _tangent(run_dir, step):
    """The equilibrated reduced tangent at saved step ``step`` of ``run_dir`` and its mesh size."""
    import csv

    from femshell.io.scene import load_scene
    from femshell.run import build_model
    from femshell.solve.linalg import equilibrated
    from femshell.wrinkling.onset import indenter_constraints

    scene = load_scene(f"{run_dir}/scene.toml")
    mesh, model, cons, _ = build_model(scene)
    rows = list(csv.DictReader(open(f"{run_dir}/steps.csv")))
    delta = float(next(r for r in rows if int(r["step"]) == step)["delta"])
    load = lambda k: np.load(f"{run_dir}/states/step_{k:05d}.npz")["state"]  # noqa: E731
    kind = scene.indenter.kind
    at = indenter_constraints(model, cons, load(0), kind,
                              scene.indenter.radius if kind == "flat" else None)
    B, _ = equilibrated(model.reduce_tangent(model.tangent(load(step)), at(delta)))
    return B, mesh.t.shape[1], delta


def _time_variant(U, B, mtype, changes, repeat):
    """Phase timings, residual and inertia of one variant on the upper triangle ``U``."""
    import pypardiso

    solver = pypardiso.PyPardisoSolver(mtype=mtype)
    solver.iparm[:] = 0
    for i, value in {**BASE, **changes}.items():
        solver.iparm[i - 1] = value
    zero = np.zeros(U.shape[0])
    out = {}
    for phase, name in ((11, "analysis_s"),) + ((22, "factorization_s"),) * repeat:
        solver.set_phase(phase)
        t0 = time.perf_counter()
        solver._call_pardiso(U, zero)
        out[name] = min(out.get(name, np.inf), time.perf_counter() - t0)
    b = np.random.default_rng(0).standard_normal(U.shape[0])
    solver.set_phase(33)
    t0 = time.perf_counter()
    x = solver._call_pardiso(U, b)
    out["solve_s"] = time.perf_counter() - t0
    out["residual"] = float(np.linalg.norm(B @ x - b) / np.linalg.norm(b))
    out["inertia"] = (int(solver.iparm[21]), int(solver.iparm[22]))
    out["perturbed_pivots"] = int(solver.iparm[13])
    solver.free_memory(everything=True)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--step", type=int, required=True, help="a step of steps.csv with a state")
    ap.add_argument("--repeat", type=int, default=2, help="numerical factorizations per variant")
    args = ap.parse_args()
    B, triangles, delta = _tangent(args.run_dir, args.step)
    U = sp.triu(B, format="csr")
    U.sort_indices()
    print(f"{cpu_name()}: {triangles} triangles, delta {delta:g}, "
          f"{U.shape[0]} free dofs, {U.nnz} upper nonzeros")
    rows = []
    for label, mtype, changes in VARIANTS:
        try:
            row = dict(variant=label, **_time_variant(U, B, mtype, changes, args.repeat))
        except Exception as err:  # noqa: BLE001 - e.g. Cholesky of an indefinite tangent
            row = dict(variant=label, error=str(err))
        rows.append(row)
        print(row, flush=True)
    write_result(f"pardiso_options_{triangles}",
                 dict(run_dir=str(args.run_dir), step=args.step, delta=delta,
                      triangles=triangles, free_dofs=U.shape[0], rows=rows))


if __name__ == "__main__":
    main()
