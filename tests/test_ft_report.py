"""validation/ft_report.py on a synthetic run folder written in femshell's own formats.

The folder is written through :class:`femshell.io.rundir.RunDir` (steps.csv, summary.json) and
:class:`femshell.post.wrinkle_count.WrinkleCount` (wrinkles.csv), as ``femshell run`` writes them; its
wave numbers follow eqn:radialM exactly on some rings and are 30 % off on others, so the
report's errors and verdicts are known in advance.
"""

import json
import math

import numpy as np
import pytest

from femshell.reference import theory
from femshell.io.rundir import RunDir
from femshell.io.scene import parse_scene
from femshell.post.wrinkle_count import WrinkleCount

from conftest import validation_script, vertex_deflection_dofs

TAU, NU, CAP = 188.8, 0.3, 14.97


@pytest.fixture(scope="module")
def ft_report():
    return validation_script("ft_report")


def _count(rho, m, wrinkled):
    n = rho.size
    m_int = np.where(wrinkled, m, 0.0)
    return WrinkleCount(rho=rho, m=m_int, m_fft=m_int.copy(), m_prominence=m_int.copy(),
                        m_err=np.zeros(n), wrinkled=wrinkled.astype(bool),
                        level=-np.ones(n), amplitude=0.1 * np.ones(n))


def _rings(delta, n=12):
    inner, outer = theory.wrinkled_zone(delta)
    return np.linspace(1.05 * inner, 0.97 * outer, n)


def write_synthetic_run(folder, status="interrupted"):
    """tau = 188.8, depths 2, 5, 15, 33: delta = 2 unwrinkled, 5 exact, 15 with 30 % errors on
    every other curvature-dominated ring, 33 never reached (the run was interrupted)."""
    scene = parse_scene(dict(name="synthetic", shell=dict(tau=TAU, nu=NU, cap_radius=CAP),
                             indenter=dict(kind="point", depths=[2.0, 5.0, 15.0, 33.0]),
                             outputs=dict(wrinkles=True), wrinkling=dict(follow=True)))
    run = RunDir(folder, scene)
    run.write_summary(status="running", scene=scene.name,
                      parameters=dict(tau=TAU, nu=NU, cap_radius=CAP, indenter="point",
                                      punch_radius=0.0, depths=[2.0, 5.0, 15.0, 33.0]),
                      mesh=dict(triangles=1234, dofs=5678, m_max=24, sectors=256))
    run.add_step(dict(stage="pressurize", load=1.0, delta=0.0, force=0.0, energy=-1.0,
                      newton_iterations=4, residual=1e-12, wall_s=1.0))
    rows = []
    expected = {}
    for k, delta in enumerate([1.0, 2.0, 3.5, 5.0, 10.0, 15.0, 20.0]):
        saved = delta in (2.0, 5.0, 15.0)
        run.add_step(dict(stage="indent", load=1.0, delta=delta, force=delta, energy=-1.0 + k,
                          newton_iterations=5, residual=1e-12, wall_s=1.0, saved=saved,
                          negative_eigenvalues=0, branch="axisymmetric" if delta < 3
                          else "wrinkled", next_step=1.0,
                          **(dict(failed_attempts=2, failed_wall_s=30.0) if delta == 5.0
                             else {})))
        if not saved:
            continue
        rho = _rings(delta)
        m = theory.radial_wave_number(rho, TAU, delta)
        wrinkled = np.full(rho.size, delta > 3)
        off = np.zeros(rho.size, dtype=bool)
        if delta == 15.0:
            curv = np.nonzero(rho > theory.crossover_radius(delta))[0]
            off[curv[::2]] = True
            m = np.where(off, 1.3 * m, m)
        expected[delta] = (rho, off)
        rows += _count(rho, m, wrinkled).to_rows(delta=delta)
    import csv
    import io

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    run.write_text("wrinkles.csv", buf.getvalue())
    run.write_summary(status=status, onset=dict(delta_c=3.1, m_c=18, bracket=[3.09, 3.11]))
    return expected


def test_errors_and_verdicts_as_constructed(tmp_path, ft_report):
    expected = write_synthetic_run(tmp_path / "synthetic")
    report = ft_report.build_report([tmp_path / "synthetic"], tmp_path / "out", nt=False)
    (run,) = report["runs"]
    by_delta = {r["delta"]: r for r in run["results"]}
    assert sorted(by_delta) == [2.0, 5.0, 15.0]

    assert by_delta[2.0]["rings_wrinkled"] == 0
    assert by_delta[2.0]["verdict"] == "no wrinkled rings"

    exact = by_delta[5.0]
    assert exact["verdict"] == "PASS" and exact["target_case"]
    assert exact["rings_wrinkled"] == expected[5.0][0].size
    assert max(abs(g["error"]) for g in exact["rings"]) < 1e-12
    assert exact["curvature"]["max_abs"] < 1e-12
    assert exact["rho_bar"] == pytest.approx(0.513 * 5.0 ** 0.3)
    inner, outer = theory.wrinkled_zone(5.0)
    assert exact["theory_zone"] == pytest.approx([inner, outer])
    assert exact["zone"] == pytest.approx([expected[5.0][0][0], expected[5.0][0][-1]])
    # the collapse of exact eqn:radialM data differs from the pure-curvature law only by K_tens
    assert abs(exact["normalized_curvature"]["median"]) < 0.15

    off = by_delta[15.0]
    rho, wrong = expected[15.0]
    assert off["verdict"] == "FAIL" and off["target_case"]
    errors = np.array([g["error"] for g in off["rings"]])
    np.testing.assert_allclose(errors[wrong], 0.3, rtol=1e-12)
    np.testing.assert_allclose(errors[~wrong], 0.0, atol=1e-12)
    curv = rho > theory.crossover_radius(15.0)
    c = off["curvature"]
    assert c["n"] == curv.sum()
    assert c["max_abs"] == pytest.approx(0.3)
    assert c["median_abs"] == pytest.approx(np.median(np.where(wrong[curv], 0.3, 0.0)))
    assert c["within"] == pytest.approx(np.mean(~wrong[curv]))
    assert all(g["region"] == ("curvature" if r > off["rho_bar"] else "tension")
               for g, r in zip(off["rings"], rho))


def test_partial_and_missing_cases_are_said_plainly(tmp_path, ft_report):
    write_synthetic_run(tmp_path / "synthetic")
    out = tmp_path / "out"
    report = ft_report.build_report([tmp_path / "synthetic"], out, nt=False)
    text = (out / "report.md").read_text()
    cases = {(c["tau"], c["delta"]): c for c in report["paper_cases"]}
    assert cases[(944.2, 5.0)]["runs"] == [] and cases[(1888.3, 5.0)]["runs"] == []
    assert cases[(188.8, 60.0)]["runs"] == []
    assert text.count("**not run**") == 3
    (c33,) = cases[(188.8, 33.0)]["runs"]
    assert c33["state"].startswith("partial: delta = 33 not reached (status interrupted")
    assert "PASS" in cases[(188.8, 5.0)]["runs"][0]["state"]
    assert "FAIL" in cases[(188.8, 15.0)]["runs"][0]["state"]
    assert "**Partial run: status `interrupted`**" in text
    assert "not reached: [33.0]" in text
    assert "**No wrinkled rings** at delta = 2" in text
    assert "1D NT, same cap | not computed (--no-nt)" in text
    assert "| femshell 2D (summary.json) | 3.1 | 18 | [3.09, 3.11] |" in text
    assert "| paper, published m_NT | - | 18 | - |" in text
    # figures and the JSON
    assert (out / "profiles_synthetic.png").stat().st_size > 10_000
    assert (out / "normalized_collapse.png").stat().st_size > 10_000
    data = json.loads((out / "report.json").read_text())
    assert data["runs"][0]["status"] == "interrupted"
    assert data["runs"][0]["results"][2]["verdict"] == "FAIL"


def test_path_cost_per_stretch_between_saved_depths(tmp_path, ft_report):
    """The synthetic path: pressurize (4 Newton iterations, 1 s), then seven indentation steps
    of 5 iterations and 1 s each, saved at delta = 2, 5, 15 and one step (20) past the last
    saved depth; no factorizations column (an older run): shown as '-', not as 0; two failed
    attempts (30 s, not in wall_s) before the step to delta = 5."""
    write_synthetic_run(tmp_path / "synthetic")
    out = tmp_path / "out"
    report = ft_report.build_report([tmp_path / "synthetic"], out, nt=False)
    cost = report["runs"][0]["cost"]
    got = [(c["stretch"], c["steps"], c["newton"], c["factorizations"], c["wall_s"])
           for c in cost["rows"]]
    assert got == [("pressurize", 1, 4, None, 1.0), ("delta 0 -> 2", 2, 10, None, 2.0),
                   ("delta 2 -> 5", 2, 10, None, 2.0), ("delta 5 -> 15", 2, 10, None, 2.0),
                   ("delta 15 -> 20 (past the last saved depth)", 1, 5, None, 1.0)]
    total = cost["total"]
    assert (total["steps"], total["newton"], total["wall_s"], total["kicks"]) == (8, 39, 8.0, 0)
    text = (out / "report.md").read_text()
    assert (cost["rows"][2]["failed"], cost["rows"][2]["failed_s"]) == (2, 30.0)
    assert "| delta 2 -> 5 | 2 | 10 | - | 2 | 1 | 0 | 2 (30) |" in text
    assert "| delta 5 -> 15 | 2 | 10 | - | 2 | 1 | 0 | 0 |" in text
    assert "| **total** | 8 | 39 | - | 8 | 1 | 0 | 2 (30) |" in text


def test_missing_folder_and_no_wrinkles_file(tmp_path, ft_report):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "summary.json").write_text(json.dumps(dict(status="running", parameters=dict(
        tau=60.0, nu=0.3, cap_radius=6.0, indenter="point", depths=[3.0]))))
    report = ft_report.build_report([tmp_path / "nowhere", empty], tmp_path / "out", nt=False)
    text = (tmp_path / "out" / "report.md").read_text()
    assert "run folder" in text and "does not exist" in text
    assert "no wrinkles.csv" in text
    assert report["runs"][1]["results"] == []
    assert all(not c["runs"] for c in report["paper_cases"])
    assert report["collapse_figure"] is None


def test_command_line(tmp_path, ft_report):
    write_synthetic_run(tmp_path / "synthetic", status="complete")
    assert ft_report.main([str(tmp_path / "out"), str(tmp_path / "synthetic"), "--no-nt",
                           "--target", "0.35"]) == 0
    data = json.loads((tmp_path / "out" / "report.json").read_text())
    verdicts = [r["verdict"] for r in data["runs"][0]["results"]]
    assert verdicts == ["no wrinkled rings", "PASS", "PASS"]  # 30 % < 35 %
    assert not math.isnan(data["target"])


def test_local_law_on_the_runs_own_base_state(tmp_path, ft_report):
    """A run folder whose saved state is W = 0.3 rho^2 + 0.01 cos(4 theta) (vertex values, U = 0)
    on the scene's own mesh: W0'' = 0.6 and W1' = 0, so eqn:localMlaw gives
    m_local = tau^1/2 rho (1 - 0.6)^1/2 = 2.828 rho at tau = 20 whatever sigma_rr0 is; the
    counted m is twice that, so every ring is +100 % off the local law.  Tolerance 2 % (the P1
    interpolation on the band mesh; test_base_state measures 0.3 % in W0'')."""
    from femshell.run import build_model

    tau = 20.0
    scene = parse_scene(dict(name="local-law", shell=dict(tau=tau, nu=NU, cap_radius=5.0),
                             indenter=dict(kind="point", depths=[1.0]),
                             mesh=dict(m_max=32), outputs=dict(wrinkles=True)))
    _, model, _, _ = build_model(scene)
    px, py = model.mesh.p
    rho_v, theta_v = np.hypot(px, py), np.arctan2(py, px)
    x = np.zeros(model.n_dofs)
    x[vertex_deflection_dofs(model)] = 0.3 * rho_v ** 2 + 0.01 * np.cos(4 * theta_v)
    folder = tmp_path / "local-law"
    run = RunDir(folder, scene)
    run.write_summary(status="complete", scene=scene.name,
                      parameters=dict(tau=tau, nu=NU, cap_radius=5.0, indenter="point",
                                      punch_radius=0.0, depths=[1.0]))
    run.add_step(dict(stage="indent", load=1.0, delta=1.0, force=1.0, energy=-1.0,
                      newton_iterations=1, residual=0.0, wall_s=0.0, saved=True), state=x)
    rho = np.linspace(0.5, 1.5, 11)
    m_local = np.sqrt(tau) * rho * np.sqrt(0.4)
    rows = _count(rho, 2.0 * m_local, np.ones(rho.size, dtype=bool)).to_rows(delta=1.0)
    import csv
    import io

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    run.write_text("wrinkles.csv", buf.getvalue())
    report = ft_report.build_report([folder], tmp_path / "out", nt=False)
    (result,) = report["runs"][0]["results"]
    got = np.array([g["m_local"] for g in result["rings"]])
    np.testing.assert_allclose(got, m_local, rtol=2e-2)
    assert result["local_law"]["n"] == rho.size
    assert result["local_law"]["median_abs"] == pytest.approx(1.0, abs=0.05)
    # the deflection's own trough count: 0.01 cos(4 theta) on every ring (the MPS count, 2 m_local,
    # is not 4 on any)
    assert [g["m_W"] for g in result["rings"]] == [4] * rho.size
    assert result["deflection_count"] == dict(n=rho.size, equal=0)
    text = (tmp_path / "out" / "report.md").read_text()
    assert "eqn:localMlaw on femshell's own base state" in text
    # without states the depth is skipped and the report says why
    (folder / "states" / "step_00000.npz").unlink()
    report = ft_report.build_report([folder], tmp_path / "out2", nt=False)
    assert any("no step_00000.npz" in p for p in report["runs"][0]["problems"])
    assert report["runs"][0]["results"][0]["local_law"]["n"] == 0
