"""Whole scenes: ``femshell run`` wall time, stage by stage, with the factorizations it cost.

Runs a scene (default: the packaged default scene, tau = 188 indented to delta = 5 past the
wrinkling onset) ``--repeat`` times in fresh subprocesses (so MKL's thread count and the caches
start clean), interleaving the variants -- MKL thread counts (``--threads 1 2``) and scene
overrides (``--set solver.initial_step=0.5``) -- so that every variant sees the same machine
state.  Prints the medians per variant (total, pressurize, onset bisection, indentation, Newton
iterations, factorizations, Krylov iterations, seconds per factorization) and writes JSON to
``benchmarks/results/scene_<name>.json``.  With overrides, the first repeat's runs are also
compared side by side: the onset (``delta_c``, ``m_c``), the forces at the saved depths, the
wrinkle counts ring by ring at the deepest depth.

    python benchmarks/bench_scene.py [SCENE] [--repeat 3] [--threads 2] [--set KEY=VALUE ...]
    python benchmarks/bench_scene.py --repeat 1 --threads 1 --set 'solver.linear="inexact"'
    python benchmarks/bench_scene.py --repeat 1 --threads 1 --parallel \
        --variant 'solver.linear="inexact"' \
        --variant 'solver.linear="inexact" solver.factor_precision="single"'

``--variant`` (repeatable) adds one variant per group of space-separated overrides;
``--parallel`` runs a repeat's variants at the same time (a shared machine: the same load for
each, at the price of sharing the cores between them).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import write_result   # (benchmarks/_results.py)

try:
    import tomllib
except ModuleNotFoundError:          # Python 3.10
    import tomli as tomllib


def _scene_file(scene, overrides, folder):
    """A resolved TOML file of ``scene`` (file or packaged name) with ``overrides``
    (``section.key=value``, TOML values), validated as ``femshell run`` would."""
    from femshell.io.scene import (SceneError, load_scene, packaged_scenes, parse_scene,
                                scene_to_dict, scene_to_toml)

    path = Path(scene)
    if not path.is_file():
        if scene not in packaged_scenes():
            raise SystemExit(f"scene {scene!r}: no such file or packaged scene "
                             f"({', '.join(packaged_scenes())})")
        path = packaged_scenes()[scene]
    data = scene_to_dict(load_scene(path))
    for item in overrides:
        key, _, value = item.partition("=")
        section, _, name = key.partition(".")
        if not (section and name and value):
            raise SystemExit(f"--set {item!r}: expected SECTION.KEY=VALUE, e.g. "
                             "solver.initial_step=0.5")
        data.setdefault(section, {})[name] = tomllib.loads(f"v = {value}")["v"]
    try:
        resolved = parse_scene(data, source=str(path))
    except SceneError as err:
        raise SystemExit(f"--set {' '.join(overrides)}: {err}") from None
    out = Path(folder) / "scene.toml"
    out.write_text(scene_to_toml(resolved), encoding="utf-8")
    return out


def run_once(scene_file, threads, folder):
    """One ``femshell run`` in a subprocess; the stage timings and counts from its run folder."""
    env = dict(os.environ, MKL_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    out = Path(folder) / "run"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "femshell.cli", "run", str(scene_file),
                           "--out", str(out), "--overwrite"], env=env, capture_output=True,
                          text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"femshell run failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    summary = json.loads((out / "summary.json").read_text())
    with (out / "steps.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    onset = summary.get("onset") or {}
    factorizations = sum(int(r.get("factorizations") or 0) for r in rows)
    forces = {float(r["delta"]): float(r["force"]) for r in rows
              if r.get("stage") == "indent" and str(r.get("saved")) in ("True", "1", "true")}
    wrinkles = {}
    if (out / "wrinkles.csv").is_file():
        with (out / "wrinkles.csv").open(newline="") as f:
            for r in csv.DictReader(f):
                wrinkles.setdefault(float(r["delta"]), []).append(
                    (float(r["rho"]), int(float(r["m"])), int(float(r["wrinkled"]))))
    timings = summary["timings"]
    return dict(wall_s=wall, total_s=timings["total_s"], pressurize_s=timings["pressurize_s"],
                indent_s=timings["indent_s"], onset_s=onset.get("wall_s"),
                delta_c=onset.get("delta_c"), m_c=onset.get("m_c"), steps=len(rows),
                newton=sum(int(r["newton_iterations"]) for r in rows),
                factorizations=factorizations,
                krylov=sum(int(r.get("krylov") or 0) for r in rows), forces=forces,
                wrinkles={str(d): w for d, w in wrinkles.items()},
                s_per_factorization=timings["total_s"] / max(factorizations, 1),
                dofs=summary["mesh"]["dofs"], triangles=summary["mesh"]["triangles"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="default",
                    help="scene file or packaged scene name (default: the default scene)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, nargs="+", default=[2],
                    help="MKL thread counts to compare (default 2)")
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE", help="scene override for a second variant, e.g. "
                    "solver.initial_step=0.5 (repeatable; all overrides form one variant)")
    ap.add_argument("--variant", dest="variants", action="append", default=[],
                    metavar="'KEY=VALUE ...'", help="one more variant: space-separated "
                    "overrides (repeatable)")
    ap.add_argument("--parallel", action="store_true",
                    help="run a repeat's variants at the same time")
    args = ap.parse_args()
    if args.repeat < 1:
        raise SystemExit(f"--repeat {args.repeat}: must be >= 1")
    machine = dict(platform=platform.platform(), processor=platform.processor(),
                   cpus=os.cpu_count(), python=platform.python_version(),
                   load_average_start=os.getloadavg())
    results = {}
    with tempfile.TemporaryDirectory(prefix="femshell-bench-") as tmp:
        variants = []
        groups = ([args.overrides] if args.overrides else []) + [v.split() for v in args.variants]
        for threads in args.threads:
            variants.append((f"{threads} thread(s)", threads, []))
            for group in groups:
                variants.append((f"{threads} thread(s), " + ", ".join(group), threads, group))
        files = {}
        for k, (name, threads, overrides) in enumerate(variants):
            folder = Path(tmp) / f"v{k}"
            folder.mkdir()
            files[name] = _scene_file(args.scene, overrides, folder)
        print(f"scene {args.scene}; machine {machine}", flush=True)
        for rep in range(args.repeat):                      # interleaved variants
            with concurrent.futures.ThreadPoolExecutor(len(variants) if args.parallel else 1) \
                    as pool:
                runs = [pool.submit(run_once, files[name], threads, Path(tmp) / f"v{k}")
                        for k, (name, threads, _) in enumerate(variants)]
                for (name, _, _), run in zip(variants, runs):
                    r = run.result()
                    results.setdefault(name, []).append(r)
                    print(f"  run {rep + 1}/{args.repeat} {name}: {r['total_s']:.1f} s, "
                          f"{r['factorizations']} factorizations, {r['newton']} Newton "
                          f"iterations, {r['krylov']} Krylov iterations", flush=True)
    keys = ("total_s", "pressurize_s", "onset_s", "indent_s", "newton", "factorizations",
            "krylov", "s_per_factorization")
    print(f"\n{'variant':<40}" + "".join(f"{k:>20}" for k in keys))
    out = dict(machine=dict(machine, load_average_end=os.getloadavg()), scene=args.scene,
               repeat=args.repeat, variants={})
    for name, runs in results.items():
        med = {k: (statistics.median(v) if (v := [r[k] for r in runs if r[k] is not None])
                   else None) for k in keys}
        print(f"{name:<40}" + "".join(f"{'-' if med[k] is None else format(med[k], '.3f'):>20}"
                                      for k in keys))
        out["variants"][name] = dict(median=med, runs=runs)
    first = next(iter(results.values()))[0]
    print(f"{first['triangles']} triangles, {first['dofs']} dofs; onset delta_c = "
          f"{first['delta_c']}, m_c = {first['m_c']}")
    if groups:
        out["comparison"] = side_by_side(results, len(groups) + 1)
    name = Path(args.scene).stem if Path(args.scene).is_file() else args.scene
    write_result(f"scene_{name}", out)


def side_by_side(results, per_thread_count):
    """The first run of the baseline against the first of each override variant, per thread
    count (``per_thread_count`` variants each, the baseline first): ``delta_c`` and ``m_c`` of
    both, the largest relative force difference over the saved depths, and whether the wrinkle
    counts agree ring by ring at the deepest depth."""
    names = list(results)
    pairs = [(names[i], names[i + j]) for i in range(0, len(names), per_thread_count)
             for j in range(1, per_thread_count)]
    comparison = {}
    for base, other in pairs:
        a, b = results[base][0], results[other][0]
        shared = sorted(set(a["forces"]) & set(b["forces"]))
        force = max((abs(a["forces"][d] - b["forces"][d]) / max(abs(a["forces"][d]), 1e-300)
                     for d in shared), default=None)
        deepest = max(a["wrinkles"], key=float, default=None)
        rings_a, rings_b = a["wrinkles"].get(deepest), b["wrinkles"].get(deepest)
        same = rings_a is not None and rings_b is not None and len(rings_a) == len(rings_b) \
            and all(ra[1:] == rb[1:] for ra, rb in zip(rings_a, rings_b))
        wrinkled = [sorted({m for _, m, w in rings if w})
                    for rings in (rings_a or [], rings_b or [])]
        comparison[other] = dict(
            delta_c=(a["delta_c"], b["delta_c"]), m_c=(a["m_c"], b["m_c"]),
            delta_c_difference=None if a["delta_c"] is None or b["delta_c"] is None
            else abs(a["delta_c"] - b["delta_c"]),
            max_relative_force_difference=force, force_depths=shared,
            wrinkles_depth=deepest, same_wrinkle_counts=same,
            wrinkled_m=wrinkled, rings=len(rings_a or []))
        print(f"\n{base} vs {other}:")
        for key, value in comparison[other].items():
            print(f"  {key}: {value}")
    return comparison


if __name__ == "__main__":
    main()
