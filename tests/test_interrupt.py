"""Interrupting a run (SIGTERM, SIGINT) leaves consistent files, and ``--resume`` reproduces it.

The scene is tiny (tau = 20, cap radius 5, a 592-triangle mesh) but its indentation has 60 steps
(delta to 3 in steps of 0.05, 0.05-0.1 s each), so a signal sent as soon as the first
indentation row is on disk lands mid-path.  Each interrupted run is then resumed and compared
with one clean, uninterrupted run of the same scene.

Why the resumed run reproduces the clean one to round-off: a resumed path restarts from the
converged states saved on disk (``states/*.npz``, the exact float64 vectors) with the step size
and secant predictor of the clean run (``next_step`` and the two previous states, also exact:
``steps.csv`` holds ``repr`` floats), so every later step solves the same Newton problem from
the same guess.  Only the sparse factorization's floating-point order may differ (PARDISO's
analysis is redone on resume); measured differences are ~1e-15 relative.  1e-8 is the stated
tolerance: far above round-off, far below any change of path (a different step sequence or a
not-converged step, tol = 1e-9, would show at 1e-9..1e-3).

Two tests interrupt deterministically, in-process, where a signal is rare but possible: between
a saved step's row and its outputs (VTK step, wrinkle counts), and in the middle of the
pressure ramp.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import meshio
import numpy as np
import pytest

import femshell.run
from femshell.cli import EXIT_INTERRUPTED, main
from femshell.io.export import read_pvd
from femshell.io.rundir import RunDir

SCENE = """\
name = "tiny-interrupt"
[shell]
tau = 20.0
cap_radius = 5.0
[indenter]
kind = "point"
depths = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
[mesh]
m_max = 20
level = -2
[solver]
initial_step = 0.05
max_step = 0.05
[outputs]
vtk = true
wrinkles = true
"""

RTOL = 1e-8  # see the module docstring


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """The scene file, a shared mesh cache, and one clean run of the scene."""
    root = tmp_path_factory.mktemp("interrupt")
    scene = root / "scene.toml"
    scene.write_text(SCENE)
    cache = root / "mesh-cache"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FEMSHELL_MESH_CACHE", str(cache))
        assert main(["run", str(scene), "--out", str(root / "clean")]) == 0
    return dict(root=root, scene=scene, cache=cache, clean=root / "clean")


def _rows(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _indent_rows(text):
    return sum(1 for line in text.splitlines() if ",indent," in line)


def _interrupt(workspace, out, signum, timeout=120.0):
    """Start ``femshell run`` on the scene, send ``signum`` once an indentation row is on disk."""
    env = dict(os.environ, FEMSHELL_MESH_CACHE=str(workspace["cache"]), MKL_NUM_THREADS="1")
    # a shell without job control starts background jobs with SIGINT ignored, and Python keeps
    # an ignored SIGINT: give the child the default disposition so that Ctrl-C reaches it
    proc = subprocess.Popen(
        [sys.executable, "-m", "femshell.cli", "run", str(workspace["scene"]), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    steps, t0 = out / "steps.csv", time.monotonic()
    try:
        while proc.poll() is None and time.monotonic() - t0 < timeout:
            if steps.exists() and _indent_rows(steps.read_text(encoding="utf-8")) >= 1:
                break
            time.sleep(0.01)
        assert proc.poll() is None, (
            f"the run ended before it could be interrupted (exit {proc.returncode}): "
            f"{proc.stderr.read()[-2000:]}")
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


def _check_consistent(out, signame):
    """Every file an interrupted run leaves is complete and agrees with the others."""
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted_by"] == signame
    text = (out / "steps.csv").read_text(encoding="utf-8")
    assert text.endswith("\n")
    lines = list(csv.reader(text.splitlines()))
    assert all(len(line) == len(lines[0]) for line in lines)  # no partial row
    rows = _rows(out / "steps.csv")
    for row in rows:
        for column in RunDir.STEP_COLUMNS:
            assert row[column] != "", f"step {row['step']}: empty {column}"
        float(row["force"]), float(row["energy"]), float(row["delta"])
    indent = [r for r in rows if r["stage"] == "indent"]
    assert 1 <= len(indent) < 60, "the signal did not land mid-path"
    # the summary's last step is the last row of steps.csv
    assert int(summary["last_step"]["step"]) == int(rows[-1]["step"])
    assert summary["last_step"]["delta"] == float(rows[-1]["delta"])
    # every state listed loads, complete and finite; no temporary file is left behind
    n_dofs = summary["mesh"]["dofs"]
    for row in rows:
        with np.load(out / "states" / f"step_{int(row['step']):05d}.npz") as data:
            assert data["state"].shape == (n_dofs,) and np.all(np.isfinite(data["state"]))
    assert not [p.name for p in out.rglob(".*")], "temporary files left behind"
    # every VTK step indexed is readable; wrinkles.csv rows are whole saved steps
    if (out / "shell.pvd").exists():
        for _, fname in read_pvd(out / "shell.pvd"):
            assert {"W", "mps"} <= set(meshio.read(out / fname).point_data)
    if (out / "wrinkles.csv").exists():
        saved = {float(r["delta"]) for r in indent if r["saved"] == "True"}
        assert {float(r["delta"]) for r in _rows(out / "wrinkles.csv")} <= saved
    return rows


def _check_same_as_clean(out, clean):
    """The resumed run has the clean run's steps, forces, energies, VTK steps and wrinkles."""
    a, b = _rows(clean / "steps.csv"), _rows(out / "steps.csv")
    assert [(r["step"], r["stage"], r["saved"]) for r in b] == \
        [(r["step"], r["stage"], r["saved"]) for r in a]
    for column in ("delta", "load", "next_step"):
        assert [r[column] for r in b] == [r[column] for r in a], column  # same path, exactly
    for column in ("force", "energy"):
        x = np.array([float(r[column]) for r in a])
        y = np.array([float(r[column]) for r in b])
        np.testing.assert_allclose(y, x, rtol=RTOL, atol=0, err_msg=column)
    times = [t for t, _ in read_pvd(clean / "shell.pvd")]
    assert [t for t, _ in read_pvd(out / "shell.pvd")] == times
    wa, wb = _rows(clean / "wrinkles.csv"), _rows(out / "wrinkles.csv")
    assert len(wb) == len(wa) and list(wb[0]) == list(wa[0])
    for column in wa[0]:
        x, y = [r[column] for r in wa], [r[column] for r in wb]
        if column in ("m_prominence", "m_err"):
            # the prominence cross-check counts troughs of the middle of three tiled copies of
            # the ring; a trough exactly on the seam theta = 0 (here by the 8-fold symmetry of
            # mesh and pattern) is counted once or twice depending on a round-off tie between
            # two equal samples: measured 8 vs 9 on one ring of delta = 3, states equal to 5e-15
            np.testing.assert_allclose(np.array(y, float), np.array(x, float), atol=1,
                                       err_msg=column)
        elif column in ("delta", "m", "m_fft", "wrinkled"):
            assert y == x, column  # counts and flags exactly
        else:
            np.testing.assert_allclose(np.array(y, float), np.array(x, float), rtol=RTOL,
                                       atol=1e-12, err_msg=column)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete"
    # where it ran, for the reports' cost tables (the thread setting is the environment's)
    assert set(summary["machine"]) >= {"platform", "processor", "cpus", "threads", "solver"}


def _resume(workspace, out):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FEMSHELL_MESH_CACHE", str(workspace["cache"]))
        return main(["run", str(workspace["scene"]), "--out", str(out), "--resume"])


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_interrupt_then_resume_reproduces_clean_run(workspace, tmp_path, signum):
    out = tmp_path / "run"
    code, err = _interrupt(workspace, out, signum)
    assert code == EXIT_INTERRUPTED, err[-2000:]
    assert "interrupted" in err and "Traceback" not in err
    _check_consistent(out, signal.Signals(signum).name)
    assert _resume(workspace, out) == 0
    _check_same_as_clean(out, workspace["clean"])


def test_interrupt_between_saved_step_and_its_outputs(workspace, tmp_path, monkeypatch):
    # A saved step's state and row are on disk before its VTK step and wrinkle counts; a signal
    # in between used to leave that depth without them for good (resume starts after it).
    out = tmp_path / "run"
    original = femshell.run.StepOutputs.saved_step

    def interrupted(self, record, x, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setenv("FEMSHELL_MESH_CACHE", str(workspace["cache"]))
    monkeypatch.setattr(femshell.run.StepOutputs, "saved_step", interrupted)
    assert main(["run", str(workspace["scene"]), "--out", str(out)]) == EXIT_INTERRUPTED
    rows = _check_consistent(out, "SIGINT")
    assert rows[-1]["saved"] == "True" and float(rows[-1]["delta"]) == 0.5
    assert not (out / "wrinkles.csv").exists()
    monkeypatch.setattr(femshell.run.StepOutputs, "saved_step", original)
    assert _resume(workspace, out) == 0
    _check_same_as_clean(out, workspace["clean"])


def test_interrupt_during_pressurization(workspace, tmp_path, monkeypatch):
    # interrupted after the first of the two pressure steps: resume goes on from that step
    out = tmp_path / "run"
    original = RunDir.add_step

    def add_step_then_stop(self, row, state=None, **arrays):
        original(self, row, state, **arrays)
        raise KeyboardInterrupt

    monkeypatch.setenv("FEMSHELL_MESH_CACHE", str(workspace["cache"]))
    monkeypatch.setattr(RunDir, "add_step", add_step_then_stop)
    assert main(["run", str(workspace["scene"]), "--out", str(out)]) == EXIT_INTERRUPTED
    monkeypatch.setattr(RunDir, "add_step", original)
    rows = _rows(out / "steps.csv")
    assert [(r["stage"], float(r["load"])) for r in rows] == [("pressurize", 0.5)]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["last_step"]["load"] == 0.5
    assert _resume(workspace, out) == 0
    _check_same_as_clean(out, workspace["clean"])


def test_interrupt_after_a_failed_attempt_resumes_with_the_halved_step(workspace, tmp_path,
                                                                       monkeypatch):
    # A failed attempt's outcome (the halved step; with a follower: the retry, a failed slide's
    # last state, the slide's checkpoints) is kept in states/pending.npz until the next step
    # converges: a run interrupted in between resumes with it instead of redoing the failed
    # attempt (paper-tau188-d33: a capped attempt is 40 iterations, a retry slide up to 300).
    # Reference: the scene run with one injected Newton failure (the fifth solve, the third
    # indentation step), uninterrupted.
    import femshell.solve.path
    from femshell.solve.newton import NewtonFailure
    from femshell.io.scene import load_scene

    solve = femshell.solve.path.newton

    def failing_once(calls):
        def newton(problem, y0, **options):
            calls.append(1)
            if len(calls) == 5:
                raise NewtonFailure("as if not converged", y0, [])
            return solve(problem, y0, **options)
        return newton

    monkeypatch.setenv("FEMSHELL_MESH_CACHE", str(workspace["cache"]))
    monkeypatch.setattr(femshell.solve.path, "newton", failing_once([]))
    reference = tmp_path / "reference"
    assert main(["run", str(workspace["scene"]), "--out", str(reference)]) == 0
    rows = _rows(reference / "steps.csv")
    assert rows[4]["failed_attempts"] == "1"          # step 4 = indentation step 3, halved
    assert float(rows[4]["delta"]) == pytest.approx(0.125)
    assert not (reference / "states" / "pending.npz").exists()

    saved = RunDir.save_pending

    def save_then_stop(self, record):
        saved(self, record)
        raise KeyboardInterrupt

    out = tmp_path / "run"
    monkeypatch.setattr(femshell.solve.path, "newton", failing_once([]))
    monkeypatch.setattr(RunDir, "save_pending", save_then_stop)
    assert main(["run", str(workspace["scene"]), "--out", str(out)]) == EXIT_INTERRUPTED
    pending = RunDir(out, load_scene(out / "scene.toml"), resume=True).load_pending()
    assert pending["delta"] == 0.1 and pending["step"] == pytest.approx(0.025)
    assert pending["failed_attempts"] == 1 and not pending["retry"] and pending["state"] is None
    monkeypatch.setattr(femshell.solve.path, "newton", solve)
    monkeypatch.setattr(RunDir, "save_pending", saved)
    assert _resume(workspace, out) == 0
    _check_same_as_clean(out, reference)
    assert not (out / "states" / "pending.npz").exists()
