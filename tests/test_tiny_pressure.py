"""Zero and tiny pressures: p = 0 is refused with the reason; tau < 1 runs and matches 1D.

At ``p = 0`` the capillary length ``l_p = (p R^3 / E t)^(1/2)`` that every dimensionless length
is measured in vanishes, so neither form of ``[shell]`` can describe an unpressurized shell.

At ``tau < 1`` bending dominates the pressure: the bending length ``l_b = (B R^2 / E t)^(1/4)``
is ``l_p / tau^(1/2)`` (since ``l_p^2 / l_b^2 = tau``), 1.41 l_p at tau = 0.5, so a cap of radius
10 l_p is 7 bending lengths wide and its clamped edge hardly reaches the pole.
"""

import csv

import pytest

from femshell.reference.axisym import indentation_path
from femshell.run import run_scene
from femshell.io.scene import SceneError, parse_scene

PAPER = dict(E=7e9, nu=0.3, R=1.0, t=5e-5, L=0.8)
TAU, NU, CAP = 0.5, 0.3, 10.0
DEPTHS = (0.1, 0.2)


@pytest.mark.parametrize("shell, key", [(dict(PAPER, pressure=0.0), "[shell] pressure"),
                                        (dict(tau=0.0, cap_radius=5.0), "[shell] tau")])
def test_zero_pressure_refused(shell, key):
    with pytest.raises(SceneError) as err:
        parse_scene({"shell": shell})
    message = str(err.value)
    assert key in message and "out of range" in message.lower()
    assert "> 0" in message or "(0, 1e6]" in message


def test_zero_pressure_message_says_why():
    with pytest.raises(SceneError, match="l_p"):
        parse_scene({"shell": dict(PAPER, pressure=0.0)})


@pytest.fixture(scope="module")
def reference():
    """1D axisymmetric forces at DEPTHS on the same clamped cap (converged to ~1e-9)."""
    return {s.delta: s.force for s in indentation_path((0.0,) + DEPTHS, TAU, NU, CAP)[1:]}


def _scene(level):
    return parse_scene({
        "name": f"tau0.5-level{level}",
        "shell": {"tau": TAU, "nu": NU, "cap_radius": CAP},
        "indenter": {"kind": "point", "depths": list(DEPTHS)},
        "mesh": {"level": level},
        "solver": {"initial_step": 0.05, "max_step": 0.05},
    })


def _forces(scene, out):
    run_scene(scene, out)
    with open(out / "steps.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["stage"] == "indent" and r["saved"] == "True"]
    return {float(r["delta"]): float(r["force"]) for r in rows}


def test_tau_below_one_matches_1d(tmp_path, monkeypatch, reference):
    monkeypatch.setenv("FEMSHELL_MESH_CACHE", str(tmp_path / "mesh-cache"))
    # the 1D reference: a stiffer-than-linear, positive force (sanity of the reference itself)
    assert 0 < reference[0.1] < reference[0.2]
    errors = {}
    for level in (-2, -1):  # 1072 and 2928 triangles (m_max auto = 24)
        forces = _forces(_scene(level), tmp_path / f"level{level}")
        assert sorted(forces) == list(DEPTHS)
        errors[level] = max(abs(forces[d] / reference[d] - 1) for d in DEPTHS)
    # measured: 2.2e-2 at level -2, 8.6e-3 at level -1 (then 2.4e-3 at level 0, 10.9k
    # triangles): the modified-Morley force converges to the 1D force at about second order
    assert errors[-1] < 1.2e-2
    assert errors[-1] < errors[-2] / 2
