"""Plain Newton's chord steps on the axisymmetric branch: factorizations saved, answers kept.

The follower solves every step before the onset, and every onset-bisection point, by plain
Newton (:func:`femshell.wrinkling.onset.axisymmetric_newton`).  With chord steps an iteration
first reuses the newest factorization at hand (the last iteration's, or the last stability
check's) and refactorizes only where that step does not shrink the residual to
``FollowOptions.chord_contraction`` of itself.  This runs one small cap through its onset and
past it twice in one process -- chord steps off (``chord_contraction`` so small that no chord
step is ever taken) and on (the default) -- and prints per variant the factorizations, the
symbolic analyses beyond the first (a factor left alive costs one), the Newton iterations, the
wall time, the onset and the forces at the saved depths, and their largest difference.

    python benchmarks/bench_chord.py [--level -1] [--tau 60] [--kind flat]

Writes ``benchmarks/results/chord_<triangles>.json``.
"""

from __future__ import annotations

import argparse
import os
import time


from _results import cpu_name, write_result   # (benchmarks/_results.py)

#: chord_contraction that no chord step meets: plain Newton refactorizes at every iteration
NEVER = 1e-300


def follow(model, constraints, x_p, kind, punch, depths, contraction):
    """The cap followed through ``depths`` with ``chord_contraction = contraction``: the
    onset, the step records and the cost."""
    from femshell.options import FollowOptions, StepControl
    from femshell.solve.linalg import factorization_count, shared_solver
    from femshell.solve.path import indent
    from femshell.wrinkling import BranchFollower

    located, steps = [], []
    follower = BranchFollower(model, constraints, x_p, kind=kind, punch_radius=punch,
                              on_onset=located.append,
                              options=FollowOptions(onset_tol=1e-2,
                                                    chord_contraction=contraction))
    solver = shared_solver(n=constraints.n_free)
    f0, a0, t0 = factorization_count(), solver.analyses, time.perf_counter()
    indent(model, constraints, x_p, list(depths), kind=kind, punch_radius=punch,
           control=StepControl(initial_step=0.5, max_step=1.0), follower=follower,
           on_step=lambda rec, x: steps.append(dict(rec)), max_iter=40)
    return dict(factorizations=factorization_count() - f0, wall_s=time.perf_counter() - t0,
                analyses=shared_solver(n=constraints.n_free).analyses - a0,
                newton=int(sum(r["newton_iterations"] for r in steps)),
                steps=len(steps), delta_c=located[0].delta_c if located else None,
                m_c=located[0].m_c if located else None,
                bracket=list(located[0].bracket) if located else None,
                forces={float(r["delta"]): float(r["force"]) for r in steps if r.get("saved")})


def main():
    from femshell.fem.mesh import polar_mesh, recipe_for
    from femshell.fem.model import ShellModel
    from femshell.solve.path import pressurize

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=-1)
    ap.add_argument("--tau", type=float, default=60.0)
    ap.add_argument("--kind", choices=("point", "flat"), default="flat")
    args = ap.parse_args()
    punch = 0.3 if args.kind == "flat" else None
    depths = (1.0, 2.0, 3.0, 3.6)
    recipe = recipe_for(5.0, 24, delta_max=depths[-1], tau=args.tau, punch_radius=punch,
                        elements_per_wavelength=6.0, level=args.level, onset_band=True)
    model = ShellModel(polar_mesh(recipe), args.tau, 0.3)
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, pressure_steps=2).state
    triangles = int(model.mesh.t.shape[1])
    print(f"tau = {args.tau:g}, radius 5, {args.kind} indenter, level {args.level}: {triangles} "
          f"triangles, {model.n_dofs} dofs; {cpu_name()}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    rows = {}
    for name, contraction in (("refactorize every iteration", NEVER),
                              ("chord steps (default)", None)):
        from femshell.options import FOLLOW_DEFAULTS

        value = FOLLOW_DEFAULTS.chord_contraction if contraction is None else contraction
        rows[name] = follow(model, constraints, x_p, args.kind, punch, depths, value)
        print(name, {k: v for k, v in rows[name].items() if k != "forces"}, flush=True)
    (a, b) = rows.values()
    common = sorted(set(a["forces"]) & set(b["forces"]))
    diff = max((abs(a["forces"][d] - b["forces"][d]) / abs(a["forces"][d]) for d in common),
               default=float("nan"))
    print(f"largest relative force difference at the saved depths: {diff:.1e}")
    write_result(f"chord_{triangles}",
                 dict(tau=args.tau, kind=args.kind, level=args.level, triangles=triangles,
                      dofs=int(model.n_dofs), load=os.getloadavg()[0], rows=rows,
                      force_difference=diff))


if __name__ == "__main__":
    main()
