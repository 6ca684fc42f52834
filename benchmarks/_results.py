"""Where the benchmarks write their results: ``benchmarks/results/<name>.json``."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_result(name: str, data: dict) -> Path:
    """Write ``data`` as ``results/<name>.json`` (indented), say so, and return the path."""
    path = RESULTS / f"{name}.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(data, indent=2))
    print(f"wrote {path}")
    return path


def cpu_name() -> str:
    """The processor's model name (``/proc/cpuinfo``), else what :mod:`platform` says: the
    machine each benchmark table names once."""
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":")[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def machine() -> dict:
    """``cpu_name()``, the core count and the load average, for a result's JSON."""
    return {"cpu": cpu_name(), "cores": os.cpu_count(), "load_average": os.getloadavg()}
