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
        --sweep-wall 5400
"""

import argparse
import csv
import json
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


def comparison_rows(sweep_dir: pathlib.Path) -> list[dict]:
    """One row per member: the 2D onset beside the cached 1D NT onset of the same cap."""
    with open(sweep_dir / "table.csv", newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    ref = json.loads((sweep_dir / "nt_reference.json").read_text(encoding="utf-8"))
    inf = ref["delta_c_inf nu=0.3"]
    out = []
    for row in table:
        tau = float(row["shell.tau"])
        nt = next((v for k, v in ref.items() if isinstance(v, dict) and v.get("tau") == tau), {})
        facts = member_facts(sweep_dir / row["folder"])
        d2 = float(row["delta_c"]) if row["delta_c"] else None
        d1 = nt.get("delta_c")
        out.append(dict(tau=tau, m_max=row["mesh.m_max"], status=row["run_status"], d2=d2,
                        m2=row["m_c"], d1=d1, m1=nt.get("m_c"), inf=inf,
                        err=(d2 / d1 - 1) if d2 and d1 else None,
                        wall=float(row["wall_s"] or 0), **facts))
    return out


def _fmt(value, spec):
    return "-" if value is None or value == "" else format(value, spec)


def report_markdown(rows: list[dict], sweep_wall: float | None, machine: str) -> str:
    """The report's table and the wall-time line."""
    header = ("| tau | m_max | triangles | dofs | 2D delta_c | 2D m_c | 1D NT delta_c | 1D NT m_c "
              "| delta_c error | 2D delta_c - inf | 1D delta_c - inf | path Newton "
              "| path factorizations | member s |")
    lines = [header, "|" + "---|" * 14]
    for r in rows:
        def minus(d, inf=r["inf"]):
            return None if d is None else d - inf

        lines.append(
            f"| {r['tau']:g} | {r['m_max']} | {_fmt(r['triangles'], ',')} | "
            f"{_fmt(r['dofs'], ',')} | {_fmt(r['d2'], '.4f')} | {r['m2'] or '-'} | "
            f"{_fmt(r['d1'], '.4f')} | {r['m1'] or '-'} | {_fmt(r['err'], '+.2%')} | "
            f"{_fmt(minus(r['d2']), '.4f')} | {_fmt(minus(r['d1']), '.4f')} | {r['newton']} | "
            f"{r['factorizations']} | {r['wall']:.0f} |")
    own = sum(r["wall"] for r in rows)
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
    parser.add_argument("--machine", default="2-core AMD EPYC VM, 24 GB, one thread per member")
    args = parser.parse_args(argv)
    rows = comparison_rows(args.sweep_dir)
    args.report_dir.mkdir(parents=True, exist_ok=True)
    for name in ("table.csv", "nt_reference.json", "sweep.toml", "figures/nt-scaling.png"):
        if (args.sweep_dir / name).is_file():
            shutil.copyfile(args.sweep_dir / name, args.report_dir / pathlib.Path(name).name)
    table = report_markdown(rows, args.sweep_wall, args.machine)
    (args.report_dir / "table.md").write_text(table, encoding="utf-8")
    print(table)


if __name__ == "__main__":
    main()
