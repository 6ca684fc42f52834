"""The 2D onsets of a threshold sweep against the 1D near-threshold (NT) analysis.

Reads a folder written by ``femshell sweep paper-nt-scaling --out DIR`` (its ``table.csv``,
``nt_reference.json`` -- the 1D NT onset of each member's own cap, computed by the sweep's
gather -- and ``figures/nt-scaling.png``) and each member's ``summary.json`` and ``steps.csv``
(mesh size, Newton iterations and factorizations of the path's steps; the onset bisection's
solves are not in steps.csv), and writes into the report folder:

- ``table.md``: per tau the 2D delta_c and m_c beside the 1D NT delta_c and m_c, the relative
  error of delta_c, delta_c - delta_c^inf of both, the mesh, the member's wall time; the sweep's
  wall time against the sum of the members' own;
- copies of ``table.csv``, ``nt_reference.json``, ``sweep.toml`` and ``nt-scaling.png``.

The 2D onset of a member is the bracket's midpoint (``[wrinkling] onset_tol``); the 1D one is
bisected to 1e-6.  Run::

    femshell sweep paper-nt-scaling --out runs/nt-scaling
    python validation/nt_scaling.py runs/nt-scaling validation/reports/nt_scaling \\
        --sweep-wall 3160 [--extra RUN_FOLDER ...]

``--extra``: run folders of members rerun with other settings (another mesh layout, another
code), each a row of its own beside its 1D NT onset.
"""

import argparse
import csv
import pathlib
import shutil

from femshell.io.rundir import read_step_rows, read_summary


def member_facts(folder: pathlib.Path) -> dict:
    """Mesh size, onset bracket and solver counts of one member's run folder."""
    summary = read_summary(folder)
    rows = read_step_rows(folder)
    mesh = summary.get("mesh", {})
    onset = summary.get("onset") or {}
    return {"triangles": mesh.get("triangles"), "dofs": mesh.get("dofs"),
            "bracket": onset.get("bracket"),
            "newton": sum(int(r.get("newton_iterations") or 0) for r in rows),
            "factorizations": sum(int(r.get("factorizations") or 0) for r in rows)}


def _row(folder: pathlib.Path, ref: dict, label: str, wall: float) -> dict:
    """One comparison row: the run folder's 2D onset beside the 1D NT onset of its cap."""
    from femshell.io.scene import load_scene
    from femshell.sweep.gather import _nt_key

    scene = load_scene(folder / "scene.toml")
    summary = read_summary(folder)
    onset = summary.get("onset") or {}
    nt = ref.get(_nt_key(scene), {})
    d2, d1 = onset.get("delta_c"), nt.get("delta_c")
    return {"tau": scene.shell.tau, "m_max": scene.mesh.m_max, "label": label,
            "status": summary.get("status"), "d2": d2, "m2": onset.get("m_c"), "d1": d1,
            "m1": nt.get("m_c"), "inf": ref[f"delta_c_inf nu={scene.shell.nu!r}"],
            "err": (d2 / d1 - 1) if d2 and d1 else None, "wall": wall,
            **member_facts(folder)}


def comparison_rows(sweep_dir: pathlib.Path, extra=()) -> list[dict]:
    """One row per member of the sweep, then one per ``extra`` run folder (a member rerun with
    other settings), each beside the 1D NT onset of its own cap (computed where the sweep's
    cache lacks it, e.g. for a member without a 2D onset)."""
    from femshell.io.scene import load_scene
    from femshell.sweep.gather import nt_reference

    with open(sweep_dir / "table.csv", newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    folders = [sweep_dir / row["folder"] for row in table] + [pathlib.Path(e) for e in extra]
    ref = nt_reference(sweep_dir, [load_scene(f / "scene.toml") for f in folders])
    rows = [_row(sweep_dir / r["folder"], ref, "sweep", float(r["wall_s"] or 0)) for r in table]
    for folder in extra:
        folder = pathlib.Path(folder)
        summary = read_summary(folder)
        wall = sum((summary.get("timings") or {}).values())
        layout = load_scene(folder / "scene.toml").mesh.layout
        rows.append(_row(folder, ref, f"rerun: {folder.name} ({layout})", wall))
    return rows


def _fmt(value, spec):
    return "-" if value is None or value == "" else format(value, spec)


def report_markdown(rows: list[dict], sweep_wall: float | None, machine: str) -> str:
    """The report's table and the wall-time line."""
    header = ("| tau | run | m_max | triangles | dofs | 2D delta_c | 2D m_c | 1D NT delta_c | 1D NT m_c "
              "| delta_c error | 2D delta_c - inf | 1D delta_c - inf | path Newton "
              "| path factorizations | member s |")
    lines = [header, "|" + "---|" * 15]
    for r in rows:
        def minus(d, inf=r["inf"]):
            return None if d is None else d - inf

        lines.append(
            f"| {r['tau']:g} | {r['label']} | {r['m_max']} | {_fmt(r['triangles'], ',')} | "
            f"{_fmt(r['dofs'], ',')} | {_fmt(r['d2'], '.4f')} | {r['m2'] or '-'} | "
            f"{_fmt(r['d1'], '.4f')} | {r['m1'] or '-'} | {_fmt(r['err'], '+.2%')} | "
            f"{_fmt(minus(r['d2']), '.4f')} | {_fmt(minus(r['d1']), '.4f')} | {r['newton']} | "
            f"{r['factorizations']} | {r['wall']:.0f} |")
    own = sum(r["wall"] for r in rows if r["label"] == "sweep")
    tail = [(f"\nMachine: {machine}. delta_c^inf = {rows[0]['inf']:.4f} (membrane limit, "
             "`femshell.reference.axisym.delta_c_membrane`).")]
    if sweep_wall:
        tail.append(f"Wall time of the sweep {sweep_wall:,.0f} s against {own:,.0f} s of "
                    f"members run one after another ({own / sweep_wall:.2f}x).")
    return "\n".join(lines + tail) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=pathlib.Path)
    parser.add_argument("report_dir", type=pathlib.Path)
    parser.add_argument("--sweep-wall", type=float, help="the sweep's wall time, s (its log)")
    parser.add_argument("--extra", nargs="*", default=(), type=pathlib.Path,
                        help="run folders of members rerun with other settings")
    parser.add_argument("--machine", default="2-core AMD EPYC VM, 24 GB, one thread per member")
    args = parser.parse_args(argv)
    rows = comparison_rows(args.sweep_dir, args.extra)
    args.report_dir.mkdir(parents=True, exist_ok=True)
    for name in ("table.csv", "nt_reference.json", "sweep.toml", "figures/nt-scaling.png"):
        if (args.sweep_dir / name).is_file():
            shutil.copyfile(args.sweep_dir / name, args.report_dir / pathlib.Path(name).name)
    table = report_markdown(rows, args.sweep_wall, args.machine)
    (args.report_dir / "table.md").write_text(table, encoding="utf-8")
    print(table)


if __name__ == "__main__":
    main()
