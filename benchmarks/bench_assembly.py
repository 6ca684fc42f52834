"""Benchmark the membrane residual + tangent: the model's skfem forms vs :mod:`femshell.fem.assembly`.

For Morley + vector P2 (the default model) on disk meshes of about ``--triangles`` triangles the
script times, as the median of ``--repeat`` runs (the skfem path once above
``--skfem-repeat-max`` triangles, and not at all above ``--skfem-max``):

- ``skfem``: ``model.residual(x)`` + ``model.tangent(x)`` (scikit-fem form assembly);
- ``fast``: ``MembraneAssembler.residual_and_tangent(x)``, and residual / tangent alone;
- ``setup``: building the assembler (once per mesh) and the model itself, for scale;
- the reduction ``Zᵀ K Z`` to the free unknowns of the clamped edge: ``Constraints.reduce_matrix``
  (scipy's sparse products) vs ``MembraneAssembler.reduce_matrix`` (a gather; its plan once);

and checks that both paths agree (relative max difference of residual and tangent).  Two floors
put the fast time in perspective:

- flop floor: the kernel's flops per element (counted by hand below, for the P1 fast path)
  times the number of elements, divided by the GFLOP/s of a large numpy matmul on this machine;
- memory floor: the bytes every call must stream (the tangent's ``data`` written, its template
  read, the element matrices, slots and residual), divided by the bandwidth of a large copy.

Prints a table and writes ``benchmarks/results/assembly.json``.

    python benchmarks/bench_assembly.py                           # 20k, 80k, 320k triangles
    python benchmarks/bench_assembly.py --triangles 5000 20000 --repeat 5

"""

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import scipy
import skfem

from femshell.fem.assembly import MembraneAssembler
from femshell.fem.model import ShellModel

RESULTS = Path(__file__).resolve().parent / "results" / "assembly.json"


def disk_mesh(triangles, radius=10.0):
    """Disk of ``radius`` with at least ``triangles`` triangles: skfem's circle, refined
    uniformly, then locally towards the pole (as in ``bench_linalg.py``).

    Returns
    -------
    skfem.MeshTri
    """
    nrefs = max(1, int(np.floor(np.log(triangles / 4) / np.log(4))))
    mesh = skfem.MeshTri.init_circle(nrefs)
    while mesh.t.shape[1] < triangles:
        missing = triangles - mesh.t.shape[1]
        rho = np.linalg.norm(mesh.p[:, mesh.t].mean(axis=1), axis=0)
        marked = np.argsort(rho)[: max(1, min(mesh.t.shape[1], missing // 4))]
        mesh = mesh.refined(marked)
    return mesh.scaled(radius)


def kernel_flops(n_s=6, n_j=3, n_q=3):
    """Floating-point operations per element of ``residual_and_tangent`` on the P1 fast path
    (as written in :mod:`femshell.fem.assembly`; a multiply-add counts 2).

    ``n_s`` scalar in-plane functions (6 for P2), ``n_j`` membrane-W functions (3), ``n_q``
    quadrature points (3 at order 2).

    Returns
    -------
    dict
        ``state``, ``residual``, ``tangent`` and ``total`` flop counts per element.
    """
    S, J, Q = n_s, n_j, n_q
    state = (2 * 2 * (2 * Q) * S    # ∇̂U[c, i, q] = Σ_s ∂̂_i φ̂_s(q) U_cs
             + 2 * 3 * Q + 7 * Q    # ∂_x U_x, ∂_y U_y, ∂_y U_x + ∂_x U_y through J⁻¹
             + 2 * Q * J            # ΠW at the points
             + 2 * 2 * J            # g = ∇ΠW
             + 6 * Q + 5            # ε (xx, yy, xy)
             + 7 * Q)               # σ
    residual = (4 * Q               # σ dA, tr σ dA
                + 2 * 2 * 3 * Q     # H[c, i] = Σ_d J⁻¹[i, d] σ[c, d] dA
                + 2 * 2 * S * 2 * Q     # r_u[c, s] = Σ_iq ∂̂_i φ̂_s H[c, i, q]
                + 3 * (Q - 1) + 6   # σ̄ = Σ_q σ dA, σ̄ g
                + J * (3 + 2 * Q))  # r_w = a_j·σ̄g + Σ_q ψ_j tr σ dA
    tangent = (3 * J                # t_j = g·a_j
               + 12 * J             # C S_j (3 comps)
               + 4 * 3 * J + 8      # Y[c, i] = |det J| Σ_d J⁻¹[i, d] (C S_j)[c, d]
               + 2 * S * J * 2 * 2  # K_uw[c, s, j] = Σ_i ∫̂∂̂_i φ̂_s Y[c, i, j]
               + 2 * 3 * Q + 8      # σ̄, α, β
               + 2 * 3 * J + 4 * J  # the rank-4 factors R_r[k]
               + 2 * 4 * J * J)     # K_ww[j, k] = Σ_r L_r[j] R_r[k]
    return dict(state=state, residual=residual, tangent=tangent,
                total=state + residual + tangent)


def streamed_bytes(fast):
    """Bytes one ``residual_and_tangent`` streams at least, as the fast path is written: every
    per-element array read once, every element matrix written and read once, the tangent's
    template read and its data written, the compact block sums, the residual and ``B x_w``."""
    per_element = sum(getattr(fast, name).nbytes for name in
                      ("_udofs", "_wdofs", "_inv_jac", "_dx", "_a", "_m", "_area",
                       "_detabs", "_slot_uw", "_slot_ww", "_g_uw", "_g_wu", "_g_ww"))
    n_entries = fast._slot_uw.size + fast._slot_ww.size
    n_q = fast._dx.shape[0]
    tangent = (2 * 8 * fast.nnz                           # template read, data written
               + 2 * 8 * n_entries                        # element matrices written + read
               + 3 * 8 * (fast._nnz_uw + fast._nnz_ww)    # block sums, + constants
               + 8 * (fast._nnz_uw + fast._nnz_ww))       # scattered into data
    residual = (8 * fast.n_dofs * 3                       # x read, r written (+ concat)
                + 12 * fast.bending_stiffness.nnz         # B x_w
                + 8 * 2 * (fast._udofs.size + fast._wdofs.size)   # gathered / scattered values
                + 8 * 12 * n_q * fast.n_elements)         # ~12 (Q, E) temporaries
    total = per_element + tangent + residual
    return dict(per_element_arrays=int(per_element), tangent=int(tangent),
                residual=int(residual), total=int(total),
                per_element=float(total / fast.n_elements))


def matmul_gflops(n=2000, repeat=5):
    """Achievable GFLOP/s: median of ``repeat`` ``(n, n) @ (n, n)`` products."""
    a, b = np.random.default_rng(0).standard_normal((2, n, n))
    a @ b
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - t)
    return 2.0 * n ** 3 / statistics.median(times) / 1e9


def copy_bandwidth(megabytes=400, repeat=5):
    """Achievable memory bandwidth in GB/s (read + write) of a large ``ndarray.copy``."""
    a = np.ones(megabytes * 2 ** 20 // 8)
    a.copy()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        a.copy()
        times.append(time.perf_counter() - t)
    return 2 * a.nbytes / statistics.median(times) / 1e9


def median_time(f, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def peak_rss_mb():
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_size(triangles, repeat, skfem_repeat, gflops, bandwidth):
    mesh = disk_mesh(triangles)
    E = mesh.t.shape[1]
    t = time.perf_counter()
    model = ShellModel(mesh, tau=188.0, nu=0.3, element="morley", inplane="P2")
    model_s = time.perf_counter() - t
    t = time.perf_counter()
    fast = MembraneAssembler(model)
    setup_s = time.perf_counter() - t
    # modest random state: strains O(1e-2)
    x = 1e-2 * np.random.default_rng(0).standard_normal(model.n_dofs)

    row = dict(triangles=int(E), dofs=int(model.n_dofs), nnz=int(fast.nnz),
               model_build_s=model_s, setup_s=setup_s)
    row["fast_residual_s"] = median_time(lambda: fast.residual(x), repeat)
    row["fast_tangent_s"] = median_time(lambda: fast.tangent(x), repeat)
    row["fast_both_s"] = median_time(lambda: fast.residual_and_tangent(x), repeat)
    row["fast_us_per_element"] = 1e6 * row["fast_both_s"] / E

    flops = kernel_flops(n_q=fast._dx.shape[0])
    row["flops_per_element"] = flops
    row["flop_floor_s"] = flops["total"] * E / (gflops * 1e9)
    row["fast_over_flop_floor"] = row["fast_both_s"] / row["flop_floor_s"]
    traffic = streamed_bytes(fast)
    row["bytes_per_call"] = traffic
    row["memory_floor_s"] = traffic["total"] / (bandwidth * 1e9)
    row["fast_over_memory_floor"] = row["fast_both_s"] / row["memory_floor_s"]

    if skfem_repeat:
        r_ref, K_ref = model.residual(x), model.tangent(x)
        r, K = fast.residual_and_tangent(x)
        row["agreement_residual"] = float(np.abs(r - r_ref).max() / np.abs(r_ref).max())
        row["agreement_tangent"] = float(abs(K - K_ref).max() / abs(K_ref).max())
        del K_ref, K
        row["skfem_repeats"] = skfem_repeat
        row["skfem_residual_s"] = median_time(lambda: model.residual(x), skfem_repeat)
        row["skfem_tangent_s"] = median_time(lambda: model.tangent(x), skfem_repeat)
        row["skfem_both_s"] = row["skfem_residual_s"] + row["skfem_tangent_s"]
        row["speedup"] = row["skfem_both_s"] / row["fast_both_s"]
        row["skfem_over_flop_floor"] = row["skfem_both_s"] / row["flop_floor_s"]
    # the reduction to the free unknowns, Zᵀ K Z (clamped edge), that every Newton step needs
    constraints = model.clamped_edge()
    K = fast.tangent(x)
    t = time.perf_counter()
    fast.reduce_matrix(K, constraints)
    row["fast_reduce_plan_s"] = time.perf_counter() - t
    row["fast_reduce_s"] = median_time(lambda: fast.reduce_matrix(K, constraints), repeat)
    row["scipy_reduce_s"] = median_time(lambda: constraints.reduce_matrix(K), repeat)
    del K
    row["peak_rss_mb"] = peak_rss_mb()
    row["load_average"] = os.getloadavg()[0]
    return row


def print_table(rows):
    head = (f"{'triangles':>9} {'dofs':>9} {'nnz':>10} {'skfem r+K':>10} {'fast r+K':>9} "
            f"{'fast r':>7} {'fast K':>7} {'us/el':>6} {'speedup':>8} {'flop fl.':>9} "
            f"{'x flop':>7} {'mem fl.':>8} {'x mem':>6} {'setup':>6} {'agree K':>8}")
    print(head)
    for r in rows:
        sk = f"{r['skfem_both_s']:10.3f}" if "skfem_both_s" in r else f"{'skipped':>10}"
        spd = f"{r['speedup']:8.1f}" if "speedup" in r else f"{'-':>8}"
        agr = f"{r['agreement_tangent']:8.1e}" if "agreement_tangent" in r else f"{'-':>8}"
        print(f"{r['triangles']:9d} {r['dofs']:9d} {r['nnz']:10d} {sk} {r['fast_both_s']:9.3f} "
              f"{r['fast_residual_s']:7.3f} {r['fast_tangent_s']:7.3f} "
              f"{r['fast_us_per_element']:6.2f} {spd} {r['flop_floor_s']:9.4f} "
              f"{r['fast_over_flop_floor']:7.1f} {r['memory_floor_s']:8.4f} "
              f"{r['fast_over_memory_floor']:6.1f} {r['setup_s']:6.2f} {agr}")
    print("times in s (medians); flop/mem fl.: floors; x flop / x mem: fast time over floor")
    print(f"\n{'triangles':>9} {'Z^T K Z scipy':>14} {'fast':>7} {'fast plan':>10}")
    for r in rows:
        print(f"{r['triangles']:9d} {r['scipy_reduce_s']:14.3f} {r['fast_reduce_s']:7.3f} "
              f"{r['fast_reduce_plan_s']:10.3f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--triangles", type=int, nargs="+", default=[20000, 80000, 320000])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--skfem-max", type=int, default=400000,
                        help="skip the skfem path above this many triangles")
    parser.add_argument("--skfem-repeat-max", type=int, default=400000,
                        help="time the skfem path once above this many triangles")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    gflops, bandwidth = matmul_gflops(), copy_bandwidth()
    print(f"numpy matmul: {gflops:.1f} GFLOP/s; copy bandwidth: {bandwidth:.1f} GB/s")
    rows = []
    for n in args.triangles:
        skfem_repeat = (0 if n > args.skfem_max
                        else 1 if n > args.skfem_repeat_max else args.repeat)
        rows.append(run_size(n, args.repeat, skfem_repeat, gflops, bandwidth))
        print(json.dumps({k: v for k, v in rows[-1].items() if not isinstance(v, dict)}),
              flush=True)
    print_table(rows)
    machine = dict(processor=platform.processor(), cpu_count=os.cpu_count(),
                   python=platform.python_version(), numpy=np.__version__,
                   scipy=scipy.__version__, skfem=getattr(skfem, "__version__", None),
                   matmul_gflops=gflops, copy_bandwidth_gbs=bandwidth,
                   load_average=os.getloadavg())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(dict(machine=machine, element="morley", inplane="P2",
                                        repeat=args.repeat, runs=rows), indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
