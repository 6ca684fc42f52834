"""Off-screen renders of a synthetic run: files, sizes, colours; clear errors otherwise."""

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from skfem import MeshTri  # noqa: E402

from femshell.io import render  # noqa: E402

from femshell.reference import theory  # noqa: E402
from femshell.io.export import VtkSeries  # noqa: E402

pytest.importorskip("pyvista")

TAU, CAP = 40.0, 5.0
SIZE = (480, 360)


def write_series(folder, deltas=(3.0, 6.0), compression=True):
    """A VTK series whose MPS is cos(m(rho) theta)-like and compressive in the wrinkled zone."""
    mesh = MeshTri.init_circle(5)
    p = mesh.p * CAP
    x, y = p
    rho, theta = np.hypot(x, y), np.arctan2(y, x)
    series = VtkSeries(folder, p, mesh.t)
    for delta in deltas:
        inner, outer = theory.wrinkled_zone(delta)
        band = np.where((rho > inner) & (rho < outer),
                        np.sin(np.pi * (rho - inner) / (outer - inner)) ** 2, 0.0)
        m = np.rint(theory.radial_wave_number(np.maximum(rho, 1e-3), TAU, delta))
        mps = 0.4 * (1 - band) - band * (0.5 + 0.45 * np.cos(m * theta))
        if not compression:
            mps = 0.4 + 0.1 * band * np.cos(m * theta)
        w = -delta * np.exp(-rho ** 2 / delta) + 0.5 * rho ** 2 * 0.9
        series.write_step(delta, {"W": w + 0.02 * delta * band * np.cos(m * theta), "mps": mps,
                                  "U": np.column_stack([x, y]) * 1e-2})
    (folder / "summary.json").write_text(json.dumps(
        {"parameters": {"tau": TAU, "nu": 0.3, "cap_radius": CAP}}))
    return folder


def _coloured_fraction(image):
    """Fraction of the picture's pixels with a saturated colour (not white, grey or black)."""
    hsv = mcolors.rgb_to_hsv(np.clip(image[..., :3], 0, 1))
    return np.mean((hsv[..., 1] > 0.35) & (hsv[..., 2] > 0.15))


def test_render_run_writes_one_png_per_step(tmp_path, can_render):
    run = write_series(tmp_path)
    written = render.render_run(run, window_size=SIZE)
    assert [p.name for p in written] == ["mps_00000.png", "mps_00001.png"]
    for path in written:
        assert path.parent == run / "renders" and path.exists()
        image = mpimg.imread(path)
        assert image.shape[:2] == (SIZE[1], SIZE[0])
        assert image[..., :3].std() > 0.05
        # the compressed annulus is in colour: well beyond the colour bar alone (~1 %)
        assert _coloured_fraction(image[:, : int(0.8 * SIZE[0])]) > 0.03


def test_tension_only_is_grey(tmp_path, can_render):
    run = write_series(tmp_path, deltas=(3.0,), compression=False)
    path, = render.render_run(run, out_dir=tmp_path / "out", window_size=SIZE, curvature=False)
    assert path.parent == tmp_path / "out"
    image = mpimg.imread(path)
    shell = image[:, : int(0.8 * SIZE[0]), :3]
    assert shell.std() > 0.02  # the grey shell is drawn (shaded) ...
    assert _coloured_fraction(shell) < 0.002  # ... without colour: MPS >= 0 everywhere


def test_steps_and_fields(tmp_path, can_render):
    run = write_series(tmp_path)
    path, = render.render_run(run, field="W", steps=[-1], window_size=SIZE, warp=0.5)
    assert path.name == "W_00001.png"
    with pytest.raises(ValueError, match="no point field 'sigma_tt'.*'mps'"):
        render.render_run(run, field="sigma_tt", window_size=SIZE)
    with pytest.raises(ValueError, match="scalar field"):
        render.render_run(run, field="U", window_size=SIZE)


def test_missing_series(tmp_path):
    with pytest.raises(FileNotFoundError, match="vtk = true"):
        render.render_run(tmp_path)


def test_default_radius():
    assert render.default_radius(4.0) == pytest.approx(1.5 * 1.19013 * 2.0)
    assert render.default_radius(4.0, cap_radius=2.0) == 2.0
    assert render.default_radius(0.0, cap_radius=7.5) == 7.5
    with pytest.raises(ValueError, match="cap_radius"):
        render.default_radius(0.0)


def test_unavailable_rendering_says_how_to_fix(tmp_path, monkeypatch):
    write_series(tmp_path, deltas=(3.0,))

    def broken():
        raise RuntimeError("no OpenGL here")

    monkeypatch.setattr(render, "_checked", {})
    monkeypatch.setattr(render, "_pyvista", broken)
    with pytest.raises(RuntimeError, match="not possible here.*(xvfb|OSMesa)"):
        render.render_run(tmp_path)
    assert not (tmp_path / "renders").exists()
