"""Fuzzing scene parsing: never an unhandled exception, always a clear SceneError or a valid Scene."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from femshell.io.scene import SCHEMA, Scene, SceneError, parse_scene

scalars = st.one_of(
    st.none().map(lambda _: "auto"),
    st.booleans(),
    st.integers(-10, 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.floats(-10, 300), max_size=5),
)
keys = {section: list(table) + ["bogus"] for section, table in SCHEMA.items()}


@st.composite
def scenes(draw):
    raw = {}
    if draw(st.booleans()):
        raw["name"] = draw(scalars)
    for section in ("shell", "indenter", "mesh", "solver", "outputs"):
        if draw(st.booleans()):
            chosen = draw(st.lists(st.sampled_from(keys[section]), max_size=6, unique=True))
            raw[section] = {k: draw(scalars) for k in chosen}
    if draw(st.integers(0, 9)) == 0:
        raw["shell"] = draw(scalars)  # a section that is not a table
    return raw


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_parse_never_crashes(raw):
    try:
        scene = parse_scene(raw)
    except SceneError as err:
        assert str(err)  # a message, naming something
        return
    assert isinstance(scene, Scene)
    assert 0 < scene.shell.tau and 0 <= scene.shell.nu < 0.5 and scene.shell.cap_radius > 0
    assert all(math.isfinite(d) and d > 0 for d in scene.indenter.depths)


@settings(max_examples=100, deadline=None)
@given(tau=st.floats(1e-3, 1e5), nu=st.floats(0, 0.4999), cap=st.floats(0.5, 500),
       depths=st.lists(st.floats(0.01, 200), min_size=1, max_size=6, unique=True))
def test_valid_dimensionless_scenes_parse(tau, nu, cap, depths):
    raw = {"shell": {"tau": tau, "nu": nu, "cap_radius": cap},
           "indenter": {"kind": "point", "depths": sorted(depths)}}
    scene = parse_scene(raw)
    assert scene.indenter.depths == tuple(sorted(depths))
