"""A wrinkled minimum reached from noise, against the continued one, at a run's final depth.

Question (FT report): is the single wave number of the default run at delta = 5 continuation
hysteresis -- the onset mode carried along because a change of m needs defects -- or what the
energy landscape of this discretization prefers at that depth?  From a finished follow run:

1. the axisymmetric branch by plain Newton from the run's saved axisymmetric states (its first
   saved depths) up to ``--from-depth`` (plain Newton fails further on on the default cap: the
   residual grows past delta ~ 3.5-4 with steps of 0.1);
2. a jump to the run's final depth: the secant predictor, plus white noise on the free vertex
   deflections (``femshell.wrinkling.imperfection(kind="random")``, amplitude ``--amplitude``
   times delta), solved by damped Newton;
3. the inertia of the result, its energy against the run's own final state, and both wrinkle
   counts ring by ring (``femshell.post.fields.wrinkles_of_state``, the run's fiber).

Run::

    python validation/random_pattern.py RUN_DIR [--seed 0] [--amplitude 1e-2] [--from-depth 3.5]

Measured with this script's prototype (the same calls; its axisymmetric path went 2.5, 3.0, 3.1, ...,
3.5 from the run's delta = 1 and 2 states) on the default run at delta = 5, seed 0, amplitude 1e-2:
227 damped-Newton iterations (1365 s, loaded), a minimum with m = 19 on every wrinkled ring (38 on
the outermost), energy 1.04e-4 above the continued state's (m = 20, 40 on the outermost ring).
"""

import argparse
import csv
import logging
import pathlib
import sys
import time

import numpy as np

from femshell.fem.model import EquilibriumProblem
from femshell.solve.newton import newton
from femshell.solve.path import indenter_dofs
from femshell.post.fields import wrinkles_of_state
from femshell.run import build_model
from femshell.io.scene import load_scene
from femshell.wrinkling import axisymmetric_newton, imperfection, wave_number
from femshell.wrinkling.onset import equilibrium_stability


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=pathlib.Path)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--amplitude", type=float, default=1e-2)
    parser.add_argument("--from-depth", type=float, default=3.5)
    parser.add_argument("--step", type=float, default=0.1)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    scene = load_scene(args.run / "scene.toml")
    _, model, constraints, _ = build_model(scene)
    rows = list(csv.DictReader((args.run / "steps.csv").open()))

    def state(row):
        with np.load(args.run / "states" / f"step_{int(row['step']):05d}.npz") as data:
            return data["state"]

    pressurized = [r for r in rows if r["stage"] == "pressurize"][-1]
    indent = [r for r in rows if r["stage"] == "indent"]
    axisymmetric = [r for r in indent if r.get("branch") == "axisymmetric"]
    if len(axisymmetric) < 2:
        parser.error("the run needs two saved axisymmetric indentation steps")
    final = indent[-1]
    delta = float(final["delta"])
    x_p = state(pressurized)
    dofs, s = indenter_dofs(model, scene.indenter.kind, scene.indenter.radius or None)
    prescribed = constraints.with_prescribed(dofs, x_p[dofs])

    def at(d):
        return prescribed.with_values(dofs, x_p[dofs] - d * s[dofs])

    t0 = time.perf_counter()
    path = [(float(r["delta"]), state(r)) for r in axisymmetric[-2:]]
    for d in np.arange(path[-1][0] + args.step, args.from_depth + 1e-9, args.step):
        (da, xa), (db, xb) = path[-2:]
        x, its, res = axisymmetric_newton(model, at(d), xb + (xb - xa) * (d - db) / (db - da))
        path.append((float(d), x))
        print(f"axisymmetric branch: delta {d:.3f}, plain Newton {its}, residual {res:.1e}",
              flush=True)
    cons = at(delta)
    (da, xa), (db, xb) = path[-2:]
    guess = cons.expand(cons.restrict(xb + (xb - xa) * (delta - db) / (db - da)))
    dx, _ = imperfection(model, cons, guess, "random", args.amplitude * delta, seed=args.seed)
    problem = EquilibriumProblem(model, cons)
    result = newton(problem, cons.restrict(guess + dx), rtol=scene.solver.tol, max_iter=400)
    x = cons.expand(result.state)
    rec, _, _ = equilibrium_stability(model, cons, x, 4, None, eigen=False)
    x_run = state(final)
    e_run = problem.energy(cons.restrict(x_run))
    print(f"from noise (seed {args.seed}, amplitude {args.amplitude} delta) at delta {delta:g}: "
          f"damped Newton {result.iterations}, residual {result.residual:.2e}, energy "
          f"{result.energy:.12g} (the run's: {e_run:.12g}, difference "
          f"{result.energy - e_run:+.3e}), negative eigenvalues {rec['negative_eigenvalues']}, "
          f"dominant m {wave_number(model, x)}; {time.perf_counter() - t0:.0f} s")
    fiber, sampling = scene.outputs.fiber, scene.outputs.sampling
    a = wrinkles_of_state(model, x, delta, fiber=fiber, sampling=sampling)
    b = wrinkles_of_state(model, x_run, delta, fiber=fiber, sampling=sampling)
    print(f"rho    m (from noise)   m (the run), {fiber} fiber")
    for k in np.nonzero(a.wrinkled | b.wrinkled)[0]:
        print(f"{a.rho[k]:.3f}  {int(a.m[k]) if a.wrinkled[k] else '-':>6}  "
              f"{int(b.m[k]) if b.wrinkled[k] else '-':>6}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
