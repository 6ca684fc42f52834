"""FollowOptions: the follower's tuning rules in one frozen dataclass, validated on
construction, with today's defaults; the [wrinkling] keys a user may set map onto it."""

import dataclasses

import pytest

from femshell.io.scene import SCHEMA, SceneError, Wrinkling, parse_scene
from femshell.options import FOLLOW_DEFAULTS, FollowOptions, OptionsError

#: the [wrinkling] keys that are FollowOptions fields of the same name
FOLLOW_KEYS = ("max_kicks", "slide_max_iterations", "asymmetry_tol", "neutral_eigenvalue",
               "pair_tol")


def test_defaults_are_the_followers_constants():
    from femshell.wrinkling import ASYMMETRY_TOL, NEUTRAL_EIGENVALUE, SLIDE_MAX_ITERATIONS

    o = FollowOptions()
    assert o == FOLLOW_DEFAULTS
    assert (o.asymmetry_tol, o.neutral_eigenvalue, o.slide_max_iterations) == (1e-8, 1e-10, 300)
    assert (ASYMMETRY_TOL, NEUTRAL_EIGENVALUE, SLIDE_MAX_ITERATIONS) == (1e-8, 1e-10, 300)
    assert (o.eigenpairs, o.rtol, o.pair_tol, o.onset_tol, o.max_kicks) == (4, 1e-9, 1e-7,
                                                                             1e-3, 3)
    assert (o.slide_chunk, o.switch_amplitudes, o.slaving) == (100, (1.0, 3.0), 2.0)
    assert (o.step_max_iter, o.bisection_max_iter, o.plain_failures) == (10, 20, 2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.asymmetry_tol = 1.0


@pytest.mark.parametrize("field, value, rule", [
    ("asymmetry_tol", 0.0, "positive"), ("neutral_eigenvalue", -1e-10, "positive"),
    ("slide_max_iterations", 0, ">= 1"), ("eigenpairs", 1, "cos / sin pair"),
    ("max_kicks", -1, ">= 0"), ("pair_tol", 2.0, "< 1"), ("slide_residual_drop", 1.0, "(0, 1)"),
    ("switch_amplitudes", (), "non-empty"), ("divergence_factor", 1.0, "> 1"),
])
def test_an_option_out_of_range_names_field_value_and_rule(field, value, rule):
    with pytest.raises(OptionsError, match=rf"FollowOptions\.{field} = .*must be") as err:
        FollowOptions(**{field: value})
    assert repr(value) in str(err.value) and rule in str(err.value)


def test_scene_keys_default_to_the_options_defaults():
    w = Wrinkling()
    for key in FOLLOW_KEYS:
        assert getattr(w, key) == getattr(FOLLOW_DEFAULTS, key) == SCHEMA["wrinkling"][key].default
    assert w.onset_tol == FOLLOW_DEFAULTS.onset_tol
    assert set(SCHEMA["wrinkling"]) == {f.name for f in dataclasses.fields(Wrinkling)}


def _scene(**wrinkling):
    return {"name": "x", "shell": {"tau": 60.0, "cap_radius": 6.0},
            "indenter": {"kind": "point", "depths": [1.0]},
            "wrinkling": dict(follow=True, **wrinkling)}


def test_scene_sets_the_follower_options():
    w = parse_scene(_scene(slide_max_iterations=50, asymmetry_tol=1e-9, neutral_eigenvalue=1e-11,
                           pair_tol=1e-6)).wrinkling
    assert (w.slide_max_iterations, w.asymmetry_tol, w.neutral_eigenvalue, w.pair_tol) == \
        (50, 1e-9, 1e-11, 1e-6)
    options = FollowOptions(**{key: getattr(w, key) for key in FOLLOW_KEYS})
    assert options.slide_max_iterations == 50 and options.pair_tol == 1e-6


@pytest.mark.parametrize("key, value", [("slide_max_iterations", 0), ("asymmetry_tol", 1.0),
                                        ("neutral_eigenvalue", 0.0), ("pair_tol", 0.5)])
def test_scene_rejects_follower_options_out_of_range(key, value):
    with pytest.raises(SceneError, match=rf"\[wrinkling\] {key}"):
        parse_scene(_scene(**{key: value}))


def test_the_runner_hands_the_scene_keys_to_the_follower():
    import numpy as np

    from femshell.run import _follower

    class Run:
        summary = {}

        def write_summary(self, **kw):
            self.summary = dict(self.summary, **kw)

    scene = parse_scene(_scene(slide_max_iterations=50, asymmetry_tol=1e-9, onset_tol=1e-4,
                               max_kicks=5))
    follower = _follower(scene, Run(), None, None, np.zeros(3), [])
    assert follower.options.slide_max_iterations == 50
    assert follower.options.asymmetry_tol == 1e-9
    assert (follower.tol, follower.max_kicks) == (1e-4, 5)
    assert follower.options.neutral_eigenvalue == FOLLOW_DEFAULTS.neutral_eigenvalue
