"""Per-factorization overhead of :mod:`femshell.solve.linalg`: everything but PARDISO's phase 22.

On the default scene's tangent (the packaged ``default.toml``, 395k dofs, at the pressurized
state; building it takes ~1 min) the script times, side by side in one process and on one
PARDISO analysis, the old preparation (kept below as ``_old_*``: the code before the fused
gather) and the new one, for

- ``factorize``: :func:`femshell.solve.linalg.factorize`'s path, old ``equilibrated(K)`` (copy,
  scale), then the random-matvec symmetry check and the ``bincount`` gather of the upper
  triangle; new :meth:`SparseSolver.factorize_equilibrated` (pairs scaled as they are gathered,
  the symmetry check on those pairs);
- ``newton shifted``: Newton's Levenberg--Marquardt step ``S K S + mu I`` (old: ``equilibrated``,
  ``copy``, ``setdiag``, ``factorize``; new: ``factorize_equilibrated(K, shift=mu)``),

each the median (and min) of ``--repeat`` runs (old and new alternate): the overhead (wall time of the call
minus the factor's own ``factorization_s``, PARDISO's phase 22) and the whole call.  The one-off
cost of a new pattern (the gather map) and a stage-by-stage breakdown of the overhead (no
PARDISO) are timed too.  It checks that both paths hand PARDISO the same data (max abs and
relative difference), and give the same inertia and solves; prints a markdown table and writes
``benchmarks/results/factor_overhead.json`` with the machine.

    python benchmarks/bench_factor_overhead.py                   # default scene, 5 repeats
    python benchmarks/bench_factor_overhead.py --repeat 3 --matrix K.npz   # a saved tangent
    python benchmarks/bench_factor_overhead.py --save-matrix K.npz         # keep it for later
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
import scipy
import scipy.sparse as sp

import _results   # (benchmarks/_results.py)
from _results import write_result
from femshell.solve import linalg


# --------------------------------------------------------------------------- the old path
# Verbatim (but for names) from femshell/solve/linalg.py before the fused gather; its
# symmetry check is still the library's own (`linalg._check_symmetric`).

def _old_as_square_csr(A):
    A = sp.csr_matrix(A, dtype=np.float64)
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    return A


class _OldUpperMap:
    def __init__(self, A):
        n = A.shape[0]
        self.n = n
        self.indptr = A.indptr.copy()
        self.indices = A.indices.copy()
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(A.indptr))
        cols = A.indices.astype(np.int64)
        lo, hi = np.minimum(rows, cols), np.maximum(rows, cols)
        diagonal = np.arange(n, dtype=np.int64) * (n + 1)
        keys, inverse = np.unique(np.concatenate((lo * n + hi, diagonal)), return_inverse=True)
        self.target = inverse[:A.nnz].astype(np.intp)
        self.weight = np.where(rows == cols, 1.0, 0.5)
        self.u_indices = (keys % n).astype(np.int32)
        self.u_indptr = np.searchsorted(keys // n, np.arange(n + 1)).astype(np.int32)

    def fits(self, A):
        return (A.shape[0] == self.n and A.indices.size == self.indices.size
                and np.array_equal(A.indptr, self.indptr)
                and np.array_equal(A.indices, self.indices))

    def __call__(self, A):
        data = np.bincount(self.target, weights=self.weight * A.data,
                           minlength=self.u_indices.size)
        return sp.csr_matrix((data, self.u_indices, self.u_indptr), shape=(self.n, self.n))


_OLD_MAPS = []


def _old_upper_csr(A):
    for k, upper in enumerate(_OLD_MAPS):
        if upper.fits(A):
            _OLD_MAPS.append(_OLD_MAPS.pop(k))
            return upper(A)
    upper = _OldUpperMap(A)
    _OLD_MAPS.append(upper)
    del _OLD_MAPS[:-3]
    return upper(A)


def _old_equilibrated(A):
    A = sp.csr_matrix(A)
    d = np.abs(A.diagonal())
    d[d == 0.0] = 1.0
    s = 1.0 / np.sqrt(d)
    B = A.copy()
    B.data *= np.repeat(s, np.diff(A.indptr)) * s[A.indices]
    return B, s


def _old_solver_factorize(solver, B, stages=None):
    """The old ``SparseSolver.factorize`` on PARDISO's symmetric path (``stages``: times)."""
    clock = [time.perf_counter()]
    B = _old_as_square_csr(B)
    clock.append(time.perf_counter())
    linalg._check_symmetric(B)     # (unchanged since: SuperLU's path still checks this way)
    clock.append(time.perf_counter())
    U = _old_upper_csr(B)
    clock.append(time.perf_counter())
    if stages is not None:
        stages.update(as_square_csr=clock[1] - clock[0], check_symmetric=clock[2] - clock[1],
                      upper_gather=clock[3] - clock[2])
        return U
    return solver._pardiso_factor(U, clock[0])


def old_factorize(solver, K, stages=None):
    """``(factor, s)`` the old way: ``equilibrated`` then the solver."""
    start = time.perf_counter()
    B, s = _old_equilibrated(K)
    if stages is not None:
        stages["equilibrated"] = time.perf_counter() - start
    return _old_solver_factorize(solver, B, stages), s


def old_shifted(solver, K, mu):
    """Newton's old shifted step: ``equilibrated``, copy, ``setdiag``, factorize."""
    A, s = _old_equilibrated(K)
    B = A.copy()
    B.setdiag(A.diagonal() + mu)
    return _old_solver_factorize(solver, B), s


# --------------------------------------------------------------------------- the new path

def new_factorize(solver, K, stages=None):
    """``(factor, s)`` by :meth:`SparseSolver.factorize_equilibrated`, or its stages timed."""
    if stages is None:
        return solver.factorize_equilibrated(K)
    clock = [time.perf_counter()]
    A = linalg._as_square_csr(K, sort=False)
    A, pattern = linalg._pattern(A)
    clock.append(time.perf_counter())
    s = linalg._equilibration_scale(A, pattern)
    clock.append(time.perf_counter())
    U, norms = pattern.upper(A.data, s)
    clock.append(time.perf_counter())
    linalg._check_pairs(norms)
    clock.append(time.perf_counter())
    stages.update(pattern_lookup=clock[1] - clock[0], scale=clock[2] - clock[1],
                  upper_gather=clock[3] - clock[2], check_symmetric=clock[4] - clock[3])
    return U, s


# --------------------------------------------------------------------------- measurement

def default_tangent():
    """The reduced tangent of the packaged default scene at its pressurized state."""
    from importlib.resources import files

    from femshell.io.scene import load_scene
    from femshell.run import build_model
    from femshell.solve.path import pressurize

    scene = load_scene(files("femshell") / "scenes" / "default.toml")
    mesh, model, cons, info = build_model(scene)
    x = pressurize(model, cons, pressure_steps=1).state
    return model.reduce_tangent(model.tangent(x), cons).tocsr()


def timed(call):
    """``(overhead_s, total_s, factor, s)`` of ``call()`` returning ``(factor, s)``."""
    start = time.perf_counter()
    factor, s = call()
    total = time.perf_counter() - start
    return total - factor.info["factorization_s"], total, factor, s


def side_by_side(variants, repeat):
    """Medians of ``repeat`` alternating runs of each ``variants[name] = (old, new)``; every
    factor freed at once (a live one would hold a PARDISO slot and force a new analysis)."""
    results = {}
    for name, calls in variants.items():
        runs = {"old": [], "new": []}
        for _ in range(repeat):
            for which, call in zip(("old", "new"), calls):
                overhead, total, factor, _ = timed(call)
                factor.free()
                runs[which].append((overhead, total))
        results[name] = {which: {"overhead_s": statistics.median(r[0] for r in rs),
                                 "overhead_min_s": min(r[0] for r in rs),
                                 "total_s": statistics.median(r[1] for r in rs),
                                 "runs": rs} for which, rs in runs.items()}
    return results


def compare(calls, K):
    """Differences between the old and new factors: PARDISO's inputs, inertia, a solve."""
    (F_old, s_old), (F_new, s_new) = (call() for call in calls)
    a, b = F_old._data, F_new._data
    x = np.random.default_rng(0).standard_normal(K.shape[0])
    y_old, y_new = s_old * F_old.solve(s_old * x), s_new * F_new.solve(s_new * x)
    return {
        "identical_data": bool(a.shape == b.shape and np.array_equal(a, b)),
        "max_abs_difference": float(np.abs(a - b).max()),
        "max_relative_difference": float((np.abs(a - b) / np.maximum(np.abs(a), 1e-300)).max()),
        "identical_scale": bool(np.array_equal(s_old, s_new)),
        "inertia_old": list(F_old.inertia), "inertia_new": list(F_new.inertia),
        "solve_max_relative_difference": float(np.abs(y_old - y_new).max()
                                               / np.abs(y_old).max()),
        "analyses_shared": F_old._handle is F_new._handle,
    }


def stage_times(solver, K, repeat):
    """Median time of each stage of both preparations (no PARDISO)."""
    out = {}
    for which, run in (("old", old_factorize), ("new", new_factorize)):
        samples = []
        for _ in range(repeat):
            stages = {}
            run(solver, K, stages)
            samples.append(stages)
        out[which] = {k: statistics.median(s[k] for s in samples) for k in samples[0]}
    return out


def pattern_build(K):
    """One-off cost of a new pattern: the old ``_UpperMap``, the new ``_Pattern``."""
    B, _ = _old_equilibrated(K)
    t0 = time.perf_counter()
    _OldUpperMap(B)
    t1 = time.perf_counter()
    linalg._Pattern(K)
    return {"old_s": t1 - t0, "new_s": time.perf_counter() - t1}


def machine():
    """The machine (``_results.machine``), versions and MKL's thread setting."""
    return {**_results.machine(), "python": sys.version.split()[0], "numpy": np.__version__,
            "scipy": scipy.__version__, "MKL_NUM_THREADS": os.environ.get("MKL_NUM_THREADS")}


def table(results, n, nnz):
    """Markdown rows: per-call overhead and whole call, old and new, in ms."""
    lines = [f"n = {n}, nnz = {nnz}; medians (min)",
             "| call | overhead old ms | overhead new ms | speed-up | factorize old s | "
             "factorize new s |", "|---|---|---|---|---|---|"]
    for name, r in results.items():
        o, w = r["old"], r["new"]
        lines.append(f"| {name} | {1e3 * o['overhead_s']:.0f} ({1e3 * o['overhead_min_s']:.0f}) "
                     f"| {1e3 * w['overhead_s']:.0f} ({1e3 * w['overhead_min_s']:.0f}) | "
                     f"{o['overhead_s'] / w['overhead_s']:.1f}x | {o['total_s']:.2f} | "
                     f"{w['total_s']:.2f} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--matrix", help="a saved tangent (scipy.sparse.save_npz) to use")
    parser.add_argument("--save-matrix", help="save the default scene's tangent here")
    parser.add_argument("--shift", type=float, default=1e-3, help="Newton's mu")
    args = parser.parse_args(argv)
    K = sp.load_npz(args.matrix).tocsr() if args.matrix else default_tangent()
    if args.save_matrix:
        sp.save_npz(args.save_matrix, K, compressed=False)
    info = {"machine": machine(), "n": K.shape[0], "nnz": int(K.nnz), "repeat": args.repeat}
    print(info["machine"])
    info["pattern_build"] = pattern_build(K)
    solver = linalg.SparseSolver("pardiso")
    for call in (old_factorize, new_factorize):                    # warm up: maps, analysis
        call(solver, K)[0].free()
    variants = {
        "factorize": (lambda: old_factorize(solver, K), lambda: new_factorize(solver, K)),
        "newton shifted": (lambda: old_shifted(solver, K, args.shift),
                           lambda: solver.factorize_equilibrated(K, shift=args.shift)),
    }
    results = side_by_side(variants, args.repeat)
    info["results"] = results
    info["comparison"] = {name: compare(calls, K) for name, calls in variants.items()}
    info["stages"] = stage_times(solver, K, args.repeat)
    info["analyses"] = solver.analyses
    info["machine"]["load_average_end"] = os.getloadavg()
    print(table(results, K.shape[0], K.nnz))
    print("pattern build", info["pattern_build"])
    print("stages", info["stages"])
    print("comparison", info["comparison"])
    write_result("factor_overhead", info)


if __name__ == "__main__":
    main()
