"""Output folder: atomic files, refusal to mix runs, resume bookkeeping."""

import csv

import numpy as np
import pytest

from femshell.io.rundir import RunDir, RunDirError
from femshell.io.scene import parse_scene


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
    run.save_pending(dict(delta=0.1, step=0.025, retry=False, state=None, failed_attempts=1,
                          failed_wall_s=3.5))
    assert RunDir(tmp_path / "out", scene(), resume=True).load_pending() == dict(
        delta=0.1, step=0.025, retry=False, state=None, step_state=None, kept_state=None,
        failed_attempts=1, failed_wall_s=3.5)
    x = np.array([0.1, 1.0 / 3.0, -2.0])
    run.save_pending(dict(delta=0.1, step=0.025, retry=True, target=0.125, state=x, done=100,
                          start_energy=-5.21542306552, attempt_s=1.0, failed_attempts=1,
                          failed_wall_s=3.5))
    got = run.load_pending()
    np.testing.assert_array_equal(got.pop("state"), x)
    assert got["target"] == 0.125 and got["done"] == 100 and got["start_energy"] == -5.21542306552
    # a saddle's escape: the converged step's state, the kick's saddle, the nested record
    run.save_pending(dict(delta=0.1, step=0.025, retry=False, target=0.125, state=x,
                          step_state=2 * x, kept_state=None, attempt_s=9.0, failed_attempts=0,
                          failed_wall_s=0.0, escape=dict(kicks=2, done=100, energy=-1.5,
                                                         imperfection=dict(kind="random",
                                                                           wave_number=41),
                                                         newton=dict(iterations=7,
                                                                     residual=2e-11))))
    got = run.load_pending()
    np.testing.assert_array_equal(got.pop("step_state"), 2 * x)
    assert got.pop("kept_state") is None
    assert got["escape"]["imperfection"] == dict(kind="random", wave_number=41)
    assert got["escape"]["newton"] == dict(iterations=7, residual=2e-11)
    with pytest.raises(FloatingPointError, match="NaN"):
        run.save_pending(dict(delta=0.1, state=np.array([np.nan])))
    with pytest.raises(FloatingPointError, match="step_state"):
        run.save_pending(dict(delta=0.1, state=x, step_state=np.array([np.inf])))
    run.add_step({"stage": "indent", "delta": 0.125}, state=x)
    assert run.load_pending() is None
    assert not list((tmp_path / "out" / "states").glob(".*"))
