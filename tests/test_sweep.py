"""``femshell sweep``: a sweep file's members run on Dask (a LocalCluster, and a scheduler and
worker started as separate processes), table.csv and the figures gathered, --resume, and the
errors of bad sweep files.  Loopback only."""

import csv
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import TINY_CAP, TINY_TAU

from femshell.cli import main
from femshell.io.rundir import RunDirError
from femshell.sweep.execute import run_sweep
from femshell.sweep.spec import SweepError, load_sweep, packaged_sweeps

ROOT = Path(__file__).resolve().parents[1]
TAUS = (TINY_TAU - 4.0, TINY_TAU, TINY_TAU + 4.0)

BASE = f"""name = "tiny"
[shell]
tau = {TINY_TAU}
nu = 0.3
cap_radius = {TINY_CAP}
[indenter]
kind = "point"
depths = [0.5]
[mesh]
level = -2
"""


def write_sweep(folder: Path, grid: str, combine: str = "product", extra: str = "") -> Path:
    (folder / "tiny.toml").write_text(BASE, encoding="utf-8")
    path = folder / "sweep.toml"
    path.write_text(f'name = "tiny"\nscene = "tiny.toml"\ncombine = "{combine}"\n{extra}'
                    f"[grid]\n{grid}\n", encoding="utf-8")
    return path


def grid_of_taus():
    return '"shell.tau" = [' + ", ".join(repr(t) for t in TAUS) + "]"


def force_at_depth(folder: Path) -> float:
    with (folder / "steps.csv").open(newline="", encoding="utf-8") as handle:
        rows = [r for r in csv.DictReader(handle) if r["stage"] == "indent"]
    assert float(rows[-1]["delta"]) == 0.5
    return float(rows[-1]["force"])


@pytest.fixture(scope="module")
def one_by_one(tmp_path_factory):
    """The sweep's members run one after another with run_scene: ``(sweep, {name: folder})``."""
    from femshell.run import run_scene

    folder = tmp_path_factory.mktemp("one-by-one")
    sweep = load_sweep(write_sweep(folder, grid_of_taus()))
    runs = {}
    for member in sweep.members:
        runs[member.name] = folder / "runs" / member.name
        run_scene(member.scene, runs[member.name])
    return sweep, runs


def read_table(out: Path) -> list[dict]:
    with (out / "table.csv").open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def check_against_one_by_one(out: Path, one_by_one):
    sweep, runs = one_by_one
    rows = read_table(out)
    assert [float(r["shell.tau"]) for r in rows] == list(TAUS)
    assert {r["status"] for r in rows} == {"complete"}
    for member, row in zip(sweep.members, rows):
        # the same scene and operations; MKL's kernels may round differently in another
        # process (the arrays' memory alignment), so equal to round-off, not to the last bit
        expected = pytest.approx(force_at_depth(runs[member.name]), rel=1e-12)
        assert force_at_depth(out / row["folder"]) == expected
        assert float(row["force"]) == expected


def test_a_sweep_on_a_local_cluster_equals_its_members_run_one_by_one(tmp_path, one_by_one):
    sweep = load_sweep(write_sweep(tmp_path, grid_of_taus()))
    lines = []
    rows = run_sweep(sweep, tmp_path / "out", workers=2, echo=lines.append)
    assert len(rows) == 3
    check_against_one_by_one(tmp_path / "out", one_by_one)
    assert (tmp_path / "out" / "figures" / "force.png").stat().st_size > 0
    assert any("dashboard http" in line for line in lines)
    assert sum("complete (complete)" in line for line in lines) == 3
    assert lines[-2].startswith("sweep: [") or any("3/3" in line for line in lines)


def _wait_for(path: Path, proc, seconds: float = 30.0) -> dict:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if path.is_file() and path.stat().st_size > 0:
            try:
                return json.loads(path.read_text(encoding="utf-8"))
            except ValueError:
                pass
        assert proc.poll() is None, "the dask scheduler exited"
        time.sleep(0.2)
    raise TimeoutError(f"no scheduler file {path} after {seconds} s")


def test_a_sweep_on_a_scheduler_and_worker_started_as_processes(tmp_path, one_by_one, capsys):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MKL_NUM_THREADS="1", OMP_NUM_THREADS="1")
    file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(file)],
        env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        address = _wait_for(file, scheduler)["address"]
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
             "--host", "127.0.0.1", "--no-dashboard"],
            env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        path = write_sweep(tmp_path, grid_of_taus())
        code = main(["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler",
                     address])
        assert code == 0
        assert "3 of 3 member(s) complete" in capsys.readouterr().out
        check_against_one_by_one(tmp_path / "out", one_by_one)
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=30)


def test_resume_completes_an_interrupted_member_and_skips_the_complete_ones(tmp_path,
                                                                            one_by_one):
    sweep, runs = one_by_one
    path = write_sweep(tmp_path, grid_of_taus())
    out = tmp_path / "out"
    (out / "members").mkdir(parents=True)
    shutil.copyfile(path, out / "sweep.toml")
    for member in sweep.members:
        shutil.copytree(runs[member.name], out / "members" / member.name)
    # the last member as a killed run leaves it: pressurized, no indentation step, "interrupted"
    killed = out / "members" / sweep.members[-1].name
    text = (killed / "steps.csv").read_text(encoding="utf-8").splitlines()
    kept = [text[0]] + [line for line in text[1:] if ",pressurize," in line]
    assert 1 < len(kept) < len(text)
    (killed / "steps.csv").write_text("\n".join(kept) + "\n", encoding="utf-8")
    summary = json.loads((killed / "summary.json").read_text(encoding="utf-8"))
    summary.update(status="interrupted", interrupted_by="SIGKILL")
    (killed / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    untouched = {m.name: (out / "members" / m.name / "steps.csv").stat().st_mtime_ns
                 for m in sweep.members[:-1]}
    lines = []
    run_sweep(load_sweep(path), out, workers=1, resume=True, echo=lines.append)
    assert sum("complete, skipped" in line for line in lines) == 2
    assert any(sweep.members[-1].name in line and "complete (complete)" in line
               for line in lines)
    for name, mtime in untouched.items():
        assert (out / "members" / name / "steps.csv").stat().st_mtime_ns == mtime
    check_against_one_by_one(out, one_by_one)


@pytest.mark.parametrize("grid, combine, message", [
    ('"shell.tua" = [1.0]', "product", "unknown grid key 'shell.tua'"),
    ('"shell.tau" = ["high"]', "product", "[shell] tau must be a number"),
    ('"shell.tau" = []', "product", "must be a non-empty list"),
    ("", "product", "[grid] is empty"),
    ('"shell.tau" = [10.0, 20.0]\n"shell.nu" = [0.3]', "zip", "lists of one length"),
    ('"shell.tau" = [10.0]', "cartesian", "combine = 'cartesian' is not one of"),
])
def test_a_bad_sweep_file_is_refused_with_the_key_and_the_fix(tmp_path, grid, combine, message,
                                                              capsys):
    path = write_sweep(tmp_path, grid, combine)
    with pytest.raises(SweepError, match=None) as err:
        load_sweep(path)
    assert message in str(err.value)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()          # nothing ran


def test_a_foreign_out_folder_is_refused(tmp_path, capsys):
    path = write_sweep(tmp_path, grid_of_taus())
    out = tmp_path / "notes"
    out.mkdir()
    (out / "mine.txt").write_text("keep me", encoding="utf-8")
    with pytest.raises(RunDirError, match="is not empty"):
        run_sweep(load_sweep(path), out, workers=1)
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert "mine.txt" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]


def test_the_packaged_sweeps_are_valid_and_listed(capsys):
    assert {"paper-nt-scaling", "paper-ft-tau"} <= set(packaged_sweeps())
    nt = load_sweep(packaged_sweeps()["paper-nt-scaling"])
    assert [m.scene.shell.tau for m in nt.members] == [50.0, 100.0, 188.0, 500.0, 944.0]
    assert all(m.scene.outputs.stability and not m.scene.wrinkling.follow for m in nt.members)
    ft = load_sweep(packaged_sweeps()["paper-ft-tau"])
    assert [round(m.scene.shell.tau) for m in ft.members] == [189, 944, 1888]
    assert all(m.scene.wrinkling.follow and m.scene.max_depth == 5.0 for m in ft.members)
    assert main(["sweeps"]) == 0
    listed = capsys.readouterr().out
    assert "paper-nt-scaling" in listed and "nt-cap" not in listed
    assert main(["scenes"]) == 0
    assert "nt-cap" not in capsys.readouterr().out


def test_the_scaling_figures_are_drawn_from_the_table(tmp_path):
    """The NT figure (onsets beside a cached 1D NT reference, one tau without a 1D onset) and
    the FT figure (counted m)."""
    import dataclasses

    from femshell.sweep.gather import NT_CACHE, _nt_key, sweep_figures

    sweep = load_sweep(packaged_sweeps()["paper-nt-scaling"])
    sweep = dataclasses.replace(sweep, members=sweep.members[:3])
    cache = {"delta_c_inf nu=0.3": 2.52}
    rows = []
    for i, member in enumerate(sweep.members):
        tau = member.scene.shell.tau
        cache[_nt_key(member.scene)] = {"tau": tau, "delta_c": 2.52 + 3 * tau ** (-2 / 3),
                                        "m_c": round(0.5 * tau ** (2 / 3))}
        rows.append({"m_c": 10 + 4 * i, "delta_c": 2.6 + 0.4 / (i + 1),
                     "m_median@5": 20 + i, "m_max@5": 30 + i})
    cache[_nt_key(sweep.members[0].scene)] = {"tau": 50.0, "error": "RuntimeError: no onset"}
    (tmp_path / NT_CACHE).write_text(json.dumps(cache), encoding="utf-8")
    written = sweep_figures(sweep, tmp_path, rows)
    assert [p.name for p in written] == ["nt-scaling.png", "ft-scaling.png"]
    assert all(p.stat().st_size > 0 for p in written)


def test_members_start_only_while_their_memory_estimates_fit():
    """The LocalCluster's admission rule: a member starts beside the running ones only if the
    estimates fit the budget; alone it always starts; a remote scheduler has no budget."""
    from femshell.sweep.execute import admitted

    gb = 1_000_000_000
    assert admitted(15 * gb, [], 20 * gb)
    assert admitted(30 * gb, [], 20 * gb)
    assert admitted(4 * gb, [15 * gb], 20 * gb)
    assert not admitted(6 * gb, [15 * gb], 20 * gb)
    assert not admitted(1 * gb, [15 * gb, 4 * gb, 0.5 * gb], 20 * gb)
    assert admitted(60 * gb, [15 * gb], None)
