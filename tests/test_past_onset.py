"""Past the onset without ``[wrinkling] follow``: a scene that asks for stability stops at the
onset, located and reported, with exit code 3 (femshell.wrinkling.guard)."""

import contextlib
import csv
import io
import json

import numpy as np
import pytest

from femshell.cli import main
from femshell.solve.newton import NewtonFailure
from femshell.solve.path import indenter_dofs
from femshell.wrinkling.guard import OnsetCrossed, StabilityGuard

#: tau = 60 on a cap of radius 6, coarse (level -1, P1 in-plane), stability asked, no follower;
#: short attempts (max_iter = 10) and long steps, so that the path reaches 3 in two steps and
#: the step to 4.5 crosses the onset
SCENE = """
name = "past-onset"
[shell]
tau = 60.0
nu = 0.3
cap_radius = 6.0
[indenter]
kind = "point"
depths = [3.0, 4.5]
[mesh]
level = -1
inplane = "P1"
[solver]
max_iter = 10
initial_step = 1.5
max_step = 1.5
[outputs]
stability = true
[wrinkling]
onset_tol = 1e-2
"""


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    """The scene run by ``femshell run``: ``(exit code, stderr, run folder)``."""
    folder = tmp_path_factory.mktemp("past-onset")
    scene = folder / "scene.toml"
    scene.write_text(SCENE, encoding="utf-8")
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["run", str(scene), "--out", str(folder / "run")])
    return code, err.getvalue(), folder / "run"


def test_the_run_stops_at_the_onset_with_exit_code_3_and_says_how_to_go_on(stopped_run):
    code, err, _ = stopped_run
    assert code == 3
    assert "delta_c = 3." in err and "[wrinkling] follow = true" in err


def test_the_onset_is_located_and_in_the_summary(stopped_run):
    # 1D NT of this cap (femshell.reference.near_threshold.near_threshold_onset(60, 0.3,
    # cap_radius=6)): delta_c = 3.6358, m_c = 10.  This coarse mesh softens the onset by a few
    # per cent (measured 3.498, m_c = 11): 5 % and +-2
    _, _, run = stopped_run
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "stopped at the onset"
    onset = summary["onset"]
    assert onset["located"] and onset["delta_c"] == pytest.approx(3.6358, rel=0.05)
    assert abs(onset["m_c"] - 10) <= 2
    assert onset["bracket"][0] < onset["delta_c"] < onset["bracket"][1] <= 4.5


def test_no_failed_halvings_and_every_step_before_it_stable_on_disk(stopped_run):
    _, _, run = stopped_run
    with (run / "steps.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["stage"] == "indent"]
    assert [float(r["delta"]) for r in rows] == [1.5, 3.0]
    assert all(r["negative_eigenvalues"] == "0" for r in rows)
    assert all(r.get("failed_attempts", "") in ("", "0") for r in rows)
    assert (run / "states").is_dir() and len(list((run / "states").glob("*.npz"))) >= 2


def test_a_failed_step_on_a_stable_branch_is_halved_as_before(tiny):
    # the tiny cap's onset is far beyond delta = 1: a step that fails there (one iteration
    # allowed) is no bifurcation, so the guard hands the NewtonFailure back to the path
    model, constraints, x_p = tiny
    guard = StabilityGuard(model, constraints, x_p)
    dofs, s = indenter_dofs(model)
    cons = constraints.with_prescribed(dofs, x_p[dofs] - 0.37 * s[dofs])
    assert guard.depth(cons) == pytest.approx(0.37, abs=1e-12)
    with pytest.raises(NewtonFailure) as failure:
        guard.solve(cons, x_p, rtol=1e-14, max_iter=1)
    assert not isinstance(failure.value, OnsetCrossed)


def test_an_unstable_converged_step_is_an_onset_crossing(tiny, monkeypatch):
    # a stub stability record with two negative eigenvalues: after_step raises with the last
    # stable step as the bracket's stable end
    model, constraints, x_p = tiny
    guard = StabilityGuard(model, constraints, x_p)
    x = np.zeros(model.n_dofs)
    guard.stable = (0.5, x_p)
    import femshell.wrinkling.guard as module

    monkeypatch.setattr(module, "equilibrium_stability", lambda *a, **k: (
        dict(negative_eigenvalues=2, asymmetry=0.0), None, None))
    with pytest.raises(OnsetCrossed) as crossed:
        guard.after_step(None, 0.8, x)
    assert crossed.value.stable[0] == 0.5 and crossed.value.unstable[0] == 0.8
    assert crossed.value.negative == 2
