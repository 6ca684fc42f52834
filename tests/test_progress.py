"""``femshell status DIR``: where a run is, read from its folder (femshell.io.progress).

The folders are written by hand through :class:`femshell.io.rundir.RunDir` with the rows a run
writes, so every number printed is known: sums of the rows, the pace over the last steps, the
pending record's attempt.
"""

import numpy as np
import pytest

from femshell.cli import EXIT_USAGE, main
from femshell.io.progress import pending_attempt, run_progress
from femshell.io.rundir import RunDir
from femshell.io.scene import parse_scene


def _run(tmp_path):
    scene = parse_scene({"name": "t", "shell": {"tau": 188.0, "cap_radius": 5.0},
                         "indenter": {"kind": "point", "depths": [1.0, 2.0, 3.0]}})
    run = RunDir(tmp_path / "run", scene)
    run.write_summary(status="running", scene="t", parameters=dict(depths=[1.0, 2.0, 3.0]),
                      machine=dict(processor="test cpu", threads="MKL_NUM_THREADS=1"))
    x = np.zeros(3)
    run.add_step(dict(stage="pressurize", load=1.0, newton_iterations=4, factorizations=4,
                      wall_s=10.0), state=x)
    # (delta, newton, wall_s, failed attempts, their time, saved)
    for delta, newton, wall, failed, failed_s, saved in [
            (0.5, 3, 20.0, 0, 0.0, False), (1.0, 5, 30.0, 0, 0.0, True),
            (1.25, 40, 300.0, 1, 100.0, False), (1.5, 7, 50.0, 0, 0.0, False)]:
        row = dict(stage="indent", delta=delta, newton_iterations=newton, factorizations=newton,
                   wall_s=wall, residual=1e-10, saved=saved, negative_eigenvalues=0, kicks=0)
        if failed:
            row.update(failed_attempts=failed, failed_wall_s=failed_s)
        run.add_step(row, state=x)
    return run


def test_progress_sums_the_rows_and_paces_the_last_steps(tmp_path):
    run = _run(tmp_path)
    p = run_progress(run.path, last=2)
    assert p["status"] == "running" and p["delta"] == 1.5 and p["saved"] == [1.0]
    assert p["pressurize"]["steps"] == 1 and p["pressurize"]["newton"] == 4
    assert p["indent"] == dict(steps=4, newton=55, factorizations=55, wall_s=400.0,
                               failed_attempts=1, failed_wall_s=100.0)
    # the last two steps: 1.0 -> 1.5 in 300 + 100 + 50 s (the failed attempt counts)
    assert p["pace"] == pytest.approx(0.5 / 450.0)
    assert [float(r["delta"]) for r in p["steps"]] == [1.25, 1.5]
    assert p["pending"] is None and p["onset"] is None
    # all the steps: 0 -> 1.5 in 500 s
    assert run_progress(run.path, last=10)["pace"] == pytest.approx(1.5 / 500.0)


def test_status_prints_the_attempt_in_progress(tmp_path, capsys):
    run = _run(tmp_path)
    run.write_summary(onset=dict(delta_c=1.1234567, m_c=18))
    run.save_pending(dict(delta=1.5, step=0.125, retry=True, target=1.625, state=np.ones(3),
                          done=200, start_energy=-1.0, attempt_s=1800.0, failed_attempts=1,
                          failed_wall_s=600.0))
    (run.path / "wrinkles.csv").write_text(
        "delta,rho,m,m_err,wrinkled\n"
        "1.0,0.3,0,0,False\n1.0,0.5,20,0,True\n1.0,0.9,20,1,True\n1.0,1.4,40,2,True\n"
        "2.0,0.3,0,0,False\n2.0,0.5,0,0,False\n")
    assert main(["status", str(run.path), "--steps", "2"]) == 0
    out = capsys.readouterr().out
    assert "delta = 1: wrinkles on 3 of 4 rings, 0.5 < rho < 1.4, m = 20, 40" in out
    assert "delta = 2: no wrinkled ring of 2" in out
    assert "t: running (test cpu, MKL_NUM_THREADS=1)" in out
    assert "depths 1, 2, 3; saved 1 (1 of 3)" in out
    assert "indentation: 4 steps, 55 Newton iterations, 55 factorizations, 6.7 min + 1.7 min in " \
           "1 failed attempt(s)" in out
    assert "delta = 1.5 of 3 (50 %)" in out and "onset: delta_c = 1.12346, m_c = 18" in out
    assert ("since the last converged step: a retry slide from delta 1.5 to 1.625: 200 "
            "iterations in, 1800 s, after 1 failed attempt(s), 600 s") in out
    # 1.5 left at 0.5 / 450 s: 1350 s
    assert "1.11 in delta per 1000 s (delta = 3 in ~22.5 min at that pace" in out
    table = out.split("last 2 indentation steps:\n")[1].splitlines()
    assert table[0].split() == ["step", "delta", "newton", "residual", "wall_s", "failed_s",
                                "neg", "kicks"]
    assert table[1].split() == ["3", "1.25", "40", "1.0e-10", "300", "100", "0", "0"]
    assert table[2].split()[:3] == ["4", "1.5", "7"] and table[2].split()[5] == "-"


def test_pending_records_read_as_what_they_are():
    assert pending_attempt(dict(delta=2.0, step=0.05, retry=False, failed_attempts=1,
                                failed_wall_s=12.0)) == (
        "an attempt from delta 2 with the step halved to 0.05, after 1 failed attempt(s), 12 s")
    assert pending_attempt(dict(delta=3.27, step=0.04, retry=False, target=3.3725,
                                attempt_s=3960.0, failed_attempts=0, escape=dict(
                                    kicks=1, done=200))) == (
        "kick 1's slide off the saddle at delta 3.3725: 200 iterations in, 3960 s")


def test_status_of_a_folder_that_is_no_run(tmp_path, capsys):
    assert main(["status", str(tmp_path / "missing")]) == EXIT_USAGE
    assert "is not a run folder: it does not exist" in capsys.readouterr().err
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "summary.json").write_text("{not json")
    assert main(["status", str(tmp_path / "run")]) == EXIT_USAGE
    assert "is not valid JSON" in capsys.readouterr().err
