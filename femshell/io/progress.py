"""Where a run is: ``femshell status DIR``.

The paper scenes run for hours, in several attempts joined by ``--resume``.  This module
reads a run folder -- ``summary.json``, ``steps.csv`` and, while there is work since the last
converged step, the record of ``states/pending.npz`` (not its states) -- and says where the run is:
the depth reached, the cost so far, the onset, the last steps, the attempt in progress, and the
pace of the last steps.  It never writes, so it may be called while the run goes on.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from femshell.io.rundir import read_pending, read_step_rows, read_summary

#: columns of the last steps' table, in this order, where the run has them
STEP_TABLE = (("step", "step", "d"), ("delta", "delta", ".6g"), ("newton", "newton_iterations", "d"),
              ("settled", "settled_iterations", "d"), ("residual", "residual", ".1e"),
              ("wall_s", "wall_s", ".0f"), ("failed_s", "failed_wall_s", ".0f"),
              ("neg", "negative_eigenvalues", "d"), ("kicks", "kicks", "d"),
              ("m", "wave_number", "d"))


def _number(value):
    """A steps.csv cell as a float (NaN where empty or not a number)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _truthy(value) -> bool:
    return str(value) in ("True", "true", "1")


def pending_attempt(record: dict) -> str:
    """One line on the work since the last converged step (:func:`femshell.solve.path.indent`'s
    ``on_pending`` record)."""
    failed = int(record.get("failed_attempts", 0))
    after = f", after {failed} failed attempt(s), {record.get('failed_wall_s', 0.0):.0f} s" \
        if failed else ""
    escape = record.get("escape")
    if escape is not None:
        return (f"kick {escape['kicks']}'s slide off the saddle at delta {record['target']:.6g}: "
                f"{escape['done']} iterations in, {record['attempt_s']:.0f} s{after}")
    if record.get("target") is not None:
        return (f"a retry slide from delta {record['delta']:.6g} to {record['target']:.6g}: "
                f"{record['done']} iterations in, {record['attempt_s']:.0f} s{after}")
    what = "a retry" if record.get("retry") else "an attempt"
    return (f"{what} from delta {record['delta']:.6g} with the step halved to "
            f"{record['step']:.3g}{after}")


def run_progress(run_dir, last: int = 5) -> dict:
    """Where the run in ``run_dir`` is.

    Parameters
    ----------
    run_dir : path
        A run folder (the ``--out`` of ``femshell run``).
    last : int, default 5
        The steps of the table and of the pace.

    Returns
    -------
    dict
        ``scene``, ``status``, ``depths`` (the scene's targets), ``saved`` (the depths saved),
        ``pressurize`` and ``indent`` (counts: ``steps``, ``newton``, ``factorizations``,
        ``wall_s``, ``failed_attempts``, ``failed_wall_s``), ``delta`` (the last converged
        depth, 0 before the indentation), ``onset`` (the summary's), ``steps`` (the last
        ``last`` indentation rows), ``pending`` (:func:`pending_attempt`, or None),
        ``wrinkles`` (per saved depth of ``wrinkles.csv``: ``rings``, ``wrinkled`` rings, their
        ``zone`` (innermost, outermost radius) and the wave numbers ``m`` counted), ``pace``
        (delta per second over those steps, failed attempts included), ``idle_s`` (seconds
        since ``steps.csv`` was last written).

    Raises
    ------
    femshell.io.rundir.RunDirError
        ``run_dir`` is not a run folder, or its summary is damaged.
    """
    run_dir = Path(run_dir)
    summary = read_summary(run_dir)
    steps, rows = run_dir / "steps.csv", read_step_rows(run_dir)
    stages = {}
    for stage in ("pressurize", "indent"):
        these = [r for r in rows if r.get("stage") == stage]
        total = {k: float(np.nansum([_number(r.get(k)) for r in these]))
                 for k in ("newton_iterations", "factorizations", "wall_s", "failed_attempts",
                           "failed_wall_s")}
        stages[stage] = dict(steps=len(these), newton=int(total["newton_iterations"]),
                             factorizations=int(total["factorizations"]),
                             wall_s=total["wall_s"], failed_attempts=int(total["failed_attempts"]),
                             failed_wall_s=total["failed_wall_s"])
    indent = [r for r in rows if r.get("stage") == "indent"]
    tail = indent[-last:] if last > 0 else []
    pace = None
    if tail:
        before = float(indent[-len(tail) - 1]["delta"]) if len(indent) > len(tail) else 0.0
        spent = float(np.nansum([_number(r.get("wall_s")) for r in tail])
                      + np.nansum([_number(r.get("failed_wall_s")) for r in tail]))
        if spent > 0:
            pace = (float(tail[-1]["delta"]) - before) / spent
    pending = read_pending(run_dir, states=False)
    parameters = summary.get("parameters", {})
    wrinkles = {}
    if (run_dir / "wrinkles.csv").is_file():
        from femshell.io.figures import _wrinkled_rows, read_wrinkles

        for delta, columns in read_wrinkles(run_dir / "wrinkles.csv").items():
            rho, m, _ = _wrinkled_rows(columns)
            wrinkles[delta] = dict(rings=len(columns["rho"]), wrinkled=len(rho),
                                   zone=(float(rho[0]), float(rho[-1])) if len(rho) else None,
                                   m=sorted({int(v) for v in m}))
    return dict(
        scene=summary.get("scene"), status=summary.get("status"),
        machine=summary.get("machine", {}), depths=list(parameters.get("depths", [])),
        saved=[float(r["delta"]) for r in indent if _truthy(r.get("saved"))],
        pressurize=stages["pressurize"], indent=stages["indent"],
        delta=float(indent[-1]["delta"]) if indent else 0.0, onset=summary.get("onset"),
        steps=tail, pending=None if pending is None else pending_attempt(pending), pace=pace,
        wrinkles=wrinkles,
        idle_s=time.time() - steps.stat().st_mtime if steps.is_file() else None,
        error=summary.get("error"))


def _cell(row, column, fmt):
    value = _number(row.get(column))
    if not np.isfinite(value):
        return "-"
    return format(int(value), fmt) if fmt == "d" else format(value, fmt)


def _hours(seconds):
    if seconds < 60:
        return f"{seconds:.0f} s"
    return f"{seconds / 3600:.2f} h" if seconds >= 3600 else f"{seconds / 60:.1f} min"


def describe_progress(progress: dict) -> str:
    """:func:`run_progress` as the text ``femshell status`` prints."""
    p = progress
    machine = p["machine"]
    lines = [f"{p['scene']}: {p['status']}"
             + (f" ({machine.get('processor')}, {machine.get('threads')})" if machine else "")]
    if p["error"]:
        lines.append(f"  error: {p['error']}")
    if p["idle_s"] is not None:
        lines.append(f"  steps.csv last written {_hours(p['idle_s'])} ago"
                     + (" (a run stopped without a signal also reads 'running')"
                        if p["status"] == "running" else ""))
    depths = p["depths"]
    if depths:
        lines.append(f"  depths {', '.join(f'{d:g}' for d in depths)}; saved "
                     f"{', '.join(f'{d:g}' for d in p['saved']) or 'none'} "
                     f"({len(p['saved'])} of {len(depths)})")
    for stage, name in (("pressurize", "pressure ramp"), ("indent", "indentation")):
        s = p[stage]
        if not s["steps"]:
            continue
        failed = (f" + {_hours(s['failed_wall_s'])} in {s['failed_attempts']} failed attempt(s)"
                  if s["failed_attempts"] else "")
        lines.append(f"  {name}: {s['steps']} steps, {s['newton']} Newton iterations, "
                     f"{s['factorizations']} factorizations, {_hours(s['wall_s'])}{failed}")
    if depths:
        lines.append(f"  delta = {p['delta']:.6g} of {depths[-1]:g} "
                     f"({100 * p['delta'] / depths[-1]:.0f} %)")
    onset = p["onset"]
    if onset:
        lines.append(f"  onset: delta_c = {onset.get('delta_c', float('nan')):.6g}, "
                     f"m_c = {onset.get('m_c')}")
    for delta, w in p["wrinkles"].items():
        if w["wrinkled"]:
            m = w["m"] if len(w["m"]) <= 6 else w["m"][:3] + ["..."] + w["m"][-2:]
            lines.append(f"  delta = {delta:g}: wrinkles on {w['wrinkled']} of {w['rings']} rings, "
                         f"{w['zone'][0]:.3g} < rho < {w['zone'][1]:.3g}, m = "
                         f"{', '.join(str(v) for v in m)}")
        else:
            lines.append(f"  delta = {delta:g}: no wrinkled ring of {w['rings']}")
    if p["pending"]:
        lines.append(f"  since the last converged step: {p['pending']}")
    if p["pace"] and depths and p["delta"] < depths[-1]:
        left = (depths[-1] - p["delta"]) / p["pace"]
        lines.append(f"  pace of the last {len(p['steps'])} steps: {1000 * p['pace']:.3g} in delta "
                     f"per 1000 s (delta = {depths[-1]:g} in ~{_hours(left)} at that pace, which "
                     "changes tenfold where a wrinkle pattern reorganizes)")
    if p["steps"]:
        columns = [(head, col, fmt) for head, col, fmt in STEP_TABLE
                   if any(r.get(col) not in (None, "") for r in p["steps"])]
        table = [[head for head, _, _ in columns]]
        table += [[_cell(r, col, fmt) for _, col, fmt in columns] for r in p["steps"]]
        widths = [max(len(row[i]) for row in table) for i in range(len(columns))]
        lines.append(f"  last {len(p['steps'])} indentation steps:")
        lines += ["    " + "  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in table]
    return "\n".join(lines) + "\n"
