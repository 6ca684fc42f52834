"""femshell.solve.path.next_step: the indentation step length after a converged step, from what
the step cost -- the rule alone, without a shell."""

import pytest

from femshell.options import StepControl
from femshell.solve.path import next_step, step_control

C = StepControl()


@pytest.mark.parametrize("iterations, expected", [
    (1, 1.5 * 0.2), (4, 1.5 * 0.2),     # fast (<= fast_iterations = 4): 1.5x
    (5, 0.2), (10, 0.2),            # neither: the same step
    (11, 0.7 * 0.2), (40, 0.7 * 0.2),   # slow (> slow_iterations = 10): 0.7x
])
def test_fast_steps_grow_slow_ones_shrink(iterations, expected):
    assert next_step(0.2, 0.2, iterations, iterations, True, False, C) == expected


def test_growth_is_capped_by_max_step_and_shrinking_by_min_step():
    assert next_step(0.9, 0.9, 2, 2, True, False, C) == 1.0
    assert next_step(1e-4, 1e-4, 30, 30, True, False, C) == 1e-4
    control = StepControl(max_step=2.0, growth=2.0, fast_iterations=6, slow_iterations=20,
                          shrink=0.5)
    assert next_step(0.5, 0.5, 6, 6, True, False, control) == 1.0
    assert next_step(0.5, 0.5, 21, 21, True, False, control) == 0.25


def test_a_step_stopped_on_stagnation_is_timed_by_its_settled_iterations():
    # converged (to rtol): all 12 iterations count, slow; stopped on round-off stagnation:
    # the one until the residual stayed below rtol_stagnation, fast
    assert next_step(0.25, 0.25, 12, 1, True, False, C) == 0.7 * 0.25
    assert next_step(0.25, 0.25, 12, 1, False, False, C) == 1.5 * 0.25


def test_a_step_cut_short_by_a_target_keeps_the_planned_step():
    # the step to the target was 0.05 of a planned 0.4: the next one is not based on 0.05
    assert next_step(0.05, 0.4, 3, 3, True, True, C) == 0.4
    assert next_step(0.3, 0.25, 3, 3, True, True, C) == pytest.approx(0.45)


def test_after_a_branch_switch_the_steps_are_short():
    # a quarter of the depth the follower went back, within [0.1, 1] x initial_step
    assert next_step(0.2, 0.5, 3, 3, True, False, C, switched_back=0.4) == 0.1
    assert next_step(0.2, 0.5, 3, 3, True, False, C, switched_back=0.01) == 0.1 * 0.25
    assert next_step(0.2, 0.5, 3, 3, True, False, C, switched_back=4.0) == 0.25


def test_the_rule_is_the_one_indent_had():
    # the literals it replaces: 1.5x after <= 4, 0.7x after > 10, the min/max clamps, the
    # switch rule max(min(h0, max(0.25 d, 0.1 h0)), h_min)
    def old(taken, step, cost, on_target, h0=0.25, h_min=1e-4, h_max=1.0, back=None):
        grown, slow = cost <= 4, cost > 10
        new = min(h_max, 1.5 * taken) if grown else (0.7 * taken if slow else taken)
        step = max(new if not on_target else max(step, new), h_min)
        if back is not None:
            step = max(min(h0, max(0.25 * back, 0.1 * h0)), h_min)
        return step

    for taken in (1e-4, 0.013, 0.25, 0.7, 1.3):
        for step in (taken, 2 * taken):
            for cost in range(0, 15):
                for on_target in (False, True):
                    for back in (None, 0.05, 0.3):
                        assert next_step(taken, step, cost, cost, True, on_target, C,
                                         switched_back=back) == old(taken, step, cost,
                                                                    on_target, back=back)


def test_indent_step_lengths_replace_the_controls():
    assert step_control() is step_control(None) == C
    assert step_control(C, initial_step=0.5, max_step=2) == StepControl(initial_step=0.5,
                                                                        max_step=2.0)
