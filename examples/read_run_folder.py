r"""Read a run folder and plot the wave number m(rho) at its deepest saved depth.

``femshell run scene.toml --out DIR`` (or :func:`femshell.run_scene`) leaves in ``DIR``:

- ``summary.json``: parameters, mesh, timings, status (:func:`femshell.io.rundir.read_summary`);
- ``steps.csv``: one row per converged step -- ``stage``, ``delta``, ``force``, ``energy``,
  Newton's iterations, and with ``[wrinkling] follow`` the stability and the branch
  (:func:`femshell.io.figures.read_steps`);
- ``wrinkles.csv``: at each saved depth, the wrinkles counted ring by ring on the minimum
  principal stress, ``rho``, ``m``, ``wrinkled`` (:func:`femshell.io.figures.read_wrinkles`).

This example reads the three files and plots ``m(rho)`` on the wrinkled rings of the deepest
saved depth, beside the far-from-threshold prediction (the paper's eqn radialM,
:func:`femshell.io.figures.plot_wave_number_profiles`).  Two diagnostics of the same state
should agree: the rings' ``m`` (counted on the stress) and ``wave_number`` in ``steps.csv``, the
dominant azimuthal wave number of the deflection ``W`` where the follower left the axisymmetric
branch.

:func:`make_run` writes a tiny scene (``tau = 40`` on a cap of radius 6, point indenter to
``delta = 4.5``, just past its onset; a level -1 mesh) and runs it, which takes about half a
minute.  Run ``python examples/read_run_folder.py [DIR]``: it reads ``DIR`` (default: a fresh
tiny run in a temporary folder), prints a summary and writes ``read_run_folder.png``.
"""

from pathlib import Path

import numpy as np

from femshell import load_scene, run_scene
from femshell.io.figures import read_steps, read_wrinkles
from femshell.io.rundir import read_summary

TINY_SCENE = """\
name = "tiny-wrinkled"
[shell]
tau = 40.0
cap_radius = 6.0
[indenter]
kind = "point"
depths = [4.5]
[mesh]
level = -1
[solver]
initial_step = 0.75
max_step = 1.5
[outputs]
wrinkles = true
[wrinkling]
follow = true        # leave the axisymmetric branch at the first unstable step
locate_onset = false # without bisecting for the onset first
"""


def make_run(folder):
    """Write :data:`TINY_SCENE` to ``folder/scene.toml``, run it into ``folder/run``; return
    the run folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    scene_file = folder / "scene.toml"
    scene_file.write_text(TINY_SCENE, encoding="utf-8")
    run_scene(load_scene(scene_file), folder / "run")
    return folder / "run"


def run(run_dir):
    """The wrinkles of ``run_dir`` at its deepest saved depth.

    Returns ``dict(summary, delta, rows, rho, m, m_deflection)``: ``rows`` the deepest depth's
    ``wrinkles.csv`` columns, ``rho, m`` its wrinkled rings, ``m_deflection`` the last
    ``wave_number`` of ``steps.csv`` (-1 if the run never left the axisymmetric branch).
    """
    run_dir = Path(run_dir)
    summary = read_summary(run_dir)
    steps = read_steps(run_dir / "steps.csv")
    wrinkles = read_wrinkles(run_dir / "wrinkles.csv")     # {delta: {column: array}}

    delta = max(wrinkles)
    rows = wrinkles[delta]
    wrinkled = rows["wrinkled"]
    known = steps.get("wave_number", np.array([]))
    known = known[np.isfinite(known)]
    return dict(summary=summary, delta=delta, rows=rows, rho=rows["rho"][wrinkled],
                m=rows["m"][wrinkled], m_deflection=int(known[-1]) if known.size else -1)


if __name__ == "__main__":
    import sys
    import tempfile

    import matplotlib

    matplotlib.use("Agg")
    from femshell.io.figures import plot_wave_number_profiles, save_figure

    if len(sys.argv) > 1:
        run_dir = Path(sys.argv[1])
    else:
        run_dir = make_run(tempfile.mkdtemp(prefix="femshell-example-"))
    result = run(run_dir)
    summary = result["summary"]
    tau = summary["parameters"]["tau"]
    print(f"{run_dir}: {summary['scene']}, {summary['status']}, tau = {tau:g}, "
          f"{summary['mesh']['triangles']} triangles, {summary['timings']['total_s']:.1f} s")
    print(f"delta = {result['delta']:g}: {result['rho'].size} wrinkled rings, "
          f"m = {np.unique(result['m']).astype(int).tolist()} on the stress; "
          f"m = {result['m_deflection']} on the deflection")
    fig = plot_wave_number_profiles({result["delta"]: result["rows"]}, tau)
    save_figure(fig, "read_run_folder.png")
