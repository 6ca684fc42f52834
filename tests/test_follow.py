"""Following the indentation path past the wrinkling threshold (femshell.wrinkling.BranchFollower,
``[wrinkling] follow = true`` in a scene).

Fast: on a coarse cap far below the onset the follower only watches -- every step is a stable
axisymmetric minimum, solved by plain Newton to the same equilibrium damped Newton finds.  Slow:
a tau = 60 scene run end to end: onset located, the branch left just past it, the wrinkled states
minima with less energy than the axisymmetric saddle at the same depth.
"""

import csv
import json

import numpy as np
import pytest
import scipy.sparse as sp

from femshell import wrinkling
from femshell.fem.model import EquilibriumProblem
from femshell.options import FollowOptions
from femshell.solve.newton import NewtonFailure, newton
from femshell.solve.path import indent, indenter_dofs, tangent_predictor
from femshell.wrinkling import BranchFollower, axisymmetric_newton, slide


class _Interrupted(Exception):
    """A run stopped in the middle (as by SIGTERM)."""


def _indented_to(tiny, delta, delta_next):
    """Constraints at ``delta`` and ``delta_next`` and the axisymmetric equilibrium at ``delta``."""
    model, constraints, x_p = tiny
    dofs, s = indenter_dofs(model)
    prescribed = constraints.with_prescribed(dofs, x_p[dofs])
    cons, cons_next = (prescribed.with_values(dofs, x_p[dofs] - d * s[dofs])
                       for d in (delta, delta_next))
    x, _, _ = axisymmetric_newton(model, cons, tangent_predictor(model, cons, x_p))
    return cons, cons_next, x


def test_follower_below_onset_watches_and_agrees_with_damped_newton(tiny):
    model, constraints, x_p = tiny
    follower = BranchFollower(model, constraints, x_p)
    seen = []
    followed = indent(model, constraints, x_p, [0.5, 1.0], initial_step=0.25, rtol=1e-11,
                      follower=follower, on_step=lambda r, x: seen.append(r))
    plain = indent(model, constraints, x_p, [0.5, 1.0], initial_step=0.25, rtol=1e-11)
    for (ra, xa), (rb, xb) in zip(followed, plain):
        assert ra["delta"] == rb["delta"]
        # the same equilibrium (unique here): to the Newton tolerance
        assert ra["force"] == pytest.approx(rb["force"], rel=1e-9)
        assert np.abs(xa - xb).max() <= 1e-8 * np.abs(xb).max()
    for r in seen:
        assert r["negative_eigenvalues"] == 0 and r["branch"] == "axisymmetric"
        assert r["minimum"] and r["kicks"] == 0 and not r["perturbed"]
        assert r["asymmetry"] < 1e-12
    assert follower.axisymmetric and follower.onset is None
    assert follower.stable[0] == 1.0


def test_wrinkled_branch_predictor_is_the_tangent_one_from_the_checks_factorization(tiny):
    # Off the axisymmetric branch the follower predicts the next step by the tangent predictor
    # with the factorization its stability check made at x (one solve, no factorization);
    # the same predictor as factorizing afresh, to round-off (the rotation mode is not
    # neutral on this stable cap, so nothing is projected out).
    from femshell.solve.linalg import factorization_count

    model, constraints, x_p = tiny
    cons, cons_next, x = _indented_to(tiny, 0.2, 0.3)
    follower = BranchFollower(model, constraints, x_p, axisymmetric=False)
    rec = follower._check(cons, x)
    assert rec["negative_eigenvalues"] == 0 and follower._tangent["x"] is x
    before = factorization_count()
    guess = follower.predict(0.3, 0.2, x, cons_next)
    assert factorization_count() == before                    # no factorization
    fresh = tangent_predictor(model, cons_next, x)
    assert np.abs(guess - fresh).max() <= 1e-10 * np.abs(fresh).max()
    assert follower._tangent == {}                          # its PARDISO slot let go
    assert follower.predict(0.3, 0.2, x, cons_next) is None   # consumed: the secant next


def test_predictor_after_a_check_that_found_the_tangent_singular(tiny, monkeypatch):
    # A wrinkled state's tangent can be singular to round-off (the pattern's rotation):
    # paper-tau944-d5 at delta = 2.5 (m = 54, lowest eigenvalue 3e-14) -- the check's
    # factorization raised, the check fell back to eigenvalues, and the next predictor looked
    # for the factorization it did not keep (KeyError, the run stopped).  Now the check keeps
    # the tangent without a factor and the predictor factorizes (shifted where needed) itself:
    # the same tangent predictor as from scratch.
    model, constraints, x_p = tiny
    cons, cons_next, x = _indented_to(tiny, 0.2, 0.3)

    def singular(K, *args, **kwargs):
        raise np.linalg.LinAlgError("zero pivot (as PARDISO reports a singular tangent)")

    follower = BranchFollower(model, constraints, x_p, axisymmetric=False)
    with monkeypatch.context() as mp:
        mp.setattr(wrinkling.onset, "factorize", singular)
        rec = follower._check(cons, x)
    assert rec["negative_eigenvalues"] == 0 and rec["lowest_eigenvalue"] > 0  # from eigsh
    assert follower._tangent["factor"] is None and follower._tangent["x"] is x
    guess = follower.predict(0.3, 0.2, x, cons_next)
    fresh = tangent_predictor(model, cons_next, x)
    assert np.abs(guess - fresh).max() <= 1e-10 * np.abs(fresh).max()


def test_a_steps_first_attempt_is_capped_and_its_retry_from_the_same_state_is_not(tiny):
    # femshell.solve.path.STEP_MAX_ITERATIONS: with a follower the first attempt at a step stops
    # after 40 Newton iterations (a step that had not converged by 40 did not by 100 either), the
    # retry from the same converged state gets the scene's max_iter, the next step is capped
    # again; without a follower (damped Newton sliding off a saddle by itself) nothing changes.
    from femshell.solve.path import STEP_MAX_ITERATIONS

    model, constraints, x_p = tiny
    inner = BranchFollower(model, constraints, x_p)
    seen = []

    class Recording:
        def solve(self, cons, guess, **options):
            seen.append((options["max_iter"], options["retry"]))
            if len(seen) == 1:
                raise NewtonFailure("as if not converged within the cap", guess, [])
            return inner.solve(cons, guess, **options)

        def after_step(self, cons, delta, x):
            return inner.after_step(cons, delta, x)

    records = []
    saved = indent(model, constraints, x_p, [0.5], initial_step=0.5, rtol=1e-11, max_iter=100,
                   follower=Recording(), on_step=lambda r, x: records.append(r))
    assert STEP_MAX_ITERATIONS == 40
    # 0 -> 0.5 capped, fails; 0 -> 0.25 full, a retry; 0.25 -> 0.5 capped again
    assert seen == [(40, False), (100, True), (40, False)]
    assert saved[-1][0]["delta"] == 0.5
    # the failed attempt is booked on the step that converged after it, not in its wall_s
    assert records[0]["failed_attempts"] == 1 and records[0]["failed_wall_s"] >= 0.0
    assert "failed_attempts" not in records[1]
    seen.clear()
    indent(model, constraints, x_p, [0.5], initial_step=0.5, rtol=1e-11, max_iter=30,
           follower=Recording())
    assert seen == [(30, False)] * 3      # a max_iter below the cap is the scene's own


def test_a_retry_past_the_switch_slides_and_a_first_attempt_does_not(tiny, monkeypatch):
    # BranchFollower.solve: past the switch, a retry (from the same state, after a capped first
    # attempt failed: path.indent says retry=True) is a slide, which may go on past max_iter while
    # the energy falls; a first attempt stays plain damped Newton (it fails, the step halves).
    model, constraints, x_p = tiny
    follower = BranchFollower(model, constraints, x_p, axisymmetric=False)
    _, cons, x = _indented_to(tiny, 0.25, 0.5)
    calls = []

    def recording(name, function):
        return lambda *a, **o: calls.append((name, o["max_iter"])) or function(*a, **o)

    monkeypatch.setattr(wrinkling.follow, "slide", recording("slide", slide))
    monkeypatch.setattr(wrinkling.follow, "newton", recording("newton", newton))
    for retry, max_iter in ((False, 40), (True, 100)):
        _, _, residual, _, _, _ = follower.solve(cons, x, retry=retry, rtol=1e-11,
                                                 max_iter=max_iter)
        assert residual <= 1e-11
    assert calls[0] == ("newton", 40)
    assert calls[1] == ("slide", 100)      # (its chunks call newton after it)
    assert [c for c in calls[2:] if c[0] == "slide"] == []


def test_a_failed_retry_slide_hands_its_last_state_to_the_halved_retry(tiny, monkeypatch):
    # BranchFollower.solve/predict: a retry slide that used up slide_max_iterations with the
    # energy below its start's leaves its last state as the next predictor (the halved retry
    # slides on from it); a capped first attempt's failure leaves nothing.
    model, constraints, x_p = tiny
    follower = BranchFollower(model, constraints, x_p, axisymmetric=False,
                              options=FollowOptions(slide_max_iterations=2))
    _, cons, x = _indented_to(tiny, 0.25, 0.5)
    problem = EquilibriumProblem(model, cons)
    with pytest.raises(NewtonFailure):       # a first attempt: plain damped Newton
        follower.solve(cons, x, rtol=1e-14, max_iter=1)
    assert follower.predict(0.375, 0.25, x, cons) is None
    with pytest.raises(NewtonFailure, match="2 iterations in all") as failure:
        follower.solve(cons, x, retry=True, rtol=1e-14, max_iter=100)
    carried = follower.predict(0.375, 0.25, x, cons)
    np.testing.assert_array_equal(carried, cons.expand(failure.value.state))
    # the slide's two damped Newton iterations lowered the energy from the guess
    assert problem.energy(cons.restrict(carried)) < problem.energy(cons.restrict(x))
    assert follower.predict(0.375, 0.25, x, cons) is None     # handed over once


@pytest.mark.parametrize("residual, settled, grown", [(1e-7, 1, True), (1e-7, 12, False),
                                                      (1e-12, 1, False)])
def test_a_step_stopped_on_stagnation_is_timed_by_its_settled_iterations(tiny, residual,
                                                                          settled, grown):
    # femshell.solve.path.indent's step rule: a step whose Newton stopped on round-off stagnation
    # (residual above rtol) counts the iterations until its residual stayed below
    # rtol_stagnation (tau = 944: 1 of 8); a step converged to rtol counts all of them.
    model, constraints, x_p = tiny
    inner = BranchFollower(model, constraints, x_p)

    class Reporting:
        def solve(self, cons, guess, **options):
            x, _, _, energy, _, _ = inner.solve(cons, guess, **options)
            return x, 12, residual, energy, settled

        def after_step(self, cons, delta, x):
            return inner.after_step(cons, delta, x)

    class FirstStep(Exception):
        """Ends the path after its first step: only that step's record is asserted."""

    records = []

    def first_step(record, x):
        records.append(record)
        raise FirstStep

    with pytest.raises(FirstStep):
        indent(model, constraints, x_p, [1.0], initial_step=0.25, rtol=1e-11,
               follower=Reporting(), on_step=first_step)
    assert records[0]["delta"] == 0.25
    assert records[0]["next_step"] == pytest.approx(0.375 if grown else 0.175)
    assert records[0]["settled_iterations"] == settled and records[0]["newton_iterations"] == 12


class _Quartic:
    """``E(y) = Σ y⁴ / 4``: Newton's step is ``-y / 3``, so it converges only linearly (the
    residual ``‖y³‖`` falls by ``(2/3)³`` per iteration): a slow slide with a steadily falling
    energy."""

    residual_scale = 1.0

    def energy(self, y):
        return 0.25 * float(np.sum(y ** 4))

    def gradient(self, y):
        return y ** 3

    def hessian(self, y):
        return sp.diags(3.0 * y ** 2).tocsr()


def test_slide_goes_on_past_max_iter_while_the_energy_falls():
    y0 = np.array([1.0, -0.8, 0.6])
    with pytest.raises(NewtonFailure):            # one chunk of 5 is not enough
        newton(_Quartic(), y0, max_iter=5)
    result = slide(_Quartic(), y0, max_iter=5)
    assert result.residual <= 1e-9
    # ‖y0³‖ (8/27)^k <= 1e-9 first at k = 18 (‖y0³‖ = 1.144), three chunks of 5 and one of 3
    k = int(np.ceil(np.log(np.linalg.norm(y0 ** 3) / 1e-9) / np.log(27 / 8)))
    assert result.iterations == len(result.history) - 1 == k == 18
    np.testing.assert_allclose(result.state, (2.0 / 3.0) ** k * y0, rtol=1e-12)
    with pytest.raises(NewtonFailure, match="12 iterations in all") as failure:
        slide(_Quartic(), y0, max_iter=5, max_total=12)
    assert len(failure.value.history) == 13


def test_a_slide_resumed_from_a_checkpoint_repeats_the_uninterrupted_one():
    # slide(on_chunk=...) hands out (y, done, start_energy) before each continued chunk; a slide
    # started there with done and start_energy makes the same iterations to the same state
    # (run.py keeps the last checkpoint in states/pending.npz: an interrupted 300-iteration
    # retry slide resumes where it was).  Also when it runs out of max_total: the same failure,
    # ``descended`` (the energy below the slide's start) either way.
    y0 = np.array([1.0, -0.8, 0.6])
    checkpoints = []
    full = slide(_Quartic(), y0, max_iter=5, on_chunk=lambda *c: checkpoints.append(c))
    assert [done for _, done, _ in checkpoints] == [5, 10, 15]
    assert all(e0 == _Quartic().energy(y0) for _, _, e0 in checkpoints)
    y, done, e0 = checkpoints[1]
    resumed = slide(_Quartic(), y, max_iter=5, done=done, start_energy=e0)
    assert resumed.iterations == full.iterations == 18
    np.testing.assert_array_equal(resumed.state, full.state)
    with pytest.raises(NewtonFailure, match="12 iterations in all") as cut:
        slide(_Quartic(), y0, max_iter=5, max_total=12)
    with pytest.raises(NewtonFailure, match="12 iterations in all") as cut_resumed:
        slide(_Quartic(), checkpoints[0][0], max_iter=5, max_total=12, done=5, start_energy=e0)
    np.testing.assert_array_equal(cut_resumed.value.state, cut.value.state)
    assert cut.value.descended and cut_resumed.value.descended


def test_a_retry_resumes_from_its_pending_record(tiny):
    # femshell.solve.path.indent's on_pending: after the capped first attempt failed, {retry, the
    # halved step}; during the retry, its slide's checkpoints.  Started with start["pending"] =
    # the last record, the path goes straight to the retry (no capped attempt again), to the same
    # depth, from the checkpoint's state, with the slide's count -- the steps of an uninterrupted
    # run follow.
    model, constraints, x_p = tiny
    inner = BranchFollower(model, constraints, x_p)

    class Follower:
        def __init__(self, fail_first, stop_in_retry):
            self.seen, self.fail_first, self.stop = [], fail_first, stop_in_retry

        def solve(self, cons, guess, retry=False, resume=None, on_chunk=None, **options):
            self.seen.append((options["max_iter"], retry, resume, guess))
            if self.fail_first and len(self.seen) == 1:
                raise NewtonFailure("as if not converged within the cap", guess, [])
            if retry and self.stop:
                on_chunk(guess, 7, -1.0)          # a slide's checkpoint, then interrupted
                raise _Interrupted
            return inner.solve(cons, guess, **options)

        def after_step(self, cons, delta, x, **kw):
            return inner.after_step(cons, delta, x)

    options = dict(initial_step=0.5, rtol=1e-11, max_iter=100)
    reference = indent(model, constraints, x_p, [0.5], follower=Follower(True, False), **options)
    pendings = []
    with pytest.raises(_Interrupted):
        indent(model, constraints, x_p, [0.5], follower=Follower(True, True),
               on_pending=pendings.append, **options)
    failed, checkpoint = pendings
    assert failed["delta"] == 0.0 and failed["step"] == 0.25 and failed["retry"]
    assert failed["state"] is None and failed["failed_attempts"] == 1
    assert checkpoint["target"] == 0.25 and checkpoint["done"] == 7
    assert checkpoint["start_energy"] == -1.0 and checkpoint["attempt_s"] >= 0.0
    for pending in (failed, checkpoint):
        follower = Follower(False, False)
        records = []
        saved = indent(model, constraints, x_p, [0.5], follower=follower,
                       start=dict(delta=0.0, state=x_p, step=0.5, pending=pending),
                       on_step=lambda r, x: records.append(r), **options)
        max_iter, retry, resume, guess = follower.seen[0]
        assert (max_iter, retry) == (100, True)          # the retry: no capped attempt first
        if pending is checkpoint:
            assert resume == dict(done=7, start_energy=-1.0)
            np.testing.assert_array_equal(guess, checkpoint["state"])
        else:
            assert resume is None
        assert [s for s, *_ in follower.seen[1:]] == [40]   # the next step capped again
        assert records[0]["delta"] == 0.25 and records[0]["failed_attempts"] == 1
        (r, x), = saved
        assert r["delta"] == reference[0][0]["delta"] == 0.5
        np.testing.assert_allclose(x, reference[0][1], rtol=0, atol=1e-12 * np.abs(x).max())


class _Identity:
    """Constraints with nothing prescribed: the free unknowns are the state."""

    def restrict(self, x):
        return x

    def expand(self, y):
        return y


@pytest.mark.parametrize("stop_at", [(1, 10), (2, 5)])
def test_a_kicks_slide_resumes_from_its_checkpoint(monkeypatch, stop_at):
    # BranchFollower.after_step(on_chunk=, resume=): a kick's slide off a saddle (it may run
    # for an hour on a paper scene) hands out checkpoints -- the slide's state, the saddle it
    # started from, the kicks so far -- and after_step(resume=checkpoint) goes on there: the same
    # kicks, iterations, state and columns as without the interruption.  On a toy: the energy
    # sum(y^4)/4 (slides of ~17 iterations in chunks of 5), the stability check scripted -- the
    # step's state and the first kick's minimum are saddles, the second kick's is a minimum.
    problem = _Quartic()
    monkeypatch.setattr(wrinkling.follow, "EquilibriumProblem", lambda model, cons: problem)
    monkeypatch.setattr(wrinkling.follow, "wave_number", lambda *a, **k: 7)

    def kick(model, cons, x, kind, amplitude, seed=0, radii=None, mode=None):
        dx = amplitude * np.random.default_rng(seed).uniform(-1.0, 1.0, 3)
        return dx, dict(kind=kind, wave_number=7, amplitude=amplitude)
    monkeypatch.setattr(wrinkling.follow, "imperfection", kick)
    x0 = np.array([0.01, 0.0, -0.02])
    checked, saddles = [], [x0]

    def follower(first_pass=False):
        f = BranchFollower.__new__(BranchFollower)
        f.__dict__.update(model=None, axisymmetric=False, max_kicks=3, imperfection="random",
                          amplitude=1.0, seed=0, radii=None, newton_options={}, _tangent={})

        def check(cons, x):
            checked.append(x)
            saddle = (len(checked) <= 2 if first_pass
                      else any(np.array_equal(x, s) for s in saddles))
            return dict(negative_eigenvalues=int(saddle), asymmetry=1.0,
                        branch="left axisymmetric")
        f._check = check
        f._neutral = lambda cons, x, rec: False
        f._slide_options = lambda: dict(max_iter=5, rtol=1e-9)
        return f

    checkpoints = []
    x_ref, out_ref = follower(first_pass=True).after_step(
        _Identity(), 1.0, x0, on_chunk=checkpoints.append)
    saddles.append(checked[1])                    # the first kick's minimum: a saddle
    assert out_ref["kicks"] == 2 and out_ref["minimum"] and out_ref["perturbed"]
    assert [c["kicks"] for c in checkpoints].count(1) >= 2 <= [c["kicks"] for c in
                                                                checkpoints].count(2)
    assert all(c["kept_state"] is None for c in checkpoints if c["kicks"] == 1)
    assert all(np.array_equal(c["kept_state"], saddles[1]) for c in checkpoints
               if c["kicks"] == 2)

    def stop(c):
        if (c["kicks"], c["done"]) == stop_at:
            raise _Interrupted(c)
    with pytest.raises(_Interrupted) as cut:
        follower().after_step(_Identity(), 1.0, x0, on_chunk=stop)
    record, = cut.value.args
    resumed_checkpoints = []
    x, out = follower().after_step(_Identity(), 1.0, x0, resume=record,
                                   on_chunk=resumed_checkpoints.append)
    np.testing.assert_array_equal(x, x_ref)
    assert out == out_ref
    assert [(c["kicks"], c["done"]) for c in resumed_checkpoints] == [
        (c["kicks"], c["done"]) for c in checkpoints][-len(resumed_checkpoints):]


def test_indent_resumes_a_saddles_escape_without_solving_the_step_again(tiny):
    # femshell.solve.path.indent: a checkpoint of the follower's escape from a converged step's
    # saddle goes to on_pending with the step's own state and Newton numbers; with start["pending"] =
    # that record the path does not solve the step again but hands the escape its checkpoint,
    # and the step's record carries the numbers of the solve before the interruption.
    model, constraints, x_p = tiny
    inner = BranchFollower(model, constraints, x_p)

    class Follower:
        def __init__(self, stop):
            self.solved, self.resumed, self.stop = [], [], stop

        def solve(self, cons, guess, **options):
            out = inner.solve(cons, guess, **options)
            self.solved.append(out)
            return out

        def after_step(self, cons, delta, x, resume=None, on_chunk=None):
            self.resumed.append(resume)
            if self.stop:
                on_chunk(dict(state=0.5 * x, kept_state=None, kicks=1, done=100,
                              start_energy=-1.0, energy=-0.5, saddle_energy=-0.5, extra=0,
                              imperfection=dict(kind="random", wave_number=7)))
                raise _Interrupted
            x_kept, out = inner.after_step(cons, delta, x)
            return x_kept, dict(out, extra_iterations=123 if resume else 0)

    options = dict(initial_step=0.5, rtol=1e-11, max_iter=100)
    pendings, first = [], Follower(stop=True)
    with pytest.raises(_Interrupted):
        indent(model, constraints, x_p, [0.5], follower=first, on_pending=pendings.append,
               **options)
    pending, = pendings
    (x_step, iterations, residual, energy, settled, stop_reason), = first.solved
    assert pending["target"] == 0.5 and pending["delta"] == 0.0 and not pending["retry"]
    np.testing.assert_array_equal(pending["step_state"], x_step)
    np.testing.assert_array_equal(pending["state"], 0.5 * x_step)
    assert pending["kept_state"] is None and pending["escape"]["kicks"] == 1
    assert pending["escape"]["newton"] == dict(iterations=iterations, residual=residual,
                                               energy=energy, settled=settled,
                                               stop_reason=stop_reason)
    again, records = Follower(stop=False), []
    saved = indent(model, constraints, x_p, [0.5], follower=again, on_step=lambda r, x:
                   records.append(r), start=dict(delta=0.0, state=x_p, step=0.5,
                                                 pending=pending), **options)
    assert again.solved == []                      # the step was not solved again
    resume, = again.resumed
    assert resume["done"] == 100 and resume["kicks"] == 1
    np.testing.assert_array_equal(resume["state"], 0.5 * x_step)
    (r, x), = saved
    assert r["delta"] == 0.5 and r["newton_iterations"] == iterations + 123
    assert r["residual"] == residual and r["settled_iterations"] == settled
    assert r["stop_reason"] == stop_reason == "converged"
    np.testing.assert_array_equal(x, x_step)


def test_slide_stops_when_a_chunk_made_no_progress(monkeypatch):
    calls = []

    def stuck(problem, y, max_iter, **options):   # energy and residual flat: a round-off crawl
        calls.append(max_iter)
        history = [dict(iteration=k, residual=1e-5, energy=-1.0) for k in range(max_iter + 1)]
        raise NewtonFailure(f"newton: no convergence in {max_iter} iterations", y, history)
    monkeypatch.setattr(wrinkling.follow, "newton", stuck)
    with pytest.raises(NewtonFailure, match="no progress in the last chunk"):
        slide(None, np.zeros(3), max_iter=10)
    assert calls == [10]


def test_follower_rejects_unknown_imperfection(tiny):
    model, constraints, x_p = tiny
    with pytest.raises(ValueError, match="imperfection"):
        BranchFollower(model, constraints, x_p, imperfection="dent")


SCENE = """
name = "follow-tau60"
[shell]
tau = 60.0
cap_radius = 6.0
[indenter]
kind = "point"
depths = [3.0, 4.0]
[mesh]
m_max = 24
[solver]
initial_step = 1.0
max_step = 1.5
[wrinkling]
follow = true
onset_tol = 1e-2
"""


@pytest.mark.slow
def test_scene_follows_the_shell_past_the_threshold(tmp_path):
    # The scene asks about wrinkles, so the mesh has the near-threshold band; 1D NT for this cap
    # (near_threshold_onset(60, 0.3, cap_radius=6)): 3.6358, m_c = 10 (the measured onset:
    # docs/history/wrinkling.md).  Tolerances: the 1 % and +-1.
    from femshell.run import build_model, run_scene
    from femshell.io.scene import parse_scene
    import tomllib

    scene = parse_scene(tomllib.loads(SCENE))
    summary = run_scene(scene, tmp_path / "run")
    onset = summary["onset"]
    assert onset["located"] and onset["negative"] == 2
    assert onset["delta_c"] == pytest.approx(3.6358, rel=0.01)
    assert abs(onset["m_c"] - 10) <= 1
    rows = list(csv.DictReader((tmp_path / "run" / "steps.csv").open()))
    indent_rows = [r for r in rows if r["stage"] == "indent"]
    switched = [r for r in indent_rows if r["perturbed"] == "True"]
    assert len(switched) == 1
    assert float(switched[0]["delta"]) == onset["mode_delta"]        # left just past delta_c
    assert float(switched[0]["energy_drop"]) > 0
    after = [r for r in indent_rows if float(r["delta"]) >= onset["mode_delta"]]
    assert all(r["branch"] == "left axisymmetric" and r["minimum"] == "True" for r in after)
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["wrinkling"]["follow"]
    # the wrinkled state at delta = 4 against the axisymmetric equilibrium there (plain Newton
    # from the tangent predictor of the stable delta = 3 state): lower energy
    _, model, constraints, _ = build_model(scene)
    state = lambda r: np.load(tmp_path / "run" / "states" / f"step_{int(r['step']):05d}.npz")
    x_p = state([r for r in rows if r["stage"] == "pressurize"][-1])["state"]
    r3, r4 = [next(r for r in indent_rows if float(r["delta"]) == d) for d in (3.0, 4.0)]
    dofs, s = indenter_dofs(model)
    cons = constraints.with_prescribed(dofs, x_p[dofs] - 4.0 * s[dofs])
    x_axi, _, _ = axisymmetric_newton(model, cons, tangent_predictor(model, cons,
                                                                     state(r3)["state"]))
    from femshell.fem.model import EquilibriumProblem

    e_axi = EquilibriumProblem(model, cons).energy(cons.restrict(x_axi))
    assert float(r4["energy"]) < e_axi
