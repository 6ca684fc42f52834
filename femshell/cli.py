"""Command line: ``femshell run [SCENE] [--out DIR] [--resume]``, ``femshell render DIR``,
``femshell status DIR``, ...

Every error a user can cause (a bad scene, an output folder in use, a step that does not converge)
ends with one clear line on stderr and a non-zero exit code, never a traceback; whatever was already
computed stays on disk.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from pathlib import Path

from femshell import __version__
from femshell.io.rundir import RunDirError, read_summary, write_atomic
from femshell.io.scene import SceneError, default_scene_path, load_scene, packaged_scenes, scene_to_toml

EXIT_USAGE = 2
EXIT_NOT_CONVERGED = 3
EXIT_INTERRUPTED = 130


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM during a run."""


def _on_signal(signum, frame):  # pragma: no cover - exercised by the interruption test
    raise Interrupted(signal.Signals(signum).name)


def _resolve_scene_path(arg: str | None) -> Path:
    if arg is None:
        return default_scene_path()
    path = Path(arg)
    # a file of that name wins; a folder of that name (e.g. a run's own folder, named after
    # its scene, in the working directory) is no scene file, so the packaged scene is meant
    if not path.is_file() and arg in packaged_scenes():
        return packaged_scenes()[arg]
    return path


def _cmd_run(args) -> int:
    from .run import run_scene  # heavy imports only when running

    scene = load_scene(_resolve_scene_path(args.scene))
    out = Path(args.out) if args.out else Path("runs") / scene.name
    previous = signal.signal(signal.SIGTERM, _on_signal)  # SIGTERM ends the run as Ctrl-C does
    try:
        summary = run_scene(scene, out, resume=args.resume, overwrite=args.overwrite)
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f"femshell: {summary.get('status', 'done')}; results in {out}")
    return 0


def _run_folder(arg: str) -> tuple[Path, dict]:
    """The run folder ``arg`` and its summary; :class:`RunDirError` if it is not a run's folder."""
    return Path(arg), read_summary(arg)


def _renders(run_dir: Path) -> list[Path]:
    """Off-screen renders of every saved step of ``run_dir``; ``[]`` (with a message) if impossible.

    Parameters
    ----------
    run_dir
        A run folder with ``shell.pvd``, the VTK series written with ``[outputs] vtk = true``.

    Returns
    -------
    list of Path
        One PNG per saved step in ``run_dir / "renders"``; empty when this machine cannot render
        off screen (the message on stderr says how to fix it).
    """
    from femshell.io.render import render_run

    try:
        return render_run(run_dir)
    except RuntimeError as err:  # no off-screen OpenGL context here
        print(f"femshell: renders skipped: {err}", file=sys.stderr)
        return []


def _record_outputs(run_dir: Path, summary: dict, written: list[Path]) -> None:
    """Add the files written to ``summary.json``'s ``outputs_written`` (relative to the run)."""
    names = summary.setdefault("outputs_written", [])
    for p in written:
        name = Path(p).relative_to(run_dir).as_posix()
        if name not in names:
            names.append(name)
    write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")


def _cmd_render(args) -> int:
    """(Re)write the figures and off-screen renders of an existing run folder."""
    run_dir, summary = _run_folder(args.dir)
    has_series = (run_dir / "shell.pvd").is_file()
    if args.renders_only and not has_series:
        raise RunDirError(f"{str(run_dir)!r} has no shell.pvd, so there is nothing to render: "
                          "renders need [outputs] vtk = true in the scene (rerun it with "
                          "--overwrite), or drop --renders-only to write the figures")
    written: list[Path] = []
    try:
        if not args.renders_only:
            from femshell.io.figures import figures_for_run

            written += figures_for_run(run_dir)
        if not args.figures_only:
            if has_series:
                written += _renders(run_dir)
            else:
                print(f"femshell: no renders: {run_dir} has no shell.pvd; renders need "
                      "[outputs] vtk = true in the scene (figures only)", file=sys.stderr)
    except (ValueError, KeyError, OSError) as err:  # a damaged or foreign file in the folder
        raise RunDirError(f"cannot draw the run in {str(run_dir)!r}: {err}; its files may be "
                          "damaged: rerun the scene with --overwrite") from err
    if written:
        _record_outputs(run_dir, summary, written)
    for p in written:
        print(p)
    print(f"femshell: {len(written)} file(s) written in {run_dir}", file=sys.stderr)
    return 0


def _cmd_status(args) -> int:
    """Where the run in DIR is (it may be running)."""
    from femshell.io.progress import describe_progress, run_progress

    sys.stdout.write(describe_progress(run_progress(args.dir, last=args.steps)))
    return 0


def _cmd_check(args) -> int:
    scene = load_scene(_resolve_scene_path(args.scene))
    sys.stdout.write(scene_to_toml(scene))
    return 0


def _cmd_scenes(args) -> int:
    for name, path in packaged_scenes().items():
        print(f"{name:24s} {path}")
    return 0


def _cmd_sweep(args) -> int:
    """Run a sweep's members on Dask and gather table.csv and the figures."""
    from femshell.sweep.execute import run_sweep
    from femshell.sweep.spec import load_sweep, resolve_sweep_path

    sweep = load_sweep(resolve_sweep_path(args.sweep))
    out = Path(args.out) if args.out else Path("runs") / sweep.name
    rows = run_sweep(sweep, out, scheduler=args.scheduler, workers=args.workers,
                     resume=args.resume, overwrite=args.overwrite)
    failed = [r["folder"] for r in rows if r["status"] != "complete"]
    print(f"femshell: sweep {sweep.name}: {len(rows) - len(failed)} of {len(rows)} member(s) "
          f"complete; table in {out / 'table.csv'}")
    return EXIT_NOT_CONVERGED if failed else 0


def _cmd_sweeps(args) -> int:
    from femshell.sweep.spec import packaged_sweeps

    for name, path in packaged_sweeps().items():
        print(f"{name:24s} {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="femshell",
        description="FvK shallow-shell finite elements: pressurize, indent, wrinkle.")
    parser.add_argument("--version", action="version", version=f"femshell {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log every Newton iteration")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scene (default: the packaged default scene)")
    run.add_argument("scene", nargs="?", help="scene file (TOML) or packaged scene name")
    run.add_argument("--out", help="output folder (default: runs/<scene name>)")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out from its last converged step")
    run.add_argument("--overwrite", action="store_true",
                     help="replace the results already in --out, or write into a folder "
                          "that is not a run's (its files other than femshell's are left as "
                          "they are)")
    run.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                     help="log every Newton iteration (as femshell -v run)")
    run.set_defaults(func=_cmd_run)

    render = sub.add_parser(
        "render", help="(re)write the figures and off-screen renders of a run folder",
        description="Write the matplotlib figures (figures/) and the off-screen pyvista renders "
                    "of every saved step (renders/, needs the VTK series: [outputs] vtk = true) "
                    "of the run in DIR, and print the files written.")
    render.add_argument("dir", metavar="DIR", help="a run folder (the --out of femshell run)")
    only = render.add_mutually_exclusive_group()
    only.add_argument("--figures-only", action="store_true", help="write the figures only")
    only.add_argument("--renders-only", action="store_true", help="write the renders only")
    render.set_defaults(func=_cmd_render)

    status = sub.add_parser(
        "status", help="where a run is: depth, cost, onset, the attempt in progress",
        description="Read the run folder DIR (summary.json, steps.csv, states/pending.npz) and "
                    "print where the run is: the depth reached and the cost so far, the onset, "
                    "the work since the last converged step, the pace of the last steps and a "
                    "table of them.  Only reads: safe while the run goes on.")
    status.add_argument("dir", metavar="DIR", help="a run folder (the --out of femshell run)")
    status.add_argument("--steps", type=int, default=5, metavar="N",
                        help="the last N indentation steps in the table and the pace (default 5)")
    status.set_defaults(func=_cmd_status)

    check = sub.add_parser("check", help="validate a scene and print it with every default")
    check.add_argument("scene", nargs="?", help="scene file (TOML) or packaged scene name")
    check.set_defaults(func=_cmd_check)

    scenes = sub.add_parser("scenes", help="list the packaged scenes")
    scenes.set_defaults(func=_cmd_scenes)

    sweep = sub.add_parser(
        "sweep", help="run a family of scenes (a sweep file) on Dask",
        description="Run every member of SWEEP (a sweep file or a packaged sweep's name) as a "
                    "run folder in DIR/members/, on a Dask LocalCluster or on --scheduler, "
                    "and gather DIR/table.csv and DIR/figures/.")
    sweep.add_argument("sweep", metavar="SWEEP", help="sweep file (TOML) or packaged sweep name")
    sweep.add_argument("--out", help="output folder (default: runs/<sweep name>)")
    sweep.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://...) instead of a LocalCluster")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="LocalCluster workers (default: the cores; members start while "
                            "their memory estimates fit)")
    sweep.add_argument("--resume", action="store_true",
                       help="skip the complete members in --out and resume the others")
    sweep.add_argument("--overwrite", action="store_true",
                       help="run again into a sweep folder, or write into a folder that is "
                            "not a sweep's")
    sweep.set_defaults(func=_cmd_sweep)

    sweeps = sub.add_parser("sweeps", help="list the packaged sweeps")
    sweeps.set_defaults(func=_cmd_sweeps)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(message)s", stream=sys.stderr)
    for noisy in ("matplotlib", "PIL", "skfem"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    try:
        return args.func(args)
    except (SceneError, RunDirError) as err:
        print(f"femshell: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("femshell: interrupted; every converged step is on disk (resume with --resume)",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as err:  # noqa: BLE001 - last line of defence: one clear line
        from femshell.solve.newton import NewtonFailure
        from femshell.solve.path import PathFailure

        from femshell.run import ThresholdReached

        if isinstance(err, ThresholdReached):
            print(f"femshell: stopped: {err}", file=sys.stderr)
            return EXIT_NOT_CONVERGED
        if isinstance(err, (NewtonFailure, PathFailure)):
            print(f"femshell: error: {err}", file=sys.stderr)
            return EXIT_NOT_CONVERGED
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
