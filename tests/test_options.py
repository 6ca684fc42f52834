"""femshell.options: the tuning rules' defaults are the solvers' constants, and an option out of
its range is refused on construction with a message naming the field, the value and the rule."""

import dataclasses

import numpy as np
import pytest

from femshell.options import NewtonOptions, OptionsError, StepControl


def test_newton_defaults_are_the_solvers_constants():
    from femshell.solve import newton as newton_module

    o = NewtonOptions()
    assert (o.rtol, o.stol, o.rtol_stagnation, o.max_iter) == (1e-9, 1e-12, 1e-6, 50)
    assert (o.neutral_stop_after, o.neutral_try_above, o.neutral_step_gain) == (10, 10.0, 0.5)
    assert (o.noise_ceiling, o.flat_steps_stop, o.round_off_eps) == (100.0, 3, 1e3)
    assert (o.mu0, o.mu_min, o.mu_max, o.shift_raise, o.shift_lower) == (
        1e-4, 1e-8, 1e8, 10.0, 10.0)
    assert (o.armijo, o.min_alpha) == (1e-4, 2.0 ** -20)
    assert (o.shift_rule, o.reuse) == (None, None)        # the environment's
    assert (o.krylov_rtol, o.max_krylov, o.krylov_check) == (1e-6, 3, 10.0)
    # the energy round-off is the same float as the constant it replaces, 1e3 eps
    assert o.energy_round_off == 1e3 * np.finfo(float).eps == newton_module.ENERGY_ROUND_OFF
    assert newton_module.RTOL_STAGNATION == o.rtol_stagnation
    assert newton_module.NEUTRAL_STOP_AFTER == o.neutral_stop_after
    assert newton_module.NOISE_CEILING == o.noise_ceiling


def test_step_control_defaults_are_the_path_constants():
    from femshell.solve import path

    c = StepControl()
    assert (c.initial_step, c.min_step, c.max_step) == (0.25, 1e-4, 1.0)
    assert (c.fast_iterations, c.slow_iterations, c.growth, c.shrink) == (4, 10, 1.5, 0.7)
    assert (c.failure_cut, c.sliver, c.switch_fraction, c.switch_floor) == (0.5, 0.5, 0.25, 0.1)
    assert c.first_attempt_max_iter == 40
    assert path.FAST_ITERATIONS == 4 and path.STEP_MAX_ITERATIONS == 40


def test_every_field_has_its_comment():
    # one comment per field, in the class body: the line above each field is a comment
    import inspect

    for cls in (NewtonOptions, StepControl):
        lines = inspect.getsource(cls).splitlines()
        for f in dataclasses.fields(cls):
            at = next(i for i, ln in enumerate(lines) if ln.strip().startswith(f"{f.name}:"))
            assert lines[at - 1].strip().startswith("#"), (cls.__name__, f.name)


@pytest.mark.parametrize("cls, change, words", [
    (NewtonOptions, dict(rtol=0.0), ["NewtonOptions.rtol = 0.0", "> 0"]),
    (NewtonOptions, dict(max_iter=-1), ["NewtonOptions.max_iter = -1", ">= 0"]),
    (NewtonOptions, dict(shift_rule="tenfold"), ["shift_rule = 'tenfold'", "'decade', 'ser'"]),
    (NewtonOptions, dict(armijo=1.0), ["armijo = 1.0", "(0, 1)"]),
    (NewtonOptions, dict(mu0=1e9), ["mu0 = 1000000000.0", "[mu_min, mu_max]"]),
    (NewtonOptions, dict(noise_ceiling=0.5), ["noise_ceiling = 0.5", ">= 1"]),
    (NewtonOptions, dict(shift_raise=1.0), ["shift_raise = 1.0", "> 1"]),
    (NewtonOptions, dict(flat_steps_stop=0), ["flat_steps_stop = 0", ">= 1"]),
    (NewtonOptions, dict(neutral_step_gain=1.5), ["neutral_step_gain = 1.5", "(0, 1]"]),
    (StepControl, dict(min_step=0.5), ["StepControl.min_step = 0.5", "initial_step = 0.25"]),
    (StepControl, dict(initial_step=-1.0), ["initial_step = -1.0", "> 0"]),
    (StepControl, dict(growth=0.9), ["growth = 0.9", ">= 1"]),
    (StepControl, dict(shrink=0.0), ["shrink = 0.0", "(0, 1]"]),
    (StepControl, dict(fast_iterations=11), ["slow_iterations = 10", "fast_iterations = 11"]),
    (StepControl, dict(failure_cut=1.0), ["failure_cut = 1.0", "(0, 1)"]),
    (StepControl, dict(first_attempt_max_iter=0), ["first_attempt_max_iter = 0", ">= 1"]),
])
def test_an_option_out_of_range_is_refused_by_name(cls, change, words):
    with pytest.raises(OptionsError) as err:
        cls(**change)
    for word in words:
        assert word in str(err.value)
    assert isinstance(err.value, ValueError)      # callers that caught ValueError still do


def test_options_are_frozen_and_replaced_by_keyword():
    o = NewtonOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.rtol = 1e-3
    assert dataclasses.replace(o, rtol=1e-10).rtol == 1e-10


def test_newton_takes_its_options_or_their_fields():
    from femshell.solve.newton import newton, newton_options

    assert newton_options(max_iter=7) == NewtonOptions(max_iter=7)
    assert newton_options(NewtonOptions(rtol=1e-3), max_iter=7) == NewtonOptions(rtol=1e-3,
                                                                               max_iter=7)
    with pytest.raises(TypeError, match="tolerance"):
        newton_options(tolerance=1e-3)

    class Bowl:
        residual_scale = 1.0

        def energy(self, y):
            return 0.5 * float(y @ y)

        def gradient(self, y):
            return y.copy()

        def hessian(self, y):
            import scipy.sparse as sp

            return sp.identity(y.size, format="csr")

    by_fields = newton(Bowl(), np.ones(3), rtol=1e-12)
    by_options = newton(Bowl(), np.ones(3), options=NewtonOptions(rtol=1e-12))
    assert by_fields.iterations == by_options.iterations == 1
    assert by_fields.stop_reason == "converged"
