"""What one continuation step on the wrinkled branch costs against its length: Newton iterations,
factorizations and wall time of a step ``delta -> delta + h`` for several ``h``, side by side in
one run, from a saved state of a run folder.

The step is the path's own (:func:`femshell.solve.path.indent` with the scene's
:class:`femshell.wrinkling.BranchFollower`: the tangent predictor from the stability check's
factorization, damped Newton, the stability check of the end state; a failed step is halved as in
a run).  The cost unit is the factorization (``femshell.solve.linalg.factorization_count``: Newton's, the
rejected Levenberg-Marquardt shifts', the stability check's); its count does not depend on the
machine's load, though near the pattern's neutral rotation a step's count can move by round-off
(measured: 5 Newton iterations in a run, 8 for the same step here).  Factorizations per unit delta, ``fact / h``, say which step length follows
the branch cheapest.  ``--predictor`` adds the secant and a quadratic predictor (through the step
before, with the tangent) for the same step, Newton alone from each.

    python benchmarks/bench_wrinkled_steps.py RUN_DIR --step 17 --h 0.125,0.25,0.5 \
        [--predictor [--predictor-h 0.25]] [--linear direct,inexact]

``--linear`` runs every step length once per Newton linear mode (``[solver] linear``: a fresh
factorization per iteration, or CG preconditioned by the kept one), side by side in one
process, and counts the CG iterations beside the factorizations.

``RUN_DIR`` is a ``femshell run`` folder on the wrinkled branch (``states/step_*.npz`` kept);
``--step`` one of its indentation steps past the onset (``steps.csv`` column ``step``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from _results import write_result   # (benchmarks/_results.py)


def main():
    from femshell.solve.krylov import krylov_count
    from femshell.solve.linalg import factorization_count, resolve_backend
    from femshell.fem.model import EquilibriumProblem
    from femshell.solve.newton import NewtonFailure, newton
    from femshell.solve.path import PathFailure, indent
    from femshell.run import _newton_options, build_model
    from femshell.io.scene import load_scene
    from femshell.wrinkling import BranchFollower
    from femshell.wrinkling.onset import indenter_constraints

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--step", type=int, required=True, help="steps.csv step to start from")
    ap.add_argument("--h", default="0.125,0.25,0.5", help="step lengths in delta, comma-separated")
    ap.add_argument("--predictor", action="store_true",
                    help="also compare tangent / secant / quadratic predictors (Newton only)")
    ap.add_argument("--predictor-h", default="0.25",
                    help="step lengths of the predictor comparison, comma-separated")
    ap.add_argument("--linear", default="direct",
                    help="Newton linear modes to compare (direct, inexact), comma-separated")
    args = ap.parse_args()
    hs = [float(v) for v in args.h.split(",")]
    modes = args.linear.split(",")

    scene = load_scene(args.run_dir / "scene.toml")
    _, model, constraints, info = build_model(scene)
    rows = {int(r["step"]): r for r in csv.DictReader(open(args.run_dir / "steps.csv"))}

    def state(i):
        return np.load(args.run_dir / "states" / f"step_{i:05d}.npz")["state"]

    row = rows[args.step]
    if row["stage"] != "indent" or row.get("branch") == "axisymmetric":
        raise SystemExit(f"step {args.step} (delta = {row['delta']}) is not on the wrinkled "
                         "branch: pick a step past the onset")
    x_p, x_a, d_a = state(0), state(args.step), float(row["delta"])
    kind, radius = scene.indenter.kind, scene.indenter.radius or None
    admissible = indenter_constraints(model, constraints, x_p, kind, radius)   # delta -> cons
    base_options = _newton_options(scene)

    def with_linear(mode):
        """The scene's Newton options with the linear mode ``mode`` (its defaults otherwise)."""
        from femshell.options import NewtonOptions

        defaults = NewtonOptions()
        extra = {} if mode == "direct" else dict(
            forcing_max=defaults.forcing_max, krylov_max_iter=defaults.krylov_max_iter)
        return {**base_options, **extra, "linear": mode}

    options = base_options

    def follower():                       # a fresh follower, its check made at the start state
        f = BranchFollower(model, constraints, x_p, kind=kind, punch_radius=radius,
                           axisymmetric=False, newton_options=options,
                           tol=scene.wrinkling.onset_tol)
        f._check(admissible(d_a), x_a)
        return f

    machine = dict(platform=platform.platform(), cpus=os.cpu_count(),
                   threads=os.environ.get("OMP_NUM_THREADS", "default"),
                   solver=resolve_backend("auto"), load=os.getloadavg()[0])
    print(f"{info['triangles']} triangles, {model.n_dofs} dofs; from step {args.step} at delta "
          f"= {d_a:g}; {machine}")
    steps = []
    for mode, h in [(mode, h) for mode in modes for h in hs]:
        options = with_linear(mode)
        records = []
        f0, k0, t0 = factorization_count(), krylov_count(), time.perf_counter()
        try:
            indent(model, constraints, x_p, [d_a + h], kind=kind, punch_radius=radius,
                   initial_step=h, min_step=min(scene.solver.min_step, h), max_step=h,
                   start=dict(delta=d_a, state=x_a, step=h), follower=follower(),
                   on_step=lambda r, x: records.append(r), **options)
            status = "converged"
        except (PathFailure, NewtonFailure) as err:   # a failed step is a result here
            status = f"failed: {err}"[:200]
        fact, wall = factorization_count() - f0, time.perf_counter() - t0
        krylov = krylov_count() - k0
        end = dict(energy=float(records[-1]["energy"]),
                   negative_eigenvalues=int(records[-1].get("negative_eigenvalues", -1))
                   ) if records else dict(energy=None, negative_eigenvalues=None)
        steps.append(dict(linear=mode, h=h, status=status, substeps=len(records),
                          newton=[int(r["newton_iterations"]) for r in records],
                          factorizations=fact, factorizations_per_delta=fact / h, krylov=krylov,
                          wall_s=wall, **end))
        print(f"{mode}, h = {h:g}: {status}; {len(records)} step(s), Newton "
              f"{steps[-1]['newton']}, {fact} factorizations ({fact / h:.1f} per unit delta), "
              f"{krylov} CG iterations, {wall:.1f} s", flush=True)
    options = base_options

    predictors = []
    if args.predictor:
        previous = max(i for i in rows if i < args.step)
        x_b, d_b = state(previous), float(rows[previous]["delta"])
        for h in [float(v) for v in args.predictor_h.split(",")]:
            cons = admissible(d_a + h)
            x_t = follower().predict(d_a + h, d_a, x_a, cons)
            tangent = (x_t - x_a) / h
            hb = d_a - d_b
            curvature = (x_b - x_a + hb * tangent) / hb ** 2   # through x_b, slope the tangent
            guesses = dict(tangent=x_t, secant=x_a + (x_a - x_b) * h / hb,
                           quadratic=x_a + h * tangent + h * h * curvature)
            for name, guess in guesses.items():
                problem = EquilibriumProblem(model, cons)
                y0 = cons.restrict(guess)
                r0 = float(np.linalg.norm(problem.gradient(y0)) / problem.residual_scale)
                f0, t0 = factorization_count(), time.perf_counter()
                try:
                    result = newton(problem, y0, **options)
                    out = dict(status="converged", newton=int(result.iterations),
                               energy=float(result.energy))
                except NewtonFailure as err:
                    out = dict(status=f"failed: {err}"[:200])
                predictors.append(dict(h=h, predictor=name, initial_residual=r0,
                                       factorizations=factorization_count() - f0,
                                       wall_s=time.perf_counter() - t0, **out))
                print(f"h = {h:g}, {name}: initial residual {r0:.3e}, {out}, "
                      f"{predictors[-1]['factorizations']} factorizations", flush=True)

    print("\n| linear | h | status | Newton | factorizations | per unit delta | CG | wall s | "
          "energy |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in steps:
        print(f"| {r['linear']} | {r['h']:g} | {r['status'][:40]} | {r['newton']} | "
              f"{r['factorizations']} | {r['factorizations_per_delta']:.1f} | {r['krylov']} | "
              f"{r['wall_s']:.1f} | {r['energy']} |")
    write_result(f"wrinkled_steps_{info['triangles']}",
                 dict(machine=machine, run_dir=str(args.run_dir), scene=scene.name,
                      triangles=int(info["triangles"]), dofs=int(model.n_dofs), step=args.step,
                      delta=d_a, steps=steps, predictors=predictors,
                      written=time.strftime("%Y-%m-%dT%H:%M:%S")))


if __name__ == "__main__":
    main()
