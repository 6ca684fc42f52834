"""Output folder: atomic files, refusal to mix runs, resume bookkeeping."""

import csv
import json

import numpy as np
import pytest

from femshell.io.rundir import RunDir, RunDirError, read_pending
from femshell.io.scene import parse_scene
from femshell.solve.pending import PendingAttempt


def scene(tau=188.0):
    return parse_scene({"name": "t", "shell": {"tau": tau, "cap_radius": 5.0}})


def test_steps_and_states_written(tmp_path):
    run = RunDir(tmp_path / "out", scene())
    run.add_step({"stage": "pressurize", "load": 0.5, "energy": -1.0}, state=np.arange(4.0))
    run.add_step({"stage": "pressurize", "load": 1.0, "energy": -2.0}, state=np.arange(4.0) * 2)
    with open(tmp_path / "out" / "steps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["load"]) for r in rows] == [0.5, 1.0]
    assert np.array_equal(run.load_state(1)["state"], np.arange(4.0) * 2)
    assert not list((tmp_path / "out").glob(".*.tmp"))  # no temporary files left behind


def test_refuses_other_scene_unless_asked(tmp_path):
    RunDir(tmp_path / "out", scene(188.0))
    with pytest.raises(RunDirError, match="another scene"):
        RunDir(tmp_path / "out", scene(944.0))
    with pytest.raises(RunDirError, match="differs"):
        RunDir(tmp_path / "out", scene(944.0), resume=True)
    RunDir(tmp_path / "out", scene(944.0), overwrite=True)  # allowed when asked


def test_a_run_folder_from_before_a_key_existed_resumes(tmp_path):
    # scene.toml written before [solver] rtol_stagnation existed: the same scene, at its default
    RunDir(tmp_path / "out", scene())
    path = tmp_path / "out" / "scene.toml"
    text = path.read_text()
    assert "rtol_stagnation = 1e-06\n" in text
    path.write_text(text.replace("rtol_stagnation = 1e-06\n", ""))
    RunDir(tmp_path / "out", scene(), resume=True)
    path.write_text(text.replace("rtol_stagnation = 1e-06\n", "rtol_stagnation = 1e-07\n"))
    with pytest.raises(RunDirError, match="differs"):
        RunDir(tmp_path / "out", scene(), resume=True)


def test_resume_reads_rows(tmp_path):
    run = RunDir(tmp_path / "out", scene())
    run.add_step({"stage": "pressurize", "load": 1.0}, state=np.ones(3))
    again = RunDir(tmp_path / "out", scene(), resume=True)
    assert len(again.rows) == 1 and again.rows[0]["stage"] == "pressurize"


def test_nan_state_refused(tmp_path):
    run = RunDir(tmp_path / "out", scene())
    with pytest.raises(FloatingPointError, match="NaN"):
        run.add_step({"stage": "x"}, state=np.array([1.0, np.nan]))
    assert not (tmp_path / "out" / "steps.csv").exists()


def test_pending_work_round_trips_and_a_converged_step_clears_it(tmp_path):
    # states/pending.npz: the work since the last converged step (femshell.solve.path.indent's
    # on_pending record), exact floats and the optional state; the next step replaces it.
    run = RunDir(tmp_path / "out", scene())
    assert run.load_pending() is None
    run.save_pending(PendingAttempt(delta=0.1, step=0.025, retry=False, state=None,
                                    failed_attempts=1, failed_wall_s=3.5))
    got = RunDir(tmp_path / "out", scene(), resume=True).load_pending()
    assert isinstance(got, PendingAttempt)
    assert got.numbers() == dict(delta=0.1, step=0.025, retry=False, failed_attempts=1,
                                 failed_wall_s=3.5)
    assert got.state is None and got.step_state is None and got.kept_state is None
    # the file holds the same JSON record as the dict of string keys it replaces
    with np.load(tmp_path / "out" / "states" / "pending.npz") as data:
        assert data.files == ["record"]
        assert json.loads(str(data["record"])) == dict(delta=0.1, step=0.025, retry=False,
                                                       failed_attempts=1, failed_wall_s=3.5)
    x = np.array([0.1, 1.0 / 3.0, -2.0])
    run.save_pending(dict(delta=0.1, step=0.025, retry=True, target=0.125, state=x, done=100,
                          start_energy=-5.21542306552, attempt_s=1.0, failed_attempts=1,
                          failed_wall_s=3.5))
    got = run.load_pending()
    np.testing.assert_array_equal(got.state, x)
    assert got["target"] == 0.125 and got["done"] == 100 and got["start_energy"] == -5.21542306552
    assert got.get("escape") is None and got.get("missing", 7) == 7
    # a saddle's escape: the converged step's state, the kick's saddle, the nested record
    run.save_pending(dict(delta=0.1, step=0.025, retry=False, target=0.125, state=x,
                          step_state=2 * x, kept_state=None, attempt_s=9.0, failed_attempts=0,
                          failed_wall_s=0.0, escape=dict(kicks=2, done=100, energy=-1.5,
                                                         imperfection=dict(kind="random",
                                                                           wave_number=41),
                                                         newton=dict(iterations=7,
                                                                     residual=2e-11))))
    got = run.load_pending()
    np.testing.assert_array_equal(got.step_state, 2 * x)
    assert got.kept_state is None
    assert got.escape["imperfection"] == dict(kind="random", wave_number=41)
    assert got.escape["newton"] == dict(iterations=7, residual=2e-11)
    assert read_pending(run.path, states=False).state is None     # the numbers only
    with pytest.raises(FloatingPointError, match="NaN"):
        run.save_pending(dict(delta=0.1, step=0.025, state=np.array([np.nan])))
    with pytest.raises(FloatingPointError, match="step_state"):
        run.save_pending(dict(delta=0.1, step=0.025, state=x, step_state=np.array([np.inf])))
    with pytest.raises(ValueError, match="unknown key"):
        run.save_pending(dict(delta=0.1, step=0.025, slide=3))
    run.add_step({"stage": "indent", "delta": 0.125}, state=x)
    assert run.load_pending() is None
    assert not list((tmp_path / "out" / "states").glob(".*"))


def test_the_stop_reason_column_reads_back(tmp_path):
    # indentation rows carry the Newton rule that ended the step (text; empty where the
    # follower does not say, and on pressurization rows); the readers of steps.csv keep working
    from femshell.io.figures import read_steps
    from femshell.io.progress import run_progress

    run = RunDir(tmp_path / "out", scene())
    run.write_summary(status="running", scene="t")
    run.add_step({"stage": "pressurize", "load": 1.0, "delta": 0.0, "newton_iterations": 4})
    for k, reason in enumerate(("converged", None, "energy-decrement")):
        run.add_step({"stage": "indent", "load": 1.0, "delta": 0.5 * (k + 1), "wall_s": 1.0,
                      "newton_iterations": 3, "stop_reason": reason, "saved": True})
    steps = read_steps(run.path / "steps.csv")
    assert list(steps["stop_reason"]) == ["", "converged", "", "energy-decrement"]
    assert list(steps["delta"]) == [0.0, 0.5, 1.0, 1.5]
    assert run_progress(run.path)["indent"]["newton"] == 9
