"""Output folders: every file written has the mode ``open(..., "w")`` gives under the umask, and
a non-empty folder that is not a run's is never written into unasked.

The run is tiny (tau = 20 on a cap of radius 5, point indenter to delta = 1 and 2, a 592-triangle
mesh, VTK series and wrinkle counts on; a few seconds).  Figures and renders are left out: they
are written by matplotlib's own ``open``, not atomically.
"""

import os
import stat

import pytest

from femshell.atomic import atomic_path, write_atomic
from femshell.cli import EXIT_USAGE, main
from femshell.io.rundir import RunDir, RunDirError
from femshell.io.scene import parse_scene, scene_to_toml

TINY = {"name": "tiny-outdir", "shell": {"tau": 20.0, "cap_radius": 5.0},
        "indenter": {"kind": "point", "depths": [1.0, 2.0]}, "mesh": {"m_max": 20, "level": -2},
        "outputs": {"vtk": True, "wrinkles": True}}


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    """The scene file and a private mesh cache (so that the cache file is written here)."""
    scene = tmp_path / "scene.toml"
    scene.write_text(scene_to_toml(parse_scene(TINY)))
    monkeypatch.setenv("FEMSHELL_MESH_CACHE", str(tmp_path / "mesh-cache"))
    return tmp_path


def with_umask(mask, action):
    """``action()`` run under the process umask ``mask``, the previous umask restored after."""
    previous = os.umask(mask)
    try:
        return action()
    finally:
        os.umask(previous)


def modes(*folders):
    """{path: permission bits} of every file under ``folders``."""
    return {str(p): oct(stat.S_IMODE(p.stat().st_mode))
            for folder in folders for p in sorted(folder.rglob("*")) if p.is_file()}


def snapshot(folder):
    """{relative path: (bytes, mtime_ns, mode)} of everything under ``folder``."""
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None,
                                         p.stat().st_mtime_ns, p.stat().st_mode)
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize(("mask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)],
                         ids=["umask022", "umask077", "umask002"])
def test_atomic_writes_get_the_mode_open_gives(tmp_path, mask, mode):
    def write():
        write_atomic(tmp_path / "text.csv", "a,b\n")
        write_atomic(tmp_path / "bytes.npz", b"\x00\x01")
        with atomic_path(tmp_path / "by_name.vtu", suffix=".vtu") as tmp:
            assert tmp.suffix == ".vtu" and tmp.parent == tmp_path
            tmp.write_text("<VTKFile/>")
        with open(tmp_path / "plain.txt", "w") as f:
            f.write("x")
    with_umask(mask, write)
    assert set(modes(tmp_path).values()) == {oct(mode)}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["by_name.vtu", "bytes.npz",
                                                          "plain.txt", "text.csv"]


def test_a_failed_atomic_write_leaves_the_file_as_it_was(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text("before")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "before"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporary file left


@pytest.mark.parametrize(("mask", "mode"), [(0o022, 0o644), (0o077, 0o600)],
                         ids=["umask022", "umask077"])
def test_every_file_of_a_run_folder_gets_the_mode_open_gives(workspace, mask, mode):
    out = workspace / "run"
    assert with_umask(mask, lambda: main(["run", str(workspace / "scene.toml"),
                                          "--out", str(out)])) == 0
    found = modes(out, workspace / "mesh-cache")
    names = {os.path.basename(p) for p in found}
    assert {"scene.toml", "steps.csv", "summary.json", "wrinkles.csv", "shell.pvd",
            "shell_00000.vtu", "shell_00001.vtu", "step_00000.npz"} <= names
    assert any(p.endswith(".vtu") and "mesh-cache" in p for p in found)
    assert found == dict.fromkeys(found, oct(mode))


def test_a_folder_that_is_not_a_run_is_refused(workspace, capsys):
    out = workspace / "mine"
    (out / "data").mkdir(parents=True)
    (out / "steps.csv").write_text("my own steps\n")
    (out / "data" / "notes.txt").write_text("keep me\n")
    before = snapshot(out)
    assert main(["run", str(workspace / "scene.toml"), "--out", str(out)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert str(out) in err and "not a femshell run folder" in err
    assert "steps.csv" in err and "data/" in err and "--overwrite" in err
    assert len(err.strip().splitlines()) == 1
    assert snapshot(out) == before                      # nothing written, replaced or removed
    assert not (workspace / "mesh-cache").exists()      # nothing computed either


def test_overwrite_writes_into_a_foreign_folder_and_leaves_the_other_files(workspace):
    out = workspace / "mine"
    (out / "data").mkdir(parents=True)
    (out / "steps.csv").write_text("my own steps\n")
    (out / "data" / "notes.txt").write_text("keep me\n")
    assert main(["run", str(workspace / "scene.toml"), "--out", str(out), "--overwrite"]) == 0
    assert (out / "data" / "notes.txt").read_text() == "keep me\n"
    assert (out / "steps.csv").read_text().startswith("step,stage,")  # femshell's name: replaced
    assert (out / "scene.toml").is_file() and (out / "summary.json").is_file()


def scene():
    return parse_scene({"name": "t", "shell": {"tau": 188.0, "cap_radius": 5.0}})


def test_only_an_empty_folder_is_taken_as_new(tmp_path):
    (tmp_path / "empty").mkdir()
    RunDir(tmp_path / "empty", scene())
    (tmp_path / "stopped" / "states").mkdir(parents=True)  # a run stopped before scene.toml
    RunDir(tmp_path / "stopped", scene())
    for name in ("a.txt", "b.txt", ".hidden", "c.txt", "d.txt", "e.txt", "f.txt"):
        (tmp_path / "many" / name).parent.mkdir(exist_ok=True)
        (tmp_path / "many" / name).write_text("x")
    with pytest.raises(RunDirError, match=r"holds \.hidden, a\.txt, b\.txt, c\.txt, d\.txt "
                                          r"and 2 more"):
        RunDir(tmp_path / "many", scene())
    with pytest.raises(RunDirError, match="nothing to resume"):
        RunDir(tmp_path / "many", scene(), resume=True)
    assert len(list((tmp_path / "many").iterdir())) == 7  # nothing written by the refusals
