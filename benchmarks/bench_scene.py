"""Whole scenes: ``femshell run`` wall time, stage by stage, with the factorizations it cost.

Runs a scene (default: the packaged default scene, tau = 188 indented to delta = 5 past the
wrinkling onset) ``--repeat`` times in fresh subprocesses (so MKL's thread count and the caches
start clean), interleaving the variants -- MKL thread counts (``--threads 1 2``) and scene
overrides (``--set solver.initial_step=0.5``) -- so that every variant sees the same machine
state.  Prints the medians per variant (total, pressurize, onset bisection, indentation, Newton
iterations, factorizations, seconds per factorization) and writes JSON to
``benchmarks/results/scene_<name>.json``.

    python benchmarks/bench_scene.py [SCENE] [--repeat 3] [--threads 2] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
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
    timings = summary["timings"]
    return dict(wall_s=wall, total_s=timings["total_s"], pressurize_s=timings["pressurize_s"],
                indent_s=timings["indent_s"], onset_s=onset.get("wall_s"),
                delta_c=onset.get("delta_c"), m_c=onset.get("m_c"), steps=len(rows),
                newton=sum(int(r["newton_iterations"]) for r in rows),
                factorizations=factorizations,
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
    args = ap.parse_args()
    if args.repeat < 1:
        raise SystemExit(f"--repeat {args.repeat}: must be >= 1")
    machine = dict(platform=platform.platform(), processor=platform.processor(),
                   cpus=os.cpu_count(), python=platform.python_version(),
                   load_average_start=os.getloadavg())
    results = {}
    with tempfile.TemporaryDirectory(prefix="femshell-bench-") as tmp:
        variants = []
        for threads in args.threads:
            variants.append((f"{threads} thread(s)", threads, []))
            if args.overrides:
                variants.append((f"{threads} thread(s), " + ", ".join(args.overrides), threads,
                                 args.overrides))
        files = {}
        for k, (name, threads, overrides) in enumerate(variants):
            folder = Path(tmp) / f"v{k}"
            folder.mkdir()
            files[name] = _scene_file(args.scene, overrides, folder)
        print(f"scene {args.scene}; machine {machine}", flush=True)
        for rep in range(args.repeat):                      # interleaved variants
            for k, (name, threads, _) in enumerate(variants):
                r = run_once(files[name], threads, Path(tmp) / f"v{k}")
                results.setdefault(name, []).append(r)
                print(f"  run {rep + 1}/{args.repeat} {name}: {r['total_s']:.1f} s, "
                      f"{r['factorizations']} factorizations, {r['newton']} Newton iterations",
                      flush=True)
    keys = ("total_s", "pressurize_s", "onset_s", "indent_s", "newton", "factorizations",
            "s_per_factorization")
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
    name = Path(args.scene).stem if Path(args.scene).is_file() else args.scene
    write_result(f"scene_{name}", out)


if __name__ == "__main__":
    main()
