"""Run every script in examples/ and check one number of each, as scikit-fem's tests do.

Each test imports its example from the examples/ folder (not a package), calls its ``run()``
and asserts one number against an independent reference, with the reason for its tolerance.
``test_every_example_is_tested`` keeps the list in step with the folder.
"""

import importlib.util
import pathlib
import sys

import numpy as np
import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def load_example(name):
    """The module of ``examples/<name>.py``, imported without running its ``__main__`` part."""
    spec = importlib.util.spec_from_file_location(f"examples_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_pressurize_and_indent():
    # reference: the converged 1D axisymmetric solver (femshell.indentation_path) on the same cap.
    # The coarse 2D mesh (level -2) is stiffer: measured +4.6e-3 at delta = 2, and the error
    # falls as h^2 (tests/test_indent_vs_1d.py), so it must be positive and below 1 %.
    result = load_example("pressurize_and_indent").run()
    assert result["delta"][-1] == 2.0
    error = result["force_2d"][-1] / result["force_1d"][-1] - 1
    assert 0 < error < 1e-2, error


def test_onset_small_cap():
    # reference: the 1D near-threshold analysis of this cap,
    # near_threshold_onset(40, 0.3, cap_radius=6): delta_c = 4.0844 (m_c = 9).  The 2D onset on
    # the example's level -1 band is early by 3.2 % (a coarse band softens the discrete modes),
    # so within 5 % of it.
    result = load_example("onset_small_cap").run()
    assert result["delta_c"] == pytest.approx(4.0844, rel=0.05), result["delta_c"]


def test_read_run_folder(tmp_path, monkeypatch):
    # reference: a second diagnostic of the same run.  The rings' m in wrinkles.csv is counted
    # on the minimum principal stress; steps.csv's wave_number is the dominant azimuthal wave
    # number of the deflection W (measured: both 11 at delta = 4.5).  A ring count may pick a
    # neighbouring harmonic where the stress pattern is weak, hence +-1.
    monkeypatch.setenv("FEMSHELL_MESH_CACHE", str(tmp_path / "mesh-cache"))
    example = load_example("read_run_folder")
    result = example.run(example.make_run(tmp_path))
    assert result["rho"].size > 0 and result["m_deflection"] > 0, result
    assert abs(np.median(result["m"]) - result["m_deflection"]) <= 1, result


def test_every_example_is_tested():
    scripts = {p.stem for p in EXAMPLES.glob("*.py")}
    tested = {name[len("test_"):] for name in globals() if name.startswith("test_")}
    assert scripts and scripts <= tested, sorted(scripts - tested)
