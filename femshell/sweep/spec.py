"""Sweep files: a base scene and a grid over its keys -> validated member scenes.

A sweep file (TOML)::

    name = "nt-scaling"
    scene = "base.toml"        # a scene file, relative to this file, or a packaged scene's name
    combine = "product"        # or "zip"
    [grid]
    "shell.tau" = [50.0, 100.0, 188.0]
    "mesh.m_max" = [20, 24, 30]

Each grid key is a dotted scene key (``section.key``, :data:`femshell.io.scene.SCHEMA`); a
member's scene is the base scene's TOML table with the member's values set there, validated by
:func:`femshell.io.scene.parse_scene`.  Every member is validated before anything runs, so a bad
value stops the sweep at once, not hours into it.
"""

from __future__ import annotations

import copy
import itertools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from femshell.io.scene import (
    SCHEMA,
    Scene,
    SceneError,
    packaged_scenes,
    parse_scene,
    tomllib,
)

__all__ = ["Member", "Sweep", "SweepError", "load_sweep", "packaged_sweeps", "parse_sweep",
           "resolve_sweep_path"]

_SWEEPS = Path(__file__).parents[1] / "sweeps"
_TOP_KEYS = ("name", "scene", "combine", "grid")
_COMBINE = ("product", "zip")


class SweepError(SceneError):
    """A sweep file femshell cannot run; the message names the key and the fix."""


@dataclass(frozen=True)
class Member:
    """One run of a sweep: its folder name, its grid values (dotted key -> value), its scene."""

    name: str
    values: dict[str, Any]
    scene: Scene


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the base scene's path, the grid and every member, in grid order."""

    name: str
    base: Path
    combine: str
    grid: dict[str, tuple]
    members: tuple[Member, ...]
    source: str | None = None

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self.grid)


def packaged_sweeps() -> dict[str, Path]:
    """Name -> path of the sweeps shipped with femshell (the files of ``femshell/sweeps`` with
    a ``[grid]``; the others there are their base scenes)."""
    out = {}
    for path in sorted(_SWEEPS.glob("*.toml")):
        if "grid" in tomllib.loads(path.read_text(encoding="utf-8")):
            out[path.stem] = path
    return out


def resolve_sweep_path(arg: str) -> Path:
    """The sweep file ``arg``, or the packaged sweep of that name when no such file exists."""
    path = Path(arg)
    if not path.is_file() and arg in packaged_sweeps():
        return packaged_sweeps()[arg]
    return path


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file; :class:`SweepError` names the file, the key and the fix."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"sweep file {str(path)!r} does not exist; `femshell sweeps` lists "
                         "the packaged ones") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise SweepError(f"cannot read sweep file {str(path)!r}: {err}") from None
    try:
        return parse_sweep(raw, path.parent, source=str(path))
    except SceneError as err:
        raise SweepError(f"{path}: {err}") from None


def _base_path(ref: Any, folder: Path) -> Path:
    if not isinstance(ref, str) or not ref.strip():
        raise SweepError(f"scene must be the name of a scene file or a packaged scene, got {ref!r}")
    path = folder / ref
    if path.is_file():
        return path
    if ref in packaged_scenes():
        return packaged_scenes()[ref]
    raise SweepError(f"scene = {ref!r} is neither a file next to the sweep file ({path}) nor "
                     f"a packaged scene ({', '.join(packaged_scenes())})")


def _grid_key(key: str, values: Any) -> tuple:
    """Check one grid entry: a dotted key of the scene schema and a non-empty list."""
    section, _, leaf = key.rpartition(".")
    if section not in SCHEMA or not section or leaf not in SCHEMA[section]:
        known = ", ".join(f"{s}.{k}" for s in SCHEMA if s for k in SCHEMA[s])
        raise SweepError(f"unknown grid key {key!r}: a grid key is a dotted scene key "
                         f"(section.key), one of {known}")
    if not isinstance(values, list) or not values:
        raise SweepError(f"[grid] {key!r} must be a non-empty list of values, e.g. "
                         f"\"{key}\" = [1.0, 2.0], got {values!r}")
    return tuple(values)


def _member_name(index: int, values: dict[str, Any]) -> str:
    """``NN-leafVALUE-...``: the index keeps the grid order, the values make it readable."""
    def text(v):
        if isinstance(v, bool):
            return str(v).lower()
        if isinstance(v, (int, float)):
            return f"{v:g}"
        if isinstance(v, (list, tuple)):
            return "x".join(text(x) for x in v)
        return str(v)

    parts = [f"{k.rpartition('.')[2]}{text(v)}" for k, v in values.items()]
    return re.sub(r"[^A-Za-z0-9._+-]", "_", "-".join([f"{index:02d}"] + parts))


def _combinations(grid: dict[str, tuple], combine: str) -> list[dict[str, Any]]:
    keys = list(grid)
    if combine == "zip":
        lengths = {k: len(v) for k, v in grid.items()}
        if len(set(lengths.values())) > 1:
            listed = ", ".join(f"{k}: {n}" for k, n in lengths.items())
            raise SweepError(f"combine = \"zip\" needs [grid] lists of one length, got {listed}: "
                             "give every key as many values, or combine = \"product\"")
        rows = zip(*grid.values())
    else:
        rows = itertools.product(*grid.values())
    return [dict(zip(keys, row)) for row in rows]


def parse_sweep(raw: dict, folder: str | Path = ".", source: str | None = None) -> Sweep:
    """Validate a sweep given as a dict (as read from TOML); ``folder`` is where a relative
    ``scene`` is looked for.  Every member's scene is built and validated here."""
    unknown = [k for k in raw if k not in _TOP_KEYS]
    if unknown:
        raise SweepError(f"unknown key {unknown[0]!r} in the sweep file: allowed are "
                         f"{', '.join(_TOP_KEYS)} (scene keys go in the base scene or [grid])")
    name = raw.get("name", "sweep")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9._+-]+", name):
        raise SweepError(f"name must be non-empty text of letters, digits, '.', '_', '+', '-', "
                         f"got {name!r}")
    if "scene" not in raw:
        raise SweepError("the sweep file has no scene: give the base scene, e.g. "
                         "scene = \"base.toml\" or a packaged scene's name")
    base = _base_path(raw["scene"], Path(folder))
    combine = raw.get("combine", "product")
    if combine not in _COMBINE:
        raise SweepError(f"combine = {combine!r} is not one of: {', '.join(_COMBINE)}")
    grid_raw = raw.get("grid", {})
    if not isinstance(grid_raw, dict) or not grid_raw:
        raise SweepError("[grid] is empty: give at least one dotted scene key and its values, "
                         "e.g. [grid] \"shell.tau\" = [50.0, 188.0]")
    grid = {k: _grid_key(k, v) for k, v in grid_raw.items()}
    base_raw = tomllib.loads(base.read_text(encoding="utf-8"))
    members = []
    for index, values in enumerate(_combinations(grid, combine)):
        member = _member_name(index, values)
        scene_raw = copy.deepcopy(base_raw)
        scene_raw["name"] = f"{name}-{member}"
        for key, value in values.items():
            section, _, leaf = key.rpartition(".")
            table = scene_raw.setdefault(section, {})
            if not isinstance(table, dict):
                raise SweepError(f"the base scene's {section!r} is not a section")
            table[leaf] = value
        try:
            scene = parse_scene(scene_raw, source=f"{source or 'sweep'} member {member}")
        except SceneError as err:
            given = ", ".join(f"{k} = {v!r}" for k, v in values.items())
            raise SweepError(f"member {member} ({given}) is not a valid scene: {err}; fix "
                             f"[grid] or the base scene {base.name}") from None
        members.append(Member(name=member, values=values, scene=scene))
    return Sweep(name=name, base=base, combine=combine, grid=grid, members=tuple(members),
                 source=source)
