"""Running a sweep's members on Dask: a LocalCluster by default, or a running scheduler.

Each member is one ordinary run folder ``DIR/members/<name>/`` written by
:func:`femshell.run.run_scene`, so ``femshell status`` and ``femshell render`` work on it.  The
members are plain function calls (``client.submit(run_member, ...)``), so a worker started as
``dask worker ADDRESS --nthreads 1`` runs them: no custom resources are needed.

On a LocalCluster the members are submitted largest first (longest first shortens the sweep),
and a member is submitted only while the estimates (:func:`member_memory`) of the members
running beside it fit the machine's memory: two large members never share a machine that cannot
hold both, yet one large member does not make the small ones wait for each other.
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from pathlib import Path

from femshell.io.rundir import RunDirError, _refuse_foreign_folder, read_summary
from femshell.sweep.gather import gather_results, read_table, sweep_figures, write_table
from femshell.sweep.spec import Member, Sweep

__all__ = ["BYTES_PER_TRIANGLE", "FINISHED", "admitted", "member_memory", "member_triangles",
           "memory_budget", "run_member", "run_sweep", "worker_count"]

#: peak resident memory of a member per mesh triangle (Morley + P2, the stability check of
#: every step and the onset bisection included): the slope of the peak RSS between the
#: tau = 50 (3.8k triangles, 313 MB) and tau = 188 (9.8k, 589 MB) members of paper-nt-scaling
BYTES_PER_TRIANGLE = 48_000

#: a member's memory before its mesh: the interpreter, numpy / scipy / scikit-fem, MKL
MEMBER_BASE_BYTES = 150_000_000

#: a member's summary statuses that count as finished: a scene with stability and no follow
#: stops at its located onset, which is what a threshold sweep asks of it
FINISHED = ("complete", "stopped at the onset")

#: one BLAS / PARDISO thread per member: two members must not fight over the same cores
THREAD_ENV = {"MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}

#: the marker that makes a folder a sweep folder (its --out may be reused with --resume)
SWEEP_FILE = "sweep.toml"


def member_triangles(scene) -> int:
    """Triangles of a member's mesh (built, not cached: a polar mesh takes a fraction of a
    second)."""
    from femshell.fem.mesh import polar_mesh
    from femshell.run import mesh_recipe

    return int(polar_mesh(mesh_recipe(scene)).t.shape[1])


def member_memory(scene) -> int:
    """Estimated peak memory of a member, bytes: :data:`MEMBER_BASE_BYTES` + its triangles x
    :data:`BYTES_PER_TRIANGLE` (the tau = 1888 member of paper-nt-scaling, 78k triangles:
    3.9 GB)."""
    return MEMBER_BASE_BYTES + member_triangles(scene) * BYTES_PER_TRIANGLE


def worker_count(smallest_bytes: int, requested: int | None = None) -> int:
    """Workers of a LocalCluster: ``requested``, or min(cores, available memory / the smallest
    member's estimate), at least 1 (which members may run together is :func:`admitted`'s
    decision)."""
    if requested:
        return int(requested)
    import psutil

    by_memory = psutil.virtual_memory().available // max(smallest_bytes, 1)
    return max(1, min(os.cpu_count() or 1, int(by_memory)))


def memory_budget() -> int:
    """Bytes the members of a LocalCluster may hold together: 90 % of the memory available now
    (the rest for the scheduler, the workers' own processes and the page cache)."""
    import psutil

    return int(0.9 * psutil.virtual_memory().available)


def admitted(estimate: int, running: list[int], budget: int | None) -> bool:
    """Whether a member of ``estimate`` bytes may start beside members of ``running`` bytes:
    always when nothing runs (a member larger than the budget runs alone) or without a budget
    (a remote scheduler: its workers manage their own memory), else if the sum fits."""
    return budget is None or not running or sum(running) + estimate <= budget


def run_member(scene, folder: str, resume: bool = False, overwrite: bool = False) -> dict:
    """Run one member into ``folder`` (on a worker); never raises for a member's failure.

    Returns ``dict(status, run_status, wall_s, error)``: ``status`` is "complete" for a member
    that finished (its summary status in :data:`FINISHED`), else "failed" with the error.
    """
    for key, value in THREAD_ENV.items():
        os.environ.setdefault(key, value)
    from femshell.run import ThresholdReached, run_scene

    t0 = time.perf_counter()
    error = None
    try:
        run_scene(scene, folder, resume=resume, overwrite=overwrite)
    except ThresholdReached:
        pass
    except Exception as err:  # noqa: BLE001 - a member's failure is reported, the rest go on
        error = f"{type(err).__name__}: {err}"
    try:
        run_status = read_summary(folder).get("status")
    except RunDirError:
        run_status = None
    finished = error is None and run_status in FINISHED
    return {"status": "complete" if finished else "failed", "run_status": run_status,
            "wall_s": time.perf_counter() - t0, "error": error}


def _member_state(folder: Path) -> str:
    """"finished", "resumable" (a run folder that did not finish) or "new"."""
    if not (folder / "scene.toml").is_file():
        return "new"
    try:
        status = read_summary(folder).get("status")
    except RunDirError:
        return "resumable"
    return "finished" if status in FINISHED else "resumable"


def prepare_out(sweep: Sweep, out: Path, resume: bool, overwrite: bool) -> None:
    """Make ``out`` the sweep's folder, with the rules of ``femshell run --out``: a folder that
    holds another sweep, or files but no sweep, is refused unless ``--resume`` / ``--overwrite``."""
    marker = out / SWEEP_FILE
    if marker.is_file():
        if not (resume or overwrite):
            raise RunDirError(f"output folder {str(out)!r} already holds a sweep: pass --resume "
                              "to continue it, --overwrite to run it again, or choose another "
                              "--out")
    elif resume:
        raise RunDirError(f"nothing to resume in {str(out)!r}: it has no {SWEEP_FILE}")
    elif not overwrite:
        _refuse_foreign_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "members").mkdir(exist_ok=True)
    if sweep.source:
        shutil.copyfile(sweep.source, marker)
    else:
        marker.write_text(f"name = {sweep.name!r}\n", encoding="utf-8")


def _client(scheduler: str | None, n_workers: int, memory_per_worker: int | None):
    """A dask.distributed Client: on ``scheduler``, or on a new LocalCluster of ``n_workers``
    processes of one thread each (loopback only, a free dashboard port)."""
    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.WARNING)  # one line per member instead
    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0",
                           memory_limit=memory_per_worker or "auto", env=dict(THREAD_ENV))
    return Client(cluster), cluster


def _bar(done: int, total: int, width: int = 30) -> str:
    filled = round(width * done / max(total, 1))
    return f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total}"


def run_sweep(sweep: Sweep, out, scheduler: str | None = None, workers: int | None = None,
              resume: bool = False, overwrite: bool = False, echo=print) -> list[dict]:
    """Run every member of ``sweep`` into ``out/members`` and gather ``out/table.csv`` and
    ``out/figures``; return the table's rows.  A failed member is reported, the rest go on."""
    from distributed import as_completed

    out = Path(out)
    t0 = time.perf_counter()
    prepare_out(sweep, out, resume, overwrite)
    results: dict[str, dict] = {}
    previous = read_table(out) if resume else {}
    todo: list[tuple[Member, bool]] = []
    for member in sweep.members:
        state = _member_state(out / "members" / member.name) if resume else "new"
        if state == "finished":
            results[member.name] = {"status": "complete", "skipped": True,
                                    "wall_s": previous.get(member.name, {}).get("wall_s")}
            echo(f"sweep: {member.name}: complete, skipped")
        else:
            todo.append((member, state == "resumable"))
    estimates = {m.name: member_memory(m.scene) for m, _ in todo}
    todo.sort(key=lambda item: -estimates[item[0].name])
    n = worker_count(min(estimates.values(), default=0), workers)
    budget = None if scheduler else memory_budget()
    write_table(out, sweep, gather_results(sweep, out, results))
    if todo:
        _submit_all(sweep, out, todo, results, (scheduler, n, budget, estimates), overwrite,
                    echo, as_completed)
    rows = gather_results(sweep, out, results)
    write_table(out, sweep, rows)
    own = sum(float(r["wall_s"]) for r in rows if r["wall_s"] != "")
    echo(f"sweep: {time.perf_counter() - t0:.1f} s of wall time; the members' own times sum "
         f"to {own:.1f} s")
    for path in sweep_figures(sweep, out, rows):
        echo(f"sweep: figure {path}")
    return rows


def _submit_all(sweep, out, todo, results, where, overwrite, echo, as_completed):
    """Submit ``todo`` (largest first) as workers and the memory budget allow, and gather each
    member as it finishes.  ``where = (scheduler, n_workers, budget, estimates)``."""
    scheduler, n, budget, estimates = where
    client, cluster = _client(scheduler, n, None if budget is None else budget)
    try:
        place = scheduler or f"a LocalCluster of {n} worker(s)"
        echo(f"sweep: {len(todo)} member(s) on {place}; dashboard {client.dashboard_link}")
        waiting, running, names = list(todo), {}, {}
        done = len(sweep.members) - len(todo)
        pool = as_completed()

        def submit_what_fits():
            # first fit, largest first: a member too large to start now does not hold back
            # the smaller ones behind it
            for item in list(waiting):
                if not scheduler and len(running) >= n:
                    break
                member, resumable = item
                if not admitted(estimates[member.name], list(running.values()), budget):
                    continue
                waiting.remove(item)
                folder = str((out / "members" / member.name).resolve())
                future = client.submit(run_member, member.scene, folder, resume=resumable,
                                       overwrite=overwrite and not resumable, pure=False,
                                       key=f"{sweep.name}-{member.name}-{time.time_ns()}")
                names[future.key] = member.name
                running[future.key] = estimates[member.name]
                pool.add(future)

        submit_what_fits()
        for future in pool:
            running.pop(future.key)
            name = names[future.key]
            results[name] = _member_result(future)
            done += 1
            echo(_member_line(name, results[name]))
            echo(f"sweep: {_bar(done, len(sweep.members))}")
            write_table(out, sweep, gather_results(sweep, out, results))
            submit_what_fits()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _member_result(future) -> dict:
    """A finished future's member result; a lost worker counts as the member's failure."""
    try:
        return future.result()
    except Exception as err:  # noqa: BLE001 - a lost worker: the member failed
        return {"status": "failed", "run_status": None, "wall_s": None,
                "error": f"{type(err).__name__}: {err}"}


def _member_line(name: str, result: dict) -> str:
    wall = f" in {result['wall_s']:.1f} s" if result.get("wall_s") is not None else ""
    line = f"sweep: {name}: {result['status']} ({result.get('run_status')}){wall}"
    if result.get("error"):
        line += f": {result['error']}"
    return line

