"""A run's output folder: the resolved scene, the step trace, the summary and the saved states.

Every file is written atomically (:func:`femshell.atomic.write_atomic`: a temporary file in the same
folder, then :func:`os.replace`), so an interrupted run leaves each file either as it was or
complete: never a half-written CSV row; each file gets the mode ``open(..., "w")`` would give.

Layout (``docs/method.md``, "the run contract")::

    scene.toml      the resolved scene, every default filled in
    steps.csv       one row per converged step (a dynamic-relaxation run: also one per time
                    step, stage "dynamic", without a state; its extra columns are
                    femshell.solve.dynamic.STEP_COLUMNS)
    summary.json    parameters, mesh, timings, outputs written, status
    states/         one .npz per converged step (the full dof vector), for --resume;
                    pending.npz: the work since the last converged step
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from pathlib import Path

import numpy as np

from femshell.atomic import write_atomic
from femshell.io.scene import Scene, SceneError, parse_scene, scene_to_toml, tomllib
from femshell.solve.pending import PendingAttempt

__all__ = ["RunDir", "RunDirError", "write_atomic"]


class RunDirError(RuntimeError):
    """An output folder that cannot be used as asked (the message says why and what to do)."""


def read_summary(run_dir) -> dict:
    """The ``summary.json`` of the run folder ``run_dir``; :class:`RunDirError` if it is not a
    run's folder or the file is damaged."""
    run_dir = Path(run_dir)
    path = run_dir / "summary.json"
    if not path.is_file():
        what = "does not exist" if not run_dir.exists() else "has no summary.json"
        raise RunDirError(f"{str(run_dir)!r} is not a run folder: it {what}; give the --out "
                          "folder of a `femshell run`")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except ValueError as err:
        raise RunDirError(f"{str(path)!r} is not valid JSON ({err}): the run folder is damaged; "
                          "rerun the scene with --overwrite") from err


#: a pending record's states: the attempt's (a checkpoint, a failed slide's last state), and in a
#: saddle's escape the converged step's own and the saddle its kick started from
PENDING_ARRAYS = PendingAttempt.ARRAYS


def read_step_rows(run_dir, stage: str | None = None) -> list[dict]:
    """The rows of ``run_dir/steps.csv`` as text dicts, oldest first (only those of ``stage``
    when given); ``[]`` when the run has written none yet."""
    path = Path(run_dir) / "steps.csv"
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as f:
        return [dict(r) for r in csv.DictReader(f) if stage is None or r.get("stage") == stage]


def read_pending(run_dir, states: bool = True) -> PendingAttempt | None:
    """The record of ``run_dir/states/pending.npz`` (:meth:`RunDir.save_pending`), or None;
    with ``states`` its arrays too (else they read None)."""
    path = Path(run_dir) / "states" / "pending.npz"
    if not path.is_file():
        return None
    with np.load(path) as data:
        record = json.loads(str(data["record"]))
        if states:
            record.update({name: data[name] for name in PENDING_ARRAYS if name in data.files})
    return PendingAttempt.from_record(record)


def _jsonable(value, drop=()):
    """``value`` with numpy scalars/arrays as Python numbers/lists and non-finite floats as None;
    dict keys in ``drop`` left out (at every depth)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v, drop) for k, v in value.items() if k not in drop}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, drop) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist(), drop)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


class RunDir:
    """The output folder of one run.

    Parameters
    ----------
    path
        The folder; created if missing.  A folder without ``scene.toml`` (not a run's) must be
        empty (an empty ``states/`` aside): one holding other files is refused unless asked.
    scene
        The resolved scene of this run.
    resume
        Continue a run in ``path`` whose ``scene.toml`` matches ``scene``.
    overwrite
        Replace the results of another run in ``path``; in a folder that is not a run's, write
        into it anyway: the files of :data:`RUN_FILES` are replaced as the run writes them, and
        nothing else is touched (no file is deleted there, so no user file is lost unasked).
    """

    STEP_COLUMNS = ("step", "stage", "load", "delta", "force", "energy", "newton_iterations",
                    "residual", "wall_s")

    def __init__(self, path: str | Path, scene: Scene, resume: bool = False,
                 overwrite: bool = False):
        self.path = Path(path)
        self.scene = scene
        self.scene_text = scene_to_toml(scene)
        self.rows: list[dict] = []
        self.summary: dict = {}
        existing = self.path / "scene.toml"
        if self.path.exists() and not self.path.is_dir():
            raise RunDirError(f"output path {str(self.path)!r} exists and is not a folder")
        if existing.exists():
            same = _same_scene(existing.read_text(encoding="utf-8"), self.scene_text)
            if resume and not same:
                raise RunDirError(
                    f"cannot resume in {str(self.path)!r}: its scene.toml differs from this scene; "
                    "resume with the same scene, or choose another --out")
            if not resume and not overwrite:
                raise RunDirError(
                    f"output folder {str(self.path)!r} already holds results "
                    f"({'of this scene' if same else 'of another scene'}): pass --resume to "
                    "continue them, --overwrite to replace them, or choose another --out")
            if resume:
                self._load_existing()
            else:
                self._clear()
        elif resume:
            raise RunDirError(f"nothing to resume in {str(self.path)!r}: it has no scene.toml")
        elif not overwrite:
            _refuse_foreign_folder(self.path)
        (self.path / "states").mkdir(parents=True, exist_ok=True)
        write_atomic(self.path / "scene.toml", self.scene_text)

    # ---------------------------------------------------------------- reading back
    def _load_existing(self) -> None:
        self.rows = read_step_rows(self.path)
        summary = self.path / "summary.json"
        if summary.exists():
            self.summary = json.loads(summary.read_text(encoding="utf-8"))

    def _clear(self) -> None:
        for name in ("steps.csv", "summary.json", "wrinkles.csv"):
            p = self.path / name
            if p.exists():
                p.unlink()
        states = self.path / "states"
        if states.exists():
            for p in states.glob("*.npz"):
                p.unlink()

    # ---------------------------------------------------------------- writing
    def add_step(self, row: dict, state: np.ndarray | None = None, **arrays) -> None:
        """Record a converged step: its state first, then its row in ``steps.csv``."""
        row = dict(row)
        row.setdefault("step", len(self.rows))
        if state is not None:
            self.save_state(int(row["step"]), state, **arrays)
        self.rows.append(row)
        write_atomic(self.path / "steps.csv", self._csv(self.rows))
        self.clear_pending()             # the work since the last step is this step now

    PENDING_ARRAYS = PENDING_ARRAYS

    def save_pending(self, record: PendingAttempt | dict) -> Path:
        """Keep the work since the last converged step (:func:`femshell.solve.path.indent`'s
        ``on_pending`` record, or a dict of its fields) in ``states/pending.npz``, replacing the
        one before: its numbers as one JSON record, its arrays beside it."""
        record = PendingAttempt.from_record(record)
        arrays = {}
        for name, value in record.arrays().items():
            arrays[name] = np.asarray(value, dtype=float)
            if not np.all(np.isfinite(arrays[name])):
                raise FloatingPointError(f"the pending {name} has NaN or Inf; it is not saved")
        buf = io.BytesIO()
        np.savez(buf, record=np.array(json.dumps(_jsonable(record.numbers()))), **arrays)
        path = self.path / "states" / "pending.npz"
        write_atomic(path, buf.getvalue())
        return path

    def load_pending(self) -> PendingAttempt | None:
        """The record :meth:`save_pending` kept, or None (:func:`read_pending`)."""
        return read_pending(self.path)

    def clear_pending(self) -> None:
        path = self.path / "states" / "pending.npz"
        if path.exists():
            path.unlink()

    def _csv(self, rows: list[dict]) -> str:
        columns = list(self.STEP_COLUMNS)
        for r in rows:
            columns += [k for k in r if k not in columns]
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore",
                                lineterminator="\n")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: _fmt(r.get(k, "")) for k in columns})
        return buf.getvalue()

    def save_state(self, step: int, state: np.ndarray, **arrays) -> Path:
        if not np.all(np.isfinite(state)):
            raise FloatingPointError(f"step {step}: the state has NaN or Inf; it is not saved")
        buf = io.BytesIO()
        np.savez(buf, state=state, **arrays)
        path = self.path / "states" / f"step_{step:05d}.npz"
        write_atomic(path, buf.getvalue())
        return path

    def load_state(self, step: int) -> dict:
        with np.load(self.path / "states" / f"step_{step:05d}.npz") as data:
            return {k: data[k] for k in data.files}

    def write_summary(self, **fields) -> None:
        self.summary.update(fields)
        write_atomic(self.path / "summary.json",
                     json.dumps(_jsonable(self.summary), indent=2) + "\n")

    def write_text(self, name: str, text: str) -> Path:
        path = self.path / name
        write_atomic(path, text)
        return path


def _fmt(value):
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, np.integer):
        return int(value)
    return value


#: what a run writes in its folder: ``--overwrite`` into a folder that is not a run's replaces
#: these names and leaves every other file alone
RUN_FILES = ("scene.toml", "steps.csv", "summary.json", "wrinkles.csv", "spectra.npz",
             "shell.pvd", "shell_NNNNN.vtu", "states/", "figures/", "renders/")


def _refuse_foreign_folder(path: Path, shown: int = 5) -> None:
    """Raise :class:`RunDirError` if ``path`` is a folder without ``scene.toml`` that holds
    anything but an empty ``states/`` (a run stopped before its scene.toml); the message names
    the folder, up to ``shown`` of its entries, and the two ways out."""
    if not path.is_dir():
        return
    found = sorted(p.name + "/" * p.is_dir() for p in path.iterdir()
                   if not (p.name == "states" and p.is_dir() and not any(p.iterdir())))
    if not found:
        return
    more = f" and {len(found) - shown} more" if len(found) > shown else ""
    raise RunDirError(
        f"output folder {str(path)!r} is not empty and is not a femshell run folder (it has no "
        f"scene.toml); it holds {', '.join(found[:shown])}{more}. Choose another --out, or pass "
        f"--overwrite to write into it anyway: femshell's own files ({', '.join(RUN_FILES)}) "
        "are then replaced and every other file is left as it is")


def _same_scene(a: str, b: str) -> bool:
    """Two resolved scenes' texts describe the same scene: every key equal, a key that the
    older text lacks (added to femshell since) at its default -- so that a run folder written
    before a key existed resumes."""
    try:
        sa, sb = (dataclasses.replace(parse_scene(tomllib.loads(t)), source=None)
                  for t in (a, b))
    except (SceneError, tomllib.TOMLDecodeError):
        strip = lambda s: [ln for ln in s.splitlines() if not ln.startswith("# resolved scene")]
        return strip(a) == strip(b)
    return sa == sb
