"""Benchmark the sparse direct solvers of :mod:`femshell.solve.linalg` on a shell-like tangent.

The matrix is the FvK Newton tangent of :class:`femshell.fem.model.ShellModel` (Morley W, vector-P2
U, clamped edge, tau = 188) at an inward-deflected, hoop-compressed state, so that it is
symmetric indefinite, on the unit disk ``MeshTri.init_circle`` refined towards the pole to the
requested number of triangles (20k triangles: 119k dofs).  Should the model fail, a stand-in with
the same blocks is used (``--matrix standin``): a Morley plate (bending ``tau^-2``, tension,
``-shift`` times the mass so that a few "wrinkle" modes are negative) coupled to a vector-P2
membrane through the FvK strain ``sym(grad W0 (x) grad W) + W I``.

For every available backend the script reports the median of ``--repeat`` runs of

- ``analysis``: the symbolic analysis (METIS ordering), PARDISO phase 11; SuperLU has none apart;
- ``factorization``: the first numerical factorization (PARDISO phase 22; SuperLU: everything);
- ``refactorization``: a matrix with the same pattern and other values, analysis reused;
- ``solve``: one right-hand side (PARDISO phase 33),

with the fill ``nnz(factors) / nnz(matrix)`` (as each backend stores them: PARDISO the upper
triangle and L, SuperLU A and L + U), PARDISO's peak memory and the inertia; prints a markdown
table and writes ``benchmarks/results/linalg.json`` with the machine (processor, cores, MKL
threads, load average: the timings are only comparable at equal load).  SuperLU runs only up to
``--superlu-max`` triangles.

    python benchmarks/bench_linalg.py                   # 20k and 80k triangles
    python benchmarks/bench_linalg.py --triangles 5000 20000 --repeat 3

"""

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy
import scipy.sparse as sp

from femshell.solve import linalg


def disk_mesh(triangles):
    """Unit-disk mesh with about ``triangles`` triangles, refined towards the pole.

    Parameters
    ----------
    triangles : int
        Target number of triangles (the result has at least this many).

    Returns
    -------
    skfem.MeshTri

    """
    from skfem import MeshTri

    nrefs = max(1, int(np.floor(np.log(triangles / 4) / np.log(4))))
    mesh = MeshTri.init_circle(nrefs)
    while mesh.t.shape[1] < triangles:
        missing = triangles - mesh.t.shape[1]
        radius = np.linalg.norm(mesh.p[:, mesh.t].mean(axis=1), axis=0)
        marked = np.argsort(radius)[: max(1, min(mesh.t.shape[1], missing // 4))]
        mesh = mesh.refined(marked)
    return mesh


def standin_tangent(mesh, tau=188.0, nu=0.3, tension=1.0, shift=50.0):
    """Symmetric indefinite FvK-like tangent on ``mesh``, boundary dofs clamped.

    Returns
    -------
    scipy.sparse.csr_matrix, shape (n, n)

    """
    from skfem import Basis, BilinearForm, ElementTriMorley, ElementTriP2, ElementVector, asm
    from skfem.helpers import dd, ddot, dot, grad, sym_grad, trace

    W = Basis(mesh, ElementTriMorley())
    U = Basis(mesh, ElementVector(ElementTriP2()), quadrature=W.quadrature)

    def stress(e):
        return ((1 - nu) * e + nu * trace(e) * np.eye(2)[:, :, None, None]) / (1 - nu**2)

    @BilinearForm
    def membrane(u, v, _):
        return ddot(stress(sym_grad(u)), sym_grad(v))

    @BilinearForm
    def plate(w, v, _):
        bending = (1 - nu) * ddot(dd(w), dd(v)) + nu * trace(dd(w)) * trace(dd(v))
        return bending / tau**2 + tension * dot(grad(w), grad(v)) - shift * w * v

    @BilinearForm
    def coupling(w, v, p):
        gw0 = -p.x  # W0 = 1 - |x|^2 / 2
        gw = grad(w)
        strain = 0.5 * (gw0[:, None] * gw[None, :] + gw[:, None] * gw0[None, :])
        strain = strain + w * np.eye(2)[:, :, None, None]
        return ddot(stress(sym_grad(v)), strain)

    Kuu, Kww, Kuw = asm(membrane, U), asm(plate, W), asm(coupling, W, U)
    K = sp.bmat([[Kuu, Kuw], [Kuw.T, Kww]], format="csr")
    boundary = np.concatenate((U.get_dofs().all(), U.N + W.get_dofs().all()))
    interior = np.setdiff1d(np.arange(K.shape[0]), boundary)
    K = K[interior][:, interior].tocsr()
    return 0.5 * (K + K.T)


def model_tangent(mesh, tau=188.0, load_factor=-1.0):
    """The FvK tangent of :class:`femshell.fem.model.ShellModel` (Morley W, vector P2 U).

    Evaluated, clamped edge eliminated, at the linear pre-tensioned plate state under the load
    factor ``load_factor``: negative pushes the cap inwards, so its hoop stress is compressive
    and the tangent indefinite.  Returns ``None`` if the model cannot be imported.

    Returns
    -------
    scipy.sparse.csr_matrix, shape (n, n) or None

    """
    try:
        from femshell.fem.model import ShellModel, prestressed_plate
    except ImportError:
        return None
    try:
        model = ShellModel(mesh, tau=tau)
        constraints = model.clamped_edge()
        x = prestressed_plate(model, constraints, tension=1.0, load_factor=load_factor)
        return sp.csr_matrix(constraints.reduce_matrix(model.tangent(x)))
    except Exception as error:  # the model is young: benchmark the stand-in rather than stop
        print(f"femshell.fem.model failed ({type(error).__name__}: {error}); using the stand-in")
        return None


def machine_info():
    info = {
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "load_average": os.getloadavg(),
        "MKL_NUM_THREADS": os.environ.get("MKL_NUM_THREADS"),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
        "backends": list(linalg.available_backends()),
    }
    try:
        import pypardiso

        solver = pypardiso.PyPardisoSolver()
        info["mkl_max_threads"] = int(solver.libmkl.MKL_Get_Max_Threads())
        info["pypardiso"] = getattr(pypardiso, "__version__", "?")
    except Exception:
        pass
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = [
            {k: p.get(k) for k in ("internal_api", "version", "num_threads")}
            for p in threadpool_info()
        ]
    except ImportError:
        info["blas"] = "threadpoolctl not installed"
    return info


def time_backend(K, backend, repeat):
    """Median timings of ``backend`` on ``K`` over ``repeat`` fresh solvers.

    Each run: factorize ``K`` (analysis + factorization), refactorize a matrix with the same
    pattern and other values (PARDISO reuses the analysis; SuperLU starts over), solve once.

    """
    rng = np.random.default_rng(0)
    b = rng.standard_normal(K.shape[0])
    K2 = K.copy()
    K2.data *= 1.0 + 1e-3 * rng.random(K2.nnz)
    K2 = sp.csr_matrix(0.5 * (K2 + K2.T))
    times = {"prepare_s": [], "analysis_s": [], "factorization_s": [], "refactorization_s": [],
             "solve_s": []}
    for _ in range(repeat):
        solver = linalg.SparseSolver(backend)
        F = solver.factorize(K)
        for key in ("prepare_s", "analysis_s", "factorization_s"):
            times[key].append(F.info[key] or 0.0)
        info, inertia = dict(F.info), F.inertia
        A = K
        if backend != "superlu":  # SuperLU has no analysis to reuse
            F.free()
            F = solver.factorize(K2)
            assert F.info["analysis_reused"] and solver.analyses == 1
            times["refactorization_s"].append(F.info["factorization_s"])
            A = K2
        start = time.perf_counter()
        x = F.solve(b)
        times["solve_s"].append(time.perf_counter() - start)
        residual = np.linalg.norm(A @ x - b) / np.linalg.norm(b)
        F.free()
    result = {key: statistics.median(values) if values else None for key, values in times.items()}
    if backend == "superlu":  # no separate analysis to reuse
        result["analysis_s"] = result["refactorization_s"] = None
    result.update(
        backend=backend,
        relative_residual=float(residual),
        inertia=inertia,
        fill=info["nnz_factors"] / info["nnz_matrix"],
        info={k: v for k, v in info.items() if not k.endswith("_s")},
    )
    return result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--triangles", type=int, nargs="+", default=[20000, 80000])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--superlu-max", type=int, default=20000, help="largest mesh for SuperLU")
    parser.add_argument("--backends", nargs="+", default=list(linalg.available_backends()))
    parser.add_argument("--matrix", choices=["model", "standin"], default="model",
                        help="FvK tangent of femshell.fem.model (default) or the stand-in")
    parser.add_argument("--threads", type=int, help="set MKL_NUM_THREADS before MKL loads")
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "linalg.json"
    )
    args = parser.parse_args(argv)
    if args.threads:
        os.environ["MKL_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = str(args.threads)

    machine = machine_info()
    print("machine:", json.dumps(machine))
    runs = []
    for target in args.triangles:
        start = time.perf_counter()
        mesh = disk_mesh(target)
        K = model_tangent(mesh) if args.matrix == "model" else None
        source = "femshell.fem.model (Morley + vector P2, compressed state)"
        if K is None:
            K, source = standin_tangent(mesh), "stand-in (Morley + vector P2)"
        assemble_s = time.perf_counter() - start
        print(
            f"\n{mesh.t.shape[1]} triangles, {K.shape[0]} dofs, {K.nnz} nonzeros, "
            f"{source}, assembled in {assemble_s:.1f} s"
        )
        for backend in args.backends:
            if backend == "superlu" and target > args.superlu_max:
                continue
            result = time_backend(K, backend, args.repeat)
            result.update(
                triangles=int(mesh.t.shape[1]), dofs=int(K.shape[0]), nnz=int(K.nnz),
                matrix=source,
            )
            result["load_average"] = os.getloadavg()[0]
            runs.append(result)
            print(
                f"  {backend:8s} analysis {result['analysis_s'] or 0:7.2f} s  "
                f"factorization {result['factorization_s']:7.2f} s  "
                f"refactorization {result['refactorization_s'] or 0:7.2f} s  "
                f"solve {result['solve_s']:6.3f} s  fill {result['fill']:5.1f}x  "
                f"inertia {result['inertia']}  residual {result['relative_residual']:.1e}"
            )

    header = (
        "| triangles | dofs | backend | prepare [s] | analysis [s] | factorization [s] "
        "| refactorization [s] | solve [s] | fill | memory [MB] | inertia (+, -, 0) | load avg |"
    )
    print("\n" + header)
    print("|" + "---|" * 12)
    for r in runs:
        analysis = "-" if r["analysis_s"] is None else f"{r['analysis_s']:.2f}"
        refactor = "-" if r["refactorization_s"] is None else f"{r['refactorization_s']:.2f}"
        memory = r["info"].get("memory_mb")
        memory = "-" if memory is None else f"{memory:.0f}"
        print(
            f"| {r['triangles']} | {r['dofs']} | {r['backend']} | {r['prepare_s']:.2f} | "
            f"{analysis} | {r['factorization_s']:.2f} | {refactor} | {r['solve_s']:.3f} | "
            f"{r['fill']:.1f}x | {memory} | {r['inertia']} | {r['load_average']:.1f} |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": machine, "runs": runs}, indent=2) + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
