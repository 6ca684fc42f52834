"""pyamg against the direct solver on the pressurized cap's tangent, side by side.

Variants, each solving ``K_y p = r`` to a relative residual of 1e-8 at the pressurized state of
the tau = 188 default-cap geometry (Morley W + P2 U, clamped edge):

1. PARDISO (symmetric indefinite, analysis included, then factorization + solve);
2. pyamg smoothed aggregation (SA) as the preconditioner of CG on the whole reduced tangent;
3. CG on the in-plane block alone with SA built on the rigid-body near-nullspace (the two
   translations and the rotation) -- the block where AMG is at home (a vector Laplacian).

Medians of ``--repeat`` runs, machine printed, JSON written.

    python benchmarks/bench_pyamg.py [--m-max 24] [--level -1] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from _results import write_result   # (benchmarks/_results.py)

TAU, NU, CAP = 188.83099019266635, 0.3, 14.966629547095765


def cg_solve(A, b, M=None, rtol=1e-8, maxiter=2000):
    count = [0]

    def cb(_):
        count[0] += 1

    x, info = spla.cg(A, b, M=M, rtol=rtol, atol=0.0, maxiter=maxiter, callback=cb)
    rel = np.linalg.norm(A @ x - b) / np.linalg.norm(b)
    return count[0], info, rel


def main():
    import pyamg

    from femshell.solve.linalg import SparseSolver, resolve_backend
    from femshell.fem.mesh import polar_mesh, recipe_for
    from femshell.fem.model import ShellModel
    from femshell.solve.path import pressurize

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--m-max", type=int, default=24)
    ap.add_argument("--level", type=int, default=-1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    mesh = polar_mesh(recipe_for(CAP, args.m_max, delta_max=2.0, tau=TAU, level=args.level))
    model = ShellModel(mesh, TAU, NU)
    cons = model.clamped_edge()
    x = pressurize(model, cons).state
    K = cons.reduce_matrix(model.tangent(x)).tocsr()
    d = np.abs(K.diagonal())
    S = sp.diags(1 / np.sqrt(d))
    A = (S @ K @ S).tocsr()                       # equilibrated, as femshell factorizes it
    rng = np.random.default_rng(0)
    b = rng.standard_normal(A.shape[0])
    # the in-plane block (free U dofs) and its rigid-body modes
    Zu = cons.Z[: model.n_inplane]
    u_cols = np.flatnonzero(np.asarray(abs(Zu).sum(axis=0)).ravel() > 0)
    Auu = A[u_cols][:, u_cols].tocsr()
    # rigid-body modes of the in-plane block: translations and the rotation (-y, x), restricted
    # to its free dofs and scaled like A (S^-1)
    ib = model.inplane_basis
    locs = ib.doflocs
    comp = np.zeros(ib.N, dtype=int)
    comp[ib.split_indices()[1]] = 1
    rows = np.asarray(Zu[:, u_cols].tocsc().argmax(axis=0)).ravel()   # global U dof per column
    B = np.zeros((u_cols.size, 3))
    B[:, 0] = comp[rows] == 0
    B[:, 1] = comp[rows] == 1
    B[:, 2] = np.where(comp[rows] == 0, -locs[1, rows], locs[0, rows])
    B *= np.sqrt(d[u_cols])[:, None]
    machine = dict(platform=platform.platform(), cpus=os.cpu_count(),
                   solver=resolve_backend("auto"), load=os.getloadavg()[0],
                   pyamg=pyamg.__version__)
    print(f"{mesh.t.shape[1]} triangles, reduced tangent {A.shape[0]} dofs "
          f"(in-plane block {Auu.shape[0]}); {machine}")
    results = {"pardiso": [], "sa_cg_full": [], "sa_cg_inplane": []}
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        F = SparseSolver().factorize(A)
        p = F.solve(b)
        results["pardiso"].append(dict(s=time.perf_counter() - t0, iterations=0,
                                       rel=float(np.linalg.norm(A @ p - b) / np.linalg.norm(b))))
        del F
        t0 = time.perf_counter()
        ml = pyamg.smoothed_aggregation_solver(A, max_coarse=500)
        it, info, rel = cg_solve(A, b, M=ml.aspreconditioner(cycle="V"))
        results["sa_cg_full"].append(dict(s=time.perf_counter() - t0, iterations=it,
                                          converged=info == 0, rel=float(rel)))
        t0 = time.perf_counter()
        ml = pyamg.smoothed_aggregation_solver(Auu, B=B, max_coarse=500)
        it, info, rel = cg_solve(Auu, b[: Auu.shape[0]], M=ml.aspreconditioner(cycle="V"))
        results["sa_cg_inplane"].append(dict(s=time.perf_counter() - t0, iterations=it,
                                             converged=info == 0, rel=float(rel)))
    out = dict(machine=machine, triangles=int(mesh.t.shape[1]), dofs=int(A.shape[0]))
    print(f"{'variant':<34}{'median s':>10}{'iterations':>12}{'rel. residual':>15}")
    for name, runs in results.items():
        med = float(np.median([r["s"] for r in runs]))
        print(f"{name:<34}{med:>10.2f}{runs[0]['iterations']:>12d}{runs[0]['rel']:>15.2e}")
        out[name] = dict(median_s=med, runs=runs)
    write_result(f"pyamg_{out['triangles']}", out)


if __name__ == "__main__":
    main()
