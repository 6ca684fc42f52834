"""One scene, start to finish: mesh -> model -> pressurize -> indent -> outputs.

A scene runs only the stages it asks for (``docs/method.md``, "data flow"): a pressurize-only
scene stops after inflation; VTK files, wrinkle counts and pictures are computed only when
``[outputs]`` asks.
Every converged step is on disk as soon as it is computed (:class:`femshell.io.rundir.RunDir`), and
``resume=True`` continues from the last one.
"""

from __future__ import annotations

import logging
import os
import platform
import time
from pathlib import Path

import numpy as np

from femshell import __version__
from femshell.io.rundir import RunDir
from femshell.io.scene import Scene, resolved_m_max

__all__ = ["build_model", "mesh_recipe", "run_scene", "step_control"]

log = logging.getLogger(__name__)


class ThresholdReached(RuntimeError):
    """A scene with ``[outputs] stability`` and no ``[wrinkling] follow`` reached the wrinkling
    onset: the onset is located and in ``summary.json``; the message says how to go on."""


def mesh_recipe(scene: Scene):
    """The polar mesh recipe of a scene (:func:`femshell.fem.mesh.recipe_for`)."""
    from femshell.fem.mesh import recipe_for

    return recipe_for(
        scene.shell.cap_radius,
        resolved_m_max(scene),
        delta_max=max(scene.max_depth, 1.0),
        tau=scene.shell.tau,
        punch_radius=scene.indenter.radius if scene.indenter.kind == "flat" else None,
        elements_per_wavelength=scene.mesh.elements_per_wavelength,
        level=scene.mesh.level,
        punch_layer=scene.mesh.punch_layer,
        layout=scene.mesh.layout,
        first_sectors=scene.mesh.first_sectors,
        jitter=scene.mesh.jitter,
        seed=scene.mesh.seed,
        # the near-threshold band is refined only where a scene asks about wrinkles
        onset_band=(scene.wrinkling.follow or scene.outputs.stability
                    or scene.outputs.wrinkles),
    )


def build_model(scene: Scene):
    """Mesh (cached) and the FvK model of a scene; returns ``(mesh, model, constraints, info)``."""
    from femshell.fem.mesh import load_or_build, mesh_quality
    from femshell.fem.model import ShellModel

    t0 = time.perf_counter()
    recipe = mesh_recipe(scene)
    mesh = load_or_build(recipe)
    t1 = time.perf_counter()
    model = ShellModel(mesh, scene.shell.tau, scene.shell.nu, element=scene.mesh.element,
                       inplane=scene.mesh.inplane)
    constraints = model.clamped_edge()
    t2 = time.perf_counter()
    quality = mesh_quality(mesh)
    info = dict(element=model.element_name, inplane=scene.mesh.inplane, m_max=recipe.m_max,
                sectors=recipe.n_sectors, dofs=model.n_dofs, free_dofs=constraints.n_free,
                mesh_s=t1 - t0, model_s=t2 - t1, **quality)
    log.info("mesh: %d triangles, %d dofs (%s W, %s U), m_max %d with %d sectors; min angle "
             "%.2f deg; built in %.2f s + model %.2f s", quality["triangles"], model.n_dofs,
             model.element_name, scene.mesh.inplane, recipe.m_max, recipe.n_sectors,
             quality["min_angle"], t1 - t0, t2 - t1)
    return mesh, model, constraints, info


def _newton_options(scene: Scene) -> dict:
    """The scene's :class:`femshell.options.NewtonOptions` fields, as keywords for the solvers."""
    solver = scene.solver
    options = dict(rtol=solver.tol, max_iter=solver.max_iter,
                   rtol_stagnation=solver.rtol_stagnation,
                   chord_contraction=solver.chord_contraction)
    if solver.linear != "direct":
        options.update(linear=solver.linear, forcing_max=solver.forcing_max,
                       krylov_max_iter=solver.krylov_max_iter,
                       factor_precision=solver.factor_precision)
    return options


def step_control(scene: Scene):
    """The scene's :class:`femshell.options.StepControl` (``[solver]``'s step keys)."""
    from femshell.options import StepControl

    solver = scene.solver
    return StepControl(initial_step=solver.initial_step, min_step=solver.min_step,
                       max_step=solver.max_step, fast_iterations=solver.fast_iterations,
                       slow_iterations=solver.slow_iterations, growth=solver.step_growth,
                       shrink=solver.step_shrink,
                       first_attempt_max_iter=solver.first_attempt_max_iter)


def _machine() -> dict:
    """Where the run ran: platform, CPU model, CPU count, the thread setting, the solver."""
    from femshell.solve.linalg import resolve_backend

    processor = platform.processor()
    try:                                   # Linux: platform.processor() is often empty
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            processor = next((line.split(":", 1)[1].strip() for line in handle
                              if line.startswith("model name")), processor)
    except OSError:
        pass
    threads = next((f"{k}={os.environ[k]}" for k in ("MKL_NUM_THREADS", "OMP_NUM_THREADS")
                    if os.environ.get(k)), "default")
    return dict(platform=platform.platform(), processor=processor, cpus=os.cpu_count(),
                threads=threads, solver=resolve_backend("auto"))


def run_scene(scene: Scene, out: str | Path, resume: bool = False, overwrite: bool = False) -> dict:
    """Run ``scene`` into the folder ``out``; return the summary (also in ``summary.json``).

    Raises
    ------
    femshell.io.rundir.RunDirError
        ``out`` holds another run, or files but no run (no ``scene.toml``), and neither
        ``resume`` nor ``overwrite`` was asked.
    femshell.solve.newton.NewtonFailure, femshell.solve.path.PathFailure
        A step did not converge (the summary says where; converged steps are on disk).
    ThresholdReached
        A scene that asks for stability without following reached the onset (the summary
        says "stopped at the onset" and holds the onset).
    KeyboardInterrupt
        SIGINT/SIGTERM: the summary says "interrupted" and where.
    """
    if scene.solver.backend != "auto":
        os.environ["FEMSHELL_SOLVER"] = scene.solver.backend
    run = RunDir(out, scene, resume=resume, overwrite=overwrite)
    previous = {k: run.summary.pop(k) for k in ("interrupted_by", "last_step", "error")
                if k in run.summary}
    if previous:       # a resumed run: keep where the earlier attempt stopped, as history
        run.summary.setdefault("resumed_after", []).append(
            dict(status=run.summary.get("status"), **previous))
    t_start = time.perf_counter()
    timings = dict(run.summary.get("timings", {}))
    run.write_summary(
        femshell=__version__, status="running", scene=scene.name,
        machine=_machine(),
        parameters=dict(tau=scene.shell.tau, nu=scene.shell.nu,
                        cap_radius=scene.shell.cap_radius, indenter=scene.indenter.kind,
                        punch_radius=scene.indenter.radius, depths=list(scene.indenter.depths),
                        **({"l_p_m": scene.shell.physical.length_scale()}
                           if scene.shell.physical else {})),
        outputs_written=["scene.toml", "steps.csv", "summary.json"])
    try:
        mesh, model, constraints, info = build_model(scene)
        run.write_summary(mesh=info)
        x_p = _pressurized(scene, run, model, constraints, timings)
        if scene.indenter.kind != "none" and scene.solver.path == "dynamic":
            _dynamic_indentation(scene, run, model, constraints, x_p, timings)
        elif scene.indenter.kind != "none":
            _indentation(scene, run, model, constraints, x_p, timings)
    except ThresholdReached as err:
        run.write_summary(status="stopped at the onset", stopped=str(err),
                          last_step=run.rows[-1] if run.rows else None, timings=timings)
        raise
    except KeyboardInterrupt as err:
        last = run.rows[-1] if run.rows else None
        run.write_summary(status="interrupted", interrupted_by=str(err) or "SIGINT",
                          last_step=last, timings=timings)
        raise
    except Exception as err:
        last = run.rows[-1] if run.rows else None
        run.write_summary(status="failed", error=f"{type(err).__name__}: {err}", last_step=last,
                          timings=timings)
        raise
    timings["total_s"] = timings.get("total_s_before_resume", 0.0) + time.perf_counter() - t_start
    run.write_summary(status="complete", timings=timings)
    return run.summary


def _factorizations_since(count=None):
    """``counted()``: sparse factorizations made since the last call (the first: since now) --
    a step's Newton iterations, LM shifts that were raised, its stability check, bisection and
    eigen-solves: the cost unit of a path on one mesh (``steps.csv`` column); with ``count``
    (e.g. :func:`femshell.solve.krylov.krylov_count`) that count's difference instead."""
    from femshell.solve.linalg import factorization_count

    count = count or factorization_count
    last = [count()]

    def counted():
        now = count()
        n, last[0] = now - last[0], now
        return n

    return counted


def _pressurized(scene, run, model, constraints, timings) -> np.ndarray:
    """The pressurized state: computed, or read back from the run folder on resume."""
    from femshell.solve.krylov import krylov_count
    from femshell.solve.path import pressurize

    done = [r for r in run.rows if r.get("stage") == "pressurize"]
    if done and float(done[-1]["load"]) == 1.0:
        log.info("resume: pressurized state read from step %s", done[-1]["step"])
        return run.load_state(int(done[-1]["step"]))["state"]
    steps, y0 = scene.solver.pressure_steps, None
    if done:  # resume mid-ramp: the remaining load factors (as pressurize makes them), from
        # the last converged one, so that the ramp's rows and states are the clean run's
        last = float(done[-1]["load"])
        steps = [f for f in np.arange(1, steps + 1) / steps if f > last]
        y0 = constraints.restrict(run.load_state(int(done[-1]["step"]))["state"])
        log.info("resume: pressurization continues from load %g (step %s)", last,
                 done[-1]["step"])
    t0 = time.perf_counter()

    counted, krylov = _factorizations_since(), _factorizations_since(krylov_count)

    def on_step(record, x):
        run.add_step(dict(stage="pressurize", load=record["load_factor"], delta=0.0,
                          force=0.0, energy=record["energy"],
                          newton_iterations=record["newton_iterations"],
                          residual=record["residual"], wall_s=record["wall_s"],
                          factorizations=counted(), krylov=krylov()), state=x)

    result = pressurize(model, constraints, pressure_steps=steps, y0=y0,
                        on_step=on_step, **_newton_options(scene))
    timings["pressurize_s"] = time.perf_counter() - t0
    run.write_summary(timings=timings)
    return result.state


def _indentation(scene, run, model, constraints, x_p, timings) -> None:
    from femshell.solve.krylov import krylov_count
    from femshell.solve.path import indent
    from femshell.wrinkling.guard import OnsetCrossed

    rows = [r for r in run.rows if r.get("stage") == "indent"]
    start = _resume_start(scene, run, x_p, rows)
    t0 = time.perf_counter()
    outputs = StepOutputs(scene, run, model, constraints)
    follower = _follower(scene, run, model, constraints, x_p, rows) \
        or _guard(scene, run, model, constraints, x_p, rows)

    counted, krylov = _factorizations_since(), _factorizations_since(krylov_count)

    def on_step(record, x):
        record = dict(record, load=1.0)
        if follower is None:
            record.update(outputs.stability(record, x))
        record["factorizations"], record["krylov"] = counted(), krylov()
        run.add_step(record, state=x)
        onset = getattr(follower, "onset", None)
        if onset is not None and run.summary.get("onset") != onset:
            run.write_summary(onset=onset)
        if record.get("saved"):
            outputs.saved_step(record, x)

    try:
        indent(model, constraints, x_p, scene.indenter.depths, kind=scene.indenter.kind,
               punch_radius=scene.indenter.radius or None, control=step_control(scene),
               start=start, on_step=on_step, follower=follower, on_pending=run.save_pending,
               **_newton_options(scene))
    except OnsetCrossed as crossed:
        outputs.finish()                       # the figures of the steps before the onset
        _stop_at_onset(scene, run, model, constraints, x_p, crossed)
    finally:
        timings["indent_s"] = timings.get("indent_s", 0.0) + time.perf_counter() - t0
        run.write_summary(timings=timings)
    outputs.finish()


def _dynamic_indentation(scene, run, model, constraints, x_p, timings) -> None:
    """The ``[solver] path = "dynamic"`` indentation (:func:`femshell.solve.dynamic.
    dynamic_indent`): one ``steps.csv`` row per time step (no state file) and per polished
    saved depth (its state), the path's numbers in ``summary.json`` under ``dynamic``."""
    from femshell.io.rundir import RunDirError
    from femshell.solve.dynamic import dynamic_indent

    if any(r.get("stage") in ("indent", "dynamic") for r in run.rows):
        raise RunDirError(f"{str(run.path)!r}: a dynamic-relaxation run does not resume (its "
                          "velocities are not saved); rerun it with --overwrite")
    t0 = time.perf_counter()
    outputs = StepOutputs(scene, run, model, constraints)
    counted = _factorizations_since()

    def on_step(record, x):
        record = dict(record, load=1.0, factorizations=counted())
        run.add_step(record, state=x if record["stage"] == "indent" else None)
        if record.get("saved"):
            outputs.saved_step(record, x)

    try:
        result = dynamic_indent(model, constraints, x_p, scene.indenter.depths,
                                kind=scene.indenter.kind,
                                punch_radius=scene.indenter.radius or None,
                                options=scene.dynamic, on_step=on_step,
                                control=step_control(scene), **_newton_options(scene))
        run.write_summary(dynamic=result.summary())
        if result.ke_se_warnings:
            log.warning("dynamic: KE/SE exceeded %g on %d ramp step(s) (max %.3g): the states "
                        "are polished equilibria, but the path is not quasi-static",
                        scene.dynamic.ke_se_warn, result.ke_se_warnings, result.max_ke_se)
    finally:
        timings["indent_s"] = timings.get("indent_s", 0.0) + time.perf_counter() - t0
        run.write_summary(timings=timings)
    outputs.finish()


def _resume_start(scene, run, x_p, rows):
    """Where the indentation of a resumed run continues (``indent``'s ``start``): the last
    converged step, the one before it for the secant, and the pending attempt; None for a new
    run."""
    start = None
    if rows:
        last = rows[-1]
        start = dict(delta=float(last["delta"]), state=run.load_state(int(last["step"]))["state"],
                     step=float(last["next_step"]))
        if str(last.get("perturbed")) in ("True", "1", "true"):
            pass        # the step after a perturbed one uses the tangent predictor (as indent)
        elif len(rows) > 1:
            start.update(previous_delta=float(rows[-2]["delta"]),
                         previous_state=run.load_state(int(rows[-2]["step"]))["state"])
        else:
            start.update(previous_delta=0.0, previous_state=x_p)
        log.info("resume: indentation continues from delta = %g", start["delta"])
    pending = run.load_pending()
    if pending is not None:   # work since the last converged step: failed attempts, a slide
        here = start["delta"] if start is not None else 0.0
        if pending.delta != here:
            log.warning("resume: states/pending.npz is from delta = %s, not the last converged "
                        "step's %g: ignored", pending.delta, here)
        else:
            start = start or dict(delta=0.0, state=x_p, step=scene.solver.initial_step)
            start["pending"] = pending
    return start


def _guard(scene, run, model, constraints, x_p, rows):
    """The :class:`femshell.wrinkling.guard.StabilityGuard` of a scene that asks for stability
    but does not follow past the onset (None otherwise), its last stable steps restored on
    resume."""
    if not scene.outputs.stability or scene.wrinkling.follow:
        return None
    from femshell.wrinkling.guard import StabilityGuard

    guard = StabilityGuard(model, constraints, x_p, kind=scene.indenter.kind,
                           punch_radius=scene.indenter.radius or None)
    if rows:
        guard.previous, guard.stable = _last_stable_steps(run, x_p, rows)
    return guard


def _last_stable_steps(run, x_p, rows):
    """``(previous, last)`` as ``(delta, x)`` of the last two converged indentation ``rows``
    on disk (previous: the pressurized state at delta = 0 when there is one row), for a
    resumed run whose steps were all stable."""
    stable = [(float(r["delta"]), run.load_state(int(r["step"]))["state"]) for r in rows[-2:]]
    return (stable[0] if len(stable) > 1 else (0.0, x_p)), stable[-1]


def _stop_at_onset(scene, run, model, constraints, x_p, crossed):
    """Bisect the onset that ``crossed`` brackets, write it to ``summary.json`` and raise
    :class:`ThresholdReached` with the message for the user."""
    from femshell.wrinkling.guard import onset_of_crossing

    onset = onset_of_crossing(model, constraints, x_p, crossed, kind=scene.indenter.kind,
                              punch_radius=scene.indenter.radius or None,
                              tol=scene.wrinkling.onset_tol,
                              newton_options=dict(rtol=scene.solver.tol))
    run.write_summary(onset=onset)
    m_c = f"m_c = {onset['m_c']}" if onset["m_c"] > 0 else "m_c not found"
    raise ThresholdReached(
        f"the shell wrinkles at delta_c = {onset['delta_c']:.5g} ({m_c}; bracket "
        f"{onset['bracket'][0]:.6g}..{onset['bracket'][1]:.6g}), before the scene's deepest "
        f"depth {scene.max_depth:g}: past it the axisymmetric branch is unstable, so the run "
        f"stops there; every converged step up to delta = {crossed.stable[0]:.6g} is saved and "
        "the onset is in summary.json. To follow the shell past the onset onto the wrinkled "
        "branch, set [wrinkling] follow = true") from crossed


def _follower(scene, run, model, constraints, x_p, rows):
    """The :class:`femshell.wrinkling.BranchFollower` of a ``[wrinkling] follow`` scene (None
    otherwise), with its branch, last stable steps and onset restored from the run folder on
    resume."""
    if not scene.wrinkling.follow:
        return None
    from femshell.options import FollowOptions
    from femshell.wrinkling import BranchFollower

    w = scene.wrinkling
    state = dict(axisymmetric=True, stable=None, previous_stable=None)
    if rows:
        state["axisymmetric"] = all(r.get("branch", "axisymmetric") == "axisymmetric"
                                    and str(r.get("negative_eigenvalues", "0")) in ("0", "")
                                    for r in rows)
        if state["axisymmetric"]:
            state["previous_stable"], state["stable"] = _last_stable_steps(run, x_p, rows)
    run.write_summary(wrinkling=dict(follow=True, locate_onset=w.locate_onset,
                                     onset_tol=w.onset_tol, imperfection=w.imperfection,
                                     amplitude=w.amplitude, seed=w.seed,
                                     max_kicks=w.max_kicks))
    options = FollowOptions(onset_tol=w.onset_tol, max_kicks=w.max_kicks,
                            slide_max_iterations=w.slide_max_iterations,
                            asymmetry_tol=w.asymmetry_tol, neutral_eigenvalue=w.neutral_eigenvalue,
                            pair_tol=w.pair_tol, onset_trials=w.onset_trials)
    return BranchFollower(model, constraints, x_p, kind=scene.indenter.kind,
                          punch_radius=scene.indenter.radius or None,
                          imperfection=w.imperfection, amplitude=w.amplitude, seed=w.seed,
                          locate=w.locate_onset, eigen=scene.outputs.stability,
                          onset=run.summary.get("onset"), newton_options=_newton_options(scene),
                          options=options, **state)


class StepOutputs:
    """What a scene asks for at each converged / saved indentation step (and nothing else).

    - ``[outputs] stability``: the count of negative eigenvalues of the reduced tangent (inertia)
      and the lowest eigenvalue (Jacobi metric) of every step, as steps.csv columns.
    - ``[outputs] vtk``: one .vtu of P1 point fields per saved depth, indexed by ``shell.pvd``.
    - ``[outputs] wrinkles``: ring-by-ring wrinkle counts of each saved depth in ``wrinkles.csv``
      and the rings' azimuthal spectra of W and the MPS in ``spectra.npz``.
    - ``[outputs] plots``: figures and renders once the path is done.
    """

    def __init__(self, scene, run, model, constraints):
        self.scene, self.run, self.model = scene, run, model
        self.constraints = constraints
        self.series = None
        self.wrinkle_rows = []
        wr = run.path / "wrinkles.csv"
        if wr.exists():  # resume: keep the counts already written
            import csv

            with wr.open(newline="", encoding="utf-8") as f:
                self.wrinkle_rows = list(csv.DictReader(f))
        from femshell.io.spectra import SPECTRA_FILE, read_spectra

        self.spectra = read_spectra(run.path / SPECTRA_FILE)
        if scene.outputs.vtk:
            from femshell.io.export import VtkSeries

            self.series = VtkSeries(run.path, model.mesh.p, model.mesh.t)
            self._written("shell.pvd")
        self._catch_up()

    def _catch_up(self) -> None:
        """Resume: write the VTK step / wrinkle counts that an interruption left out.

        A saved step's state and ``steps.csv`` row are written before its outputs, so a run
        interrupted in between resumes after that step and would never write them.
        """
        for row in self.run.rows:
            if row.get("stage") != "indent" or str(row.get("saved")) != "True":
                continue
            delta = float(row["delta"])
            vtk = self.series is not None and not any(
                abs(t - delta) <= 1e-12 for t, _ in self.series.entries)
            wrinkles = self.scene.outputs.wrinkles and not any(
                abs(float(r["delta"]) - delta) <= 1e-12 for r in self.wrinkle_rows)
            if vtk or wrinkles:
                log.info("resume: writing the outputs of saved delta = %g", delta)
                state = self.run.load_state(int(row["step"]))["state"]
                self.saved_step(row, state, vtk=vtk, wrinkles=wrinkles)

    def _written(self, name):
        names = self.run.summary.setdefault("outputs_written", [])
        if name not in names:
            names.append(name)

    def stability(self, record, x) -> dict:
        if not self.scene.outputs.stability:
            return {}
        from femshell.solve.path import indenter_dofs
        from femshell.solve.stability import lowest_eigenpairs, negative_eigenvalue_count

        if getattr(self, "_indenter", None) is None:  # one Z for every step (cached reduction)
            dofs, _ = indenter_dofs(self.model, self.scene.indenter.kind,
                                    self.scene.indenter.radius or None)
            self._indenter = (dofs, self.constraints.with_prescribed(dofs, x[dofs]))
        dofs, prescribed = self._indenter
        cons = prescribed.with_values(dofs, x[dofs])
        K = self.model.reduce_tangent(self.model.tangent(x), cons)
        vals, _ = lowest_eigenpairs(K, k=2)
        return {"negative_eigenvalues": negative_eigenvalue_count(K),
                "lowest_eigenvalue": float(vals[0])}

    def saved_step(self, record, x, vtk=True, wrinkles=True) -> None:
        from femshell.post.fields import mps_rings, point_fields, wrinkles_of_state

        delta = float(record["delta"])
        out = self.scene.outputs
        if vtk and self.series is not None:
            self.series.write_step(delta, point_fields(self.model, x, out.fiber))
        if wrinkles and out.wrinkles:
            rings = mps_rings(self.model, x, delta, fiber=out.fiber, sampling=out.sampling)
            count = wrinkles_of_state(self.model, x, delta, rings=rings)
            self.wrinkle_rows = [r for r in self.wrinkle_rows
                                 if abs(float(r["delta"]) - delta) > 1e-12]
            self.wrinkle_rows += count.to_rows(delta=delta)
            self._write_wrinkles()
            self._write_spectra(x, delta, rings)
            zone = (count.inner_radius, count.outer_radius)
            log.info("wrinkles at delta %g: %d of %d rings wrinkled, zone %.3g..%.3g, m %s",
                     delta, int(count.wrinkled.sum()), count.rho.size, zone[0], zone[1],
                     sorted(set(count.m[count.wrinkled].tolist())) or "-")
        self.run.write_summary()

    def _write_wrinkles(self) -> None:
        import csv
        import io

        buf = io.StringIO()
        columns = list(self.wrinkle_rows[0]) if self.wrinkle_rows else ["delta", "rho", "m"]
        writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(self.wrinkle_rows)
        self.run.write_text("wrinkles.csv", buf.getvalue())
        self._written("wrinkles.csv")

    def _write_spectra(self, x, delta: float, rings) -> None:
        from femshell.io.scene import resolved_m_max
        from femshell.io.spectra import SPECTRA_FILE, state_spectra, write_spectra

        self.spectra = [e for e in self.spectra if abs(float(e["delta"]) - delta) > 1e-12]
        self.spectra.append(state_spectra(self.model, x, delta, resolved_m_max(self.scene),
                                          rings))
        write_spectra(self.run.path / SPECTRA_FILE, self.spectra)
        self._written(SPECTRA_FILE)

    def finish(self) -> None:
        if not self.scene.outputs.plots:
            return
        from femshell.io.figures import figures_for_run

        written = figures_for_run(self.run.path)
        if (self.run.path / "shell.pvd").exists():
            try:
                from femshell.io.render import render_run

                written += render_run(self.run.path)
            except RuntimeError as err:  # no off-screen OpenGL on this machine
                log.warning("renders skipped: %s", err)
        for p in written:
            self._written(str(Path(p).relative_to(self.run.path)))
        self.run.write_summary()
