"""validation/mesh_study.py on synthetic run folders written in femshell's own formats.

Three runs of one scene at delta = 5: the reference counts m = 20 on every wrinkled ring; a
second run counts the same on its own (shifted) rings but 22 on every other one (10 %) and
misses the outermost; a third follows eqn:radialM exactly.  Differences and FT errors are known
in advance.
"""

import csv
import io
import json

import numpy as np
import pytest

from femshell.io.rundir import RunDir
from femshell.io.scene import parse_scene
from femshell.post.wrinkle_count import WrinkleCount
from femshell.reference import theory

from conftest import validation_script

TAU, NU, CAP, DELTA = 188.8, 0.3, 14.97, 5.0
RHO = np.linspace(0.4, 1.7, 14)


@pytest.fixture(scope="module")
def mesh_study():
    return validation_script("mesh_study")


def write_run(folder, rho, m, mesh, energy=-97.8, dynamic=None):
    """A finished run folder whose saved depth 5 counts ``m`` on the rings ``rho`` at
    ``energy``; ``dynamic``: the ``[dynamic]`` keys of a dynamic-relaxation run."""
    extra = (dict(solver=dict(path="dynamic"), dynamic=dynamic) if dynamic is not None
             else dict(wrinkling=dict(follow=True)))
    scene = parse_scene(dict(name="study", shell=dict(tau=TAU, nu=NU, cap_radius=CAP),
                             indenter=dict(kind="point", depths=[DELTA]), mesh=mesh,
                             outputs=dict(wrinkles=True), **extra))
    run = RunDir(folder, scene)
    run.write_summary(status="complete", scene=scene.name,
                      parameters=dict(tau=TAU, nu=NU, cap_radius=CAP, indenter="point",
                                      punch_radius=0.0, depths=[DELTA]),
                      mesh=dict(triangles=1000, dofs=6000, min_angle=12.0),
                      onset=dict(delta_c=2.73, m_c=20))
    run.add_step(dict(stage="indent", load=1.0, delta=DELTA, force=9.0, energy=energy,
                      newton_iterations=5, residual=1e-12, wall_s=1.0, saved=True,
                      negative_eigenvalues=1, neutral=True))
    n = rho.size
    count = WrinkleCount(rho=rho, m=m, m_fft=m.copy(), m_prominence=m.copy(),
                         m_err=np.zeros(n), wrinkled=m > 0, level=-np.ones(n),
                         amplitude=0.1 * np.ones(n))
    rows = count.to_rows(delta=DELTA)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    run.write_text("wrinkles.csv", buf.getvalue())


@pytest.fixture
def runs(tmp_path):
    write_run(tmp_path / "ref", RHO, np.full(RHO.size, 20.0), dict(level=0))
    shifted = RHO + 0.01                         # another mesh's rings, matched by radius
    m = np.where(np.arange(RHO.size) % 2, 22.0, 20.0)
    m[-1] = 0.0                                  # the outermost ring not wrinkled there
    write_run(tmp_path / "other", shifted, m, dict(level=0, jitter=0.2, seed=1))
    write_run(tmp_path / "ft", RHO, theory.radial_wave_number(RHO, TAU, DELTA), dict(level=1))
    return tmp_path


def test_per_ring_differences_and_ft_errors_as_constructed(runs, mesh_study):
    rows = mesh_study.compare([mesh_study.read_run(runs / n) for n in ("ref", "other", "ft")],
                              DELTA)
    ref, other, ft = rows
    assert ref["median_difference"] == 0.0 and ref["m_set"] == [20]
    # 13 rings wrinkled in both: 6 of them at 22 (10 %), 7 at 20: median 0, max 10 %
    assert other["matched"] == 13
    assert other["median_difference"] == 0.0
    assert other["max_difference"] == pytest.approx(0.1, rel=1e-12)
    assert other["mesh"]["jitter"] == 0.2 and other["negative"] == "1 (neutral)"
    # the exact eqn:radialM run: no FT error; the reference's is |20 / m_FT - 1| at its median
    assert ft["ft_median"] == pytest.approx(0.0, abs=1e-12)
    lo, hi = theory.crossover_radius(DELTA), 0.85 * theory.ZONE_OUTER * DELTA ** 0.5
    window = RHO[(RHO > lo) & (RHO < hi)]
    expected = np.median(np.abs(20.0 / theory.radial_wave_number(window, TAU, DELTA) - 1))
    assert ref["ft_median"] == pytest.approx(expected, rel=1e-12)
    assert ref["ft_rings"] == window.size


def test_census_ranks_energies_per_mesh_and_names_each_path(tmp_path, mesh_study):
    # two states on the default mesh (quasi-static, and a dynamic run 1e-3 higher), one on a
    # jittered mesh: the energies are ranked on their own mesh only
    write_run(tmp_path / "qs", RHO, np.full(RHO.size, 20.0), dict(level=0), energy=-97.8)
    write_run(tmp_path / "dyn", RHO, np.full(RHO.size, 22.0), dict(level=0), energy=-97.799,
              dynamic=dict(ramp_rate=0.02, noise=1e-6, seed=3, start_depth=2.5))
    write_run(tmp_path / "jit", RHO, np.full(RHO.size, 20.0), dict(level=0, jitter=0.2),
              energy=-90.0)
    rows = mesh_study.compare([mesh_study.read_run(tmp_path / n) for n in ("qs", "dyn", "jit")],
                              DELTA)
    qs, dyn, jit = rows
    assert qs["route"] == "quasi-static" and qs["energy_above_lowest"] == 0.0
    assert dyn["route"].startswith("dynamic (ramp_rate 0.02") and "seed 3" in dyn["route"]
    assert dyn["energy_above_lowest"] == pytest.approx(1e-3, rel=1e-9)
    assert jit["energy_above_lowest"] == 0.0          # the lowest (only) state on its mesh
    assert dyn["median_difference"] == pytest.approx(0.1, rel=1e-12)


def test_report_and_verdict_on_the_command_line(runs, mesh_study, capsys):
    mesh_study.main([str(runs / "out"), str(runs / "ref"), str(runs / "other"),
                     "--depth", "5"])
    text = (runs / "out" / "report.md").read_text()
    assert "Target (per-ring median difference <= 10 % on every mesh): **met**" in text
    data = json.loads((runs / "out" / "report.json").read_text())
    assert [r["label"] for r in data["rows"]] == ["ref", "other"]
    assert (runs / "out" / "m_profiles.png").stat().st_size > 0


def test_a_run_without_wrinkles_at_the_depth_is_said(runs, mesh_study):
    with pytest.raises(SystemExit, match="no wrinkles saved at delta = 3"):
        mesh_study.compare([mesh_study.read_run(runs / "ref")], 3.0)
    with pytest.raises(SystemExit, match="at least one other"):
        mesh_study.main([str(runs / "out"), str(runs / "ref")])
