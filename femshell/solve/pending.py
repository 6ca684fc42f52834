"""The work since a path's last converged step, kept so that a resumed run does not lose it.

:func:`femshell.solve.path.indent` hands a :class:`PendingAttempt` to its ``on_pending`` callback
after a failed attempt and at each checkpoint of a long solve;
:meth:`femshell.io.rundir.RunDir.save_pending` keeps it in ``states/pending.npz`` (its numbers
as one JSON record, its arrays beside it), and ``indent(start={"pending": ...})`` continues
from it: the same attempts follow as without the interruption.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

__all__ = ["PendingAttempt"]


@dataclass(eq=False)
class PendingAttempt:
    """One pending record: a failed attempt, a retry's checkpoint, or a saddle escape's.

    Depths ``δ`` are dimensionless, times in seconds, states global dof vectors
    ``(n_dofs,)``.  Which fields are set says which kind it is:

    - after a failed attempt: ``delta, step, retry, failed_attempts, failed_wall_s`` and
      ``state`` (a failed slide's last state, the halved retry's predictor) or None;
    - at a retry's checkpoint, also ``target`` (the attempt's depth), ``done`` and
      ``start_energy`` (its slide's), ``attempt_s`` and the checkpoint ``state``;
    - at a checkpoint of the follower's escape from a converged step's saddle: ``target``,
      ``attempt_s``, ``step_state`` (the step's solution), ``kept_state``, ``state`` and
      ``escape`` (the follower's checkpoint, with the step's Newton numbers under
      ``"newton"``).

    Read like the dict of string keys it replaces (``record["delta"]``, ``record.get``), for
    callers written against that.
    """

    delta: float                          # depth of the last converged step, the start
    step: float                           # the step length to try from there
    retry: bool = False                   # the next attempt is a retry after a capped one
    failed_attempts: int = 0              # failed attempts since the last converged step
    failed_wall_s: float = 0.0            # their time [s]
    state: np.ndarray | None = None       # the attempt's predictor / checkpoint state
    target: float | None = None           # the depth the attempt in progress goes to
    done: int | None = None               # iterations its slide had made
    start_energy: float | None = None     # the energy its slide started from
    attempt_s: float | None = None        # its time so far [s]
    step_state: np.ndarray | None = None  # an escape's converged step state
    kept_state: np.ndarray | None = None  # an escape's best state so far (None: the step's)
    escape: dict | None = None            # the follower's escape checkpoint

    #: the fields that are arrays (kept beside the JSON record in ``pending.npz``)
    ARRAYS: ClassVar[tuple[str, ...]] = ("state", "step_state", "kept_state")

    @classmethod
    def from_record(cls, record: Mapping | PendingAttempt) -> PendingAttempt:
        """A :class:`PendingAttempt` from a record of its field names (as saved); itself if it
        is one.  :class:`ValueError` names keys that are not fields."""
        if isinstance(record, cls):
            return record
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(record) - names)
        if unknown:
            raise ValueError(f"a pending record has unknown key(s) {', '.join(unknown)}: not "
                             "written by this femshell")
        given = {k: v for k, v in record.items() if v is not None}
        for name, kind in (("delta", float), ("step", float), ("retry", bool),
                           ("failed_attempts", int), ("failed_wall_s", float), ("target", float),
                           ("done", int), ("start_energy", float), ("attempt_s", float)):
            if name in given:
                given[name] = kind(given[name])
        return cls(**given)

    def numbers(self) -> dict[str, Any]:
        """The fields that are not arrays and not None, as saved in the JSON record."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in self.ARRAYS and getattr(self, f.name) is not None}

    def arrays(self) -> dict[str, np.ndarray]:
        """The array fields that are set."""
        return {name: getattr(self, name) for name in self.ARRAYS
                if getattr(self, name) is not None}

    def __getitem__(self, key: str):
        if key not in {f.name for f in dataclasses.fields(self)}:
            raise KeyError(key)
        return getattr(self, key)

    def get(self, key: str, default=None):
        value = self[key] if key in {f.name for f in dataclasses.fields(self)} else None
        return default if value is None else value
