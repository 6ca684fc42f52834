"""Benchmark: scikit-fem's ElementTriArgyris against femshell's ElementTriArgyrisAffine.

For each mesh, the time to build ``Basis(mesh, element)`` and to assemble the bending
stiffness ``dd(u) : dd(v)``, median of three runs, and the peak memory (tracemalloc) of one
Basis construction.  skfem's element is run only where one Basis construction is expected
to take under a minute (estimated from the previous size, linear in the number of
triangles).  Meshes are ``MeshTri.init_tensor`` squares with ``2 (n - 1)^2`` triangles.
Both elements use the same quadrature (skfem's default for degree 5, ``intorder=10``,
25 points) unless stated.

Run::

    python benchmarks/bench_argyris.py            # 968, 5000, 20000 triangles
    python benchmarks/bench_argyris.py --large    # also 80000 and 320000 (new element only)
"""
import os

# One BLAS thread (set before numpy loads): on a shared 2-core machine multithreaded OpenBLAS
# makes the small per-element matrix products erratic (measured 0.6 ms vs 100 ms).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import skfem  # noqa: E402
from skfem import Basis, BilinearForm, ElementTriArgyris, MeshTri  # noqa: E402
from skfem.helpers import dd, ddot  # noqa: E402

from femshell.fem.argyris import ElementTriArgyrisAffine  # noqa: E402

from _results import cpu_name  # noqa: E402  (benchmarks/_results.py)

SKFEM_LIMIT = 60.0  # seconds for one skfem Basis construction
REPEATS = 3


@BilinearForm
def bending(u, v, w):
    return ddot(dd(u), dd(v))


def square(n):
    """Unit square with ``2 (n - 1)^2`` triangles."""
    x = np.linspace(0.0, 1.0, n)
    return MeshTri.init_tensor(x, x)


def timed(element, mesh, intorder, assemble=True):
    """Seconds for Basis construction and for the bending assembly."""
    t0 = time.perf_counter()
    basis = Basis(mesh, element, intorder=intorder)
    t1 = time.perf_counter()
    if assemble:
        bending.assemble(basis)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1


def peak_memory(element, mesh, intorder):
    """Peak traced memory (bytes) of one Basis construction, and the size of its basis arrays."""
    tracemalloc.start()
    basis = Basis(mesh, element, intorder=intorder)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    stored = sum(a.nbytes for field in basis.basis for a in
                 (field[0].value, field[0].grad, field[0].hess))
    return peak, stored


def machine():
    return (f"{cpu_name()}, {os.cpu_count()} cores; Python {platform.python_version()}, "
            f"numpy {np.__version__}, scipy {scipy.__version__}, scikit-fem {skfem.__version__}; "
            f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; "
            f"load average {os.getloadavg()[0]:.1f}")


def main(large=False):
    cases = [(23, 10), (51, 10), (101, 10)]
    if large:
        cases += [(201, 6), (401, 6)]
    print(machine())
    print(f"median of {REPEATS}; Basis = Basis(mesh, element); asm = dd:dd stiffness\n")
    header = (f"{'triangles':>9} {'intorder':>8} | {'skfem Basis':>11} {'skfem asm':>9} | "
              f"{'new Basis':>9} {'new asm':>8} | {'speed-up':>8} | {'skfem peak MB':>13} "
              f"{'new peak MB':>11} {'stored MB':>9}")
    print(header)
    print('-' * len(header))
    skfem_estimate = 0.0
    skfem_per_triangle = None
    for n, intorder in cases:
        mesh = square(n)
        nt = mesh.nelements
        assemble = nt <= 80000
        reps = REPEATS if nt <= 80000 else 1
        new = [timed(ElementTriArgyrisAffine(), mesh, intorder, assemble) for _ in range(reps)]
        new_b = statistics.median(t[0] for t in new)
        new_a = statistics.median(t[1] for t in new)
        if skfem_per_triangle is not None:
            skfem_estimate = skfem_per_triangle * nt
        if intorder == 10 and skfem_estimate < SKFEM_LIMIT:
            old = [timed(ElementTriArgyris(), mesh, intorder) for _ in range(REPEATS)]
            old_b = statistics.median(t[0] for t in old)
            old_a = statistics.median(t[1] for t in old)
            skfem_per_triangle = old_b / nt
            old_cols = f"{old_b:11.2f} {old_a:9.2f}"
            speedup = f"{old_b / new_b:8.0f}"
            old_peak = f"{peak_memory(ElementTriArgyris(), mesh, intorder)[0] / 2**20:13.0f}"
        else:
            old_cols = f"{'-':>11} {'-':>9}"
            speedup = f"{'-':>8}"
            old_peak = f"{'-':>13}"
        peak, stored = peak_memory(ElementTriArgyrisAffine(), mesh, intorder)
        asm = f"{new_a:8.2f}" if assemble else f"{'-':>8}"
        print(f"{nt:9d} {intorder:8d} | {old_cols} | {new_b:9.3f} {asm} | {speedup} | "
              f"{old_peak} {peak / 2**20:11.0f} {stored / 2**20:9.0f}", flush=True)
    print("\nspeed-up: Basis construction, skfem / new.  'new peak MB': tracemalloc peak of one "
          "new Basis construction;\n'stored MB': value+grad+hess arrays that CellBasis keeps "
          "(21 x 7 x Nel x Nqp floats, the same for both elements).")


if __name__ == "__main__":
    main(large='--large' in sys.argv)
