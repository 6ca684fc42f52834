"""Output folders: every file written has the mode ``open(..., "w")`` gives under the umask.

The run is tiny (tau = 20 on a cap of radius 5, point indenter to delta = 1 and 2, a 592-triangle
mesh, VTK series and wrinkle counts on; a few seconds).  Figures and renders are left out: they
are written by matplotlib's own ``open``, not atomically.
"""

import os
import stat

import pytest

from femshell.atomic import atomic_path, write_atomic
from femshell.cli import main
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
