r"""Is a slow Newton step a glide of the wrinkle pattern along the mesh?  Repeat it and watch.

A step on the wrinkled branch can hover at the residual's floor for tens of iterations, full steps
accepted, the energy falling a little each time (paper-tau944-d5 past ``δ = 4.62``).  This script
repeats such a step from a run folder: from the saved step ``STEP`` (the secant predictor through
``STEP - 1`` and ``STEP``, as :func:`femshell.solve.path.indent` makes it) to the depth ``DELTA`` by damped
Newton (:func:`femshell.solve.newton.newton`), and at every iterate whose gradient Newton evaluates prints
the amplitude and phase of the azimuthal mode ``m`` of ``W - <W>`` on a few rings (nearest node).
A phase that moves by the same amount on every ring while the amplitudes stay put is a rigid
rotation of the pattern (``Δθ = Δφ / m``): the nearly neutral mode of the polar mesh.

Measured (2026-12-18, paper-tau944-d5, step 47 at ``δ = 4.616`` -> 4.691, before Newton's
neutral-mode stop): the m = 41 phase moved 2.855855 -> 2.860133 in 8 iterations on all four rings
(0.6, 0.9, 1.2, 1.4) to within 1e-5 of each other, 3e-4 to 1e-3 per iteration; the amplitudes fixed
to 3e-4 relative.

Usage::

    python validation/glide_probe.py RUN_DIR STEP DELTA [--m M] [--rings 0.6,0.9,1.2,1.4]
        [--max-iter 25] [--neutral-stop-after 10]

Builds the run's whole model (paper-tau944-d5: 6 GB, about 15 s per iteration on one core).
"""

from __future__ import annotations

import argparse
import csv
import logging
from pathlib import Path

import numpy as np

from femshell.fem.model import EquilibriumProblem
from femshell.solve.newton import NEUTRAL_STOP_AFTER, NewtonFailure, newton
from femshell.solve.path import indenter_dofs
from femshell.run import build_model
from femshell.io.scene import load_scene
from femshell.post.wrinkle_count import nearest_node_sampler, sample_rings

N_THETA = 4096


def mode_on_rings(points, w, radii, m):
    """Amplitude and phase of ``cos(m θ - φ)`` in ``w - <w>_ring`` on each ring, shape (2, rings)."""
    rows = sample_rings(nearest_node_sampler(points, w), radii, N_THETA)
    c = np.fft.rfft(rows - rows.mean(axis=1, keepdims=True), axis=1)[:, m] * 2.0 / N_THETA
    return np.abs(c), np.angle(c)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("step", type=int, help="saved step to start from (steps.csv 'step')")
    ap.add_argument("delta", type=float, help="depth of the repeated step")
    ap.add_argument("--m", type=int, default=None, help="mode (default: the strongest)")
    ap.add_argument("--rings", default="0.6,0.9,1.2,1.4")
    ap.add_argument("--max-iter", type=int, default=25)
    ap.add_argument("--neutral-stop-after", type=int, default=NEUTRAL_STOP_AFTER)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG, format="%(message)s")
    for name in ("femshell.solve.linalg", "femshell.fem.assembly", "femshell.fem.mesh"):
        logging.getLogger(name).setLevel(logging.INFO)

    scene = load_scene(args.run / "scene.toml")
    mesh, model, constraints, _ = build_model(scene)
    with open(args.run / "steps.csv", newline="", encoding="utf-8") as f:
        rows = {int(r["step"]): r for r in csv.DictReader(f)}

    def state(step):
        with np.load(args.run / "states" / f"step_{step:05d}.npz") as data:
            return data["state"]

    indent = sorted(k for k, r in rows.items() if r["stage"] == "indent")
    if args.step not in indent[1:]:
        raise SystemExit(f"step {args.step} is not an indentation step after another in "
                         f"{args.run}/steps.csv (those are {indent[1:2]}..{indent[-1:]})")
    p_last = max(k for k, r in rows.items() if r["stage"] == "pressurize")
    x_p, x0, x1 = state(p_last), state(args.step - 1), state(args.step)
    d0, d1 = float(rows[args.step - 1]["delta"]), float(rows[args.step]["delta"])
    dofs, s = indenter_dofs(model, scene.indenter.kind, scene.indenter.radius or None)
    cons = constraints.with_prescribed(dofs, x_p[dofs]).with_values(
        dofs, x_p[dofs] - args.delta * s[dofs])
    guess = x1 + (x1 - x0) * (args.delta - d1) / (d1 - d0)

    radii = np.array([float(r) for r in args.rings.split(",")])
    m = args.m
    if m is None:
        rows0 = sample_rings(nearest_node_sampler(mesh.p, model.nodal_deflection(x1)), radii,
                             N_THETA)
        spectrum = np.abs(np.fft.rfft(rows0 - rows0.mean(axis=1, keepdims=True), axis=1))
        m = int(1 + np.argmax(spectrum[:, 1:].sum(axis=0)))
    print(f"mode m = {m} on rings {radii.tolist()}; columns: amplitude/phase per ring")

    class Watched(EquilibriumProblem):
        count = 0

        def gradient(self, y):
            Watched.count += 1
            amp, phase = mode_on_rings(mesh.p, model.nodal_deflection(self.state(y)), radii, m)
            print(f"iterate {Watched.count:3d}  " + "  ".join(
                f"{a:.4e}/{ph:+.6f}" for a, ph in zip(amp, phase)), flush=True)
            return super().gradient(y)

    try:
        result = newton(Watched(model, cons), cons.restrict(guess), rtol=scene.solver.tol,
                        max_iter=args.max_iter, neutral_stop_after=args.neutral_stop_after)
        print(f"converged: {result.iterations} iterations, residual {result.residual:.2e}")
    except NewtonFailure as err:
        print(f"not converged: {err}")


if __name__ == "__main__":
    main()
