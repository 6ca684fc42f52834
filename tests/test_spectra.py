"""spectra.npz: the rings' azimuthal power of W - <W> and of the MPS per saved depth.

A tiny cap (tau = 40, radius 5, level -2, point) indented to two depths below its onset (the 1D
NT onset of tau = 40 caps is near delta = 4, examples/onset_small_cap.py), so every state is
axisymmetric up to the mesh's imprint: on the polar layout (rotation order 8) the largest power
of W - <W> below m_max sits at a multiple of 8; on the graded layout (no rotation of order
<= m_max) it is round-off.
"""

import shutil

import numpy as np
import pytest

from femshell.io.figures import figures_for_run
from femshell.io.scene import parse_scene
from femshell.io.spectra import SPECTRA_FILE, read_spectra, write_spectra
from femshell.run import run_scene

M_MAX = 24


def _scene(layout, depths=(1.0, 2.0)):
    return parse_scene({
        "name": f"spectra-{layout}",
        "shell": {"tau": 40.0, "cap_radius": 5.0},
        "indenter": {"kind": "point", "depths": list(depths)},
        "mesh": {"m_max": M_MAX, "level": -2, "layout": layout},
        "solver": {"initial_step": 1.0},
        "outputs": {"wrinkles": True},
    })


@pytest.fixture(scope="module")
def polar_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("polar")
    run_scene(_scene("polar"), out)
    return out


def test_each_saved_depth_has_both_spectra_on_the_counting_rings(polar_run):
    spectra = read_spectra(polar_run / SPECTRA_FILE)
    assert [float(s["delta"]) for s in spectra] == [1.0, 2.0]
    for s in spectra:
        assert s["mps_power"].shape == (80, M_MAX + 1) == s["w_power"].shape
        assert np.all(s["mps_power"][:, 0] < 1e-20)  # the ring mean is removed
        assert np.all(np.diff(s["mps_rho"]) > 0)


def test_the_spectra_figure_is_drawn_from_spectra_npz_alone(polar_run, tmp_path):
    shutil.copyfile(polar_run / SPECTRA_FILE, tmp_path / SPECTRA_FILE)
    written = figures_for_run(tmp_path)
    assert [p.name for p in written] == ["ring_spectra.png"]
    assert written[0].stat().st_size > 0


def test_the_polar_imprint_sits_at_multiples_of_its_rotation_order(polar_run):
    s = read_spectra(polar_run / SPECTRA_FILE)[-1]
    rings = s["w_vertices"] >= 32  # rings that resolve m = 8 and 16 (NaN beyond n / 2)
    band = np.nan_to_num(s["w_power"][rings, 1:], nan=0.0)
    loudest = 1 + band.argmax(axis=1)
    assert rings.sum() >= 60
    assert np.all(loudest % 8 == 0), loudest
    # an imprint far above round-off (measured 1e-12 ... 1e-6 over the rings)
    assert np.all(band.max(axis=1) > 1e-16)


def test_the_graded_mesh_has_no_imprint_below_m_max(tmp_path):
    run_scene(_scene("graded", depths=[2.0]), tmp_path)
    s = read_spectra(tmp_path / SPECTRA_FILE)[-1]
    band = np.nan_to_num(s["w_power"][:, 1:], nan=0.0)
    # round-off of W ~ 1: |c_m|^2 ~ (1e-15)^2; the polar imprint of the same cap is ~1e-10
    assert band.max() < 1e-24


def test_a_depth_written_again_replaces_the_old_one(tmp_path):
    entry = {"delta": np.float64(1.0), "w_rho": np.ones(2), "w_vertices": np.array([8, 8]),
             "w_power": np.zeros((2, 3)), "mps_rho": np.ones(2), "mps_power": np.zeros((2, 3))}
    again = dict(entry, mps_power=np.ones((2, 3)))
    later = dict(entry, delta=np.float64(0.5))
    write_spectra(tmp_path / SPECTRA_FILE, [entry, again, later])
    read = read_spectra(tmp_path / SPECTRA_FILE)
    assert [float(s["delta"]) for s in read] == [0.5, 1.0]
    assert np.all(read[1]["mps_power"] == 1.0)
