"""Figures from arrays and from a synthetic run folder: files, sizes, contents, theory curves."""

import csv
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from skfem import MeshTri  # noqa: E402

from femshell.io import figures  # noqa: E402

from femshell.reference import theory  # noqa: E402
from femshell.io.export import VtkSeries  # noqa: E402
from femshell.post.wrinkle_count import ring_angles  # noqa: E402

TAU, NU, CAP = 40.0, 0.3, 5.0
DELTAS = (3.0, 6.0)


def _wrinkle_rows(delta, wrinkled_too=True):
    """Rings across the cap; m from eqn:radialM inside the predicted zone."""
    inner, outer = theory.wrinkled_zone(delta)
    rho = np.linspace(0.2, 0.95 * CAP, 25)
    inside = (rho > inner) & (rho < outer) & wrinkled_too
    m = np.where(inside, np.rint(theory.radial_wave_number(rho, TAU, delta)), 0)
    return rho, m, inside


def write_run(folder, wrinkled=True, bool_words=False):
    """A small run folder: VTK series with a wrinkled MPS, wrinkles.csv, steps.csv, summary."""
    mesh = MeshTri.init_circle(4)
    p = mesh.p * CAP
    x, y = p
    rho, theta = np.hypot(x, y), np.arctan2(y, x)
    series = VtkSeries(folder, p, mesh.t)
    with open(folder / "wrinkles.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["delta", "rho", "m", "m_fft", "m_prominence", "m_err", "wrinkled"])
        for delta in DELTAS:
            inner, outer = theory.wrinkled_zone(delta)
            band = np.where((rho > inner) & (rho < outer),
                            np.sin(np.pi * (rho - inner) / (outer - inner)) ** 2, 0.0)
            m = np.rint(theory.radial_wave_number(np.maximum(rho, 1e-3), TAU, delta))
            mps = 0.4 * (1 - band) - band * (0.5 + 0.45 * np.cos(m * theta))
            series.write_step(delta, {"W": -delta * np.exp(-rho ** 2 / delta), "mps": mps,
                                      "U": np.column_stack([x, y]) * 1e-2})
            for r, mr, w in zip(*_wrinkle_rows(delta, wrinkled)):
                flag = str(bool(w)) if bool_words else int(w)
                writer.writerow([delta, r, int(mr), int(mr), int(mr), 0.5 * (mr > 0), flag])
    with open(folder / "steps.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["step", "stage", "delta", "force"])
        writer.writerow([0, "pressurize", 0.0, 123.0])
        for i, delta in enumerate(np.linspace(0.0, DELTAS[-1], 7)):
            writer.writerow([i + 1, "indent", delta, 3.0 * delta])
    (folder / "summary.json").write_text(json.dumps(
        {"parameters": {"tau": TAU, "nu": NU, "cap_radius": CAP}}))
    return folder


def _assert_png(path, width, height, min_std=0.05):
    image = mpimg.imread(path)
    assert image.shape[:2] == (height, width)
    assert image[..., :3].std() > min_std  # not blank


def _texts(fig):
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def test_figures_for_run_writes_every_figure(tmp_path):
    run = write_run(tmp_path, bool_words=True)
    written = figures.figures_for_run(run)
    names = [p.name for p in written]
    assert names == ["force_indentation.png", "wave_number_profiles.png",
                     "normalized_wave_number.png", "wave_number_scaling.png", "mps_rings.png"]
    for path in written:
        assert path.parent == run / "figures" and path.exists()
    for path in written[:4]:
        _assert_png(path, 960, 720)  # 6.4 x 4.8 in at 150 dpi
    _assert_png(written[4], 960, 840)  # four stacked rings: 6.4 x 5.6 in


def test_figures_for_run_skips_what_is_missing(tmp_path):
    assert figures.figures_for_run(tmp_path) == []
    (tmp_path / "steps.csv").write_text("step,stage,delta,force\n0,indent,0.0,0.0\n"
                                        "1,indent,1.0,2.0\n")
    written = figures.figures_for_run(tmp_path, out_dir=tmp_path / "out", dpi=50)
    assert [p.name for p in written] == ["force_indentation.png"]
    _assert_png(written[0], 320, 240)
    with pytest.raises(FileNotFoundError):
        figures.figures_for_run(tmp_path / "nowhere")


def test_run_without_wrinkles(tmp_path):
    run = write_run(tmp_path, wrinkled=False)
    names = [p.name for p in figures.figures_for_run(run)]
    # no scaling plot without wrinkles; the rest says so or shows the predicted zone
    assert names == ["force_indentation.png", "wave_number_profiles.png",
                     "normalized_wave_number.png", "mps_rings.png"]


def test_read_wrinkles_groups_by_delta(tmp_path):
    run = write_run(tmp_path, bool_words=True)
    data = figures.read_wrinkles(run / "wrinkles.csv")
    assert list(data) == list(DELTAS)
    for delta in DELTAS:
        rho, m, inside = _wrinkle_rows(delta)
        assert data[delta]["wrinkled"].dtype == bool
        np.testing.assert_array_equal(data[delta]["wrinkled"], inside)
        np.testing.assert_allclose(data[delta]["rho"], rho)
        np.testing.assert_array_equal(data[delta]["m"], m)


def test_empty_wrinkled_set_is_drawn_and_said():
    rho = np.linspace(0.5, 3.0, 10)
    empty = {5.0: {"rho": rho, "m": np.zeros(10), "wrinkled": np.zeros(10, dtype=bool)}}
    for fig in (figures.plot_wave_number_profiles(empty, TAU),
                figures.plot_wave_number_profiles({}, TAU),
                figures.plot_normalized({(TAU, 5.0): empty[5.0]}),
                figures.plot_normalized({}),
                figures.plot_wave_number_scaling(empty, TAU),
                figures.plot_force_indentation([], [])):
        texts = _texts(fig)
        assert any(t.startswith("no ") for t in texts), texts
        fig.canvas.draw()
        plt.close(fig)


def test_profiles_draw_eqn_radialM_dashed():
    rho, m, inside = _wrinkle_rows(6.0)
    fig = figures.plot_wave_number_profiles({6.0: {"rho": rho, "m": m, "wrinkled": inside}},
                                            TAU, m_nt=18)
    ax = fig.axes[0]
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--" and len(ln.get_xdata())]
    assert len(dashed) == 1
    r, mt = dashed[0].get_data()
    inner, outer = theory.wrinkled_zone(6.0)
    assert r[0] == pytest.approx(inner) and r[-1] == pytest.approx(outer)
    np.testing.assert_allclose(mt, theory.radial_wave_number(r, TAU, 6.0))
    nt = [ln for ln in ax.lines if ln.get_linestyle() == "-."]
    assert len(nt) == 1 and np.all(np.asarray(nt[0].get_ydata()) == 18)
    # only the wrinkled rings are plotted, as points
    points = [c for c in ax.containers]
    assert len(points) == 1
    np.testing.assert_allclose(points[0].lines[0].get_xdata(), rho[inside])
    plt.close(fig)


def test_normalized_points_fall_on_the_universal_curve():
    cases = {}
    for tau, delta in ((188.0, 5.0), (944.0, 5.0), (188.0, 15.0)):
        rho = np.linspace(0.3, 1.1, 9) * np.sqrt(delta)
        xi = rho / np.sqrt(delta)
        cases[(tau, delta)] = (rho, theory.universal_wave_number(xi, tau, delta))
    fig = figures.plot_normalized(cases, nu=NU)
    ax = fig.axes[0]
    markers = [ln for ln in ax.lines if ln.get_linestyle() == "None"]
    assert len(markers) == 3
    for line in markers:
        xi, y = line.get_data()
        np.testing.assert_allclose(y, theory.normalized_wave_number(xi, NU), rtol=1e-12)
    inset, = ax.child_axes  # the raw data
    assert len(inset.lines) == 3
    plt.close(fig)


def test_scaling_reads_edge_and_fixed_positions():
    tau = 188.0
    rows = {}
    for delta in (5.0, 15.0, 33.0):
        rho = np.linspace(0.2, 1.0, 41) * theory.ZONE_OUTER * np.sqrt(delta)
        rows[delta] = (rho, theory.universal_wave_number(rho / np.sqrt(delta), tau, delta))
    fig = figures.plot_wave_number_scaling(rows, tau, xi=0.6, rho=1.5)
    ax = fig.axes[0]
    edge, at_xi, at_rho = (ln for ln in ax.lines if ln.get_linestyle() == "None")
    deltas = np.array([5.0, 15.0, 33.0])
    np.testing.assert_allclose(edge.get_ydata(), theory.edge_wave_number(tau, deltas), rtol=0.01)
    np.testing.assert_allclose(at_xi.get_ydata(), theory.universal_wave_number(0.6, tau, deltas),
                               rtol=1e-3)
    xi = 1.5 / np.sqrt(deltas)
    np.testing.assert_allclose(at_rho.get_ydata(), theory.universal_wave_number(xi, tau, deltas),
                               rtol=1e-3)
    plt.close(fig)


def test_force_curve_leaves_out_pressurization(tmp_path):
    run = write_run(tmp_path)
    steps = figures.read_steps(run / "steps.csv")
    assert list(steps["stage"][:2]) == ["pressurize", "indent"]
    keep = steps["stage"] != "pressurize"
    fig = figures.plot_force_indentation(steps["delta"][keep], steps["force"][keep], tau=TAU,
                                         onset=2.5)
    d, f = fig.axes[0].lines[0].get_data()
    np.testing.assert_allclose(f, 3.0 * d)  # the pressurized row (force 123) is not there
    assert fig.axes[0].lines[1].get_xdata()[0] == 2.5
    plt.close(fig)
    with pytest.raises(ValueError, match="one shape"):
        figures.plot_force_indentation([1.0, 2.0], [1.0])


def test_mps_rings_one_panel_per_ring():
    theta = ring_angles(256)
    radii = np.array([1.0, 2.0, 3.0, 4.0])
    m = np.array([8, 12, 16, 20])
    values = -0.5 - 0.4 * np.cos(m[:, None] * theta[None, :])
    fig = figures.plot_mps_rings(theta, values, radii, counts=m, delta=5.0, tau=TAU)
    assert len(fig.axes) == 4
    titles = [ax.get_title(loc="right") for ax in fig.axes]
    assert titles[0].startswith(r"$\rho = 4$") and titles[0].endswith("$m = 20$")
    np.testing.assert_allclose(fig.axes[-1].lines[0].get_ydata(), values[0])  # innermost last
    assert fig.axes[0].lines[0].get_xdata()[-1] == pytest.approx(360.0 * 255 / 256)
    plt.close(fig)
    with pytest.raises(ValueError, match="n_rings, n_theta"):
        figures.plot_mps_rings(theta, values[:, :10], radii)
