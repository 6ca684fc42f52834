"""Stress-test matrix of the 2D solver: tau x nu x element x indenter x depth x mesh.

Every cell pressurizes the clamped cap and indents it through the library path
(:func:`femshell.solve.path.pressurize`, :func:`femshell.solve.path.indent`, with ``on_step`` callbacks), with
the solver settings of :class:`femshell.io.scene.SolverSpec` (defaults unless the cell says otherwise).
The cell's scene is validated by :func:`femshell.io.scene.parse_scene`.  Nothing of the solver is
re-implemented: two thin, temporary instruments observe it while a cell runs (and are removed after):

* ``femshell.solve.path.newton`` is wrapped, so that every Newton solve's ``history`` (also of the failed
  attempts, from :class:`femshell.solve.newton.NewtonFailure`) is kept, and every state it returns is
  checked for NaN/Inf before ``indent``/``pressurize`` can save it (a non-finite state stops the
  cell with :class:`NonFiniteState`, reported, never saved);
* ``femshell.solve.linalg.SparseSolver._factorize`` (behind ``factorize`` and
  ``factorize_equilibrated``) is wrapped, so that the PARDISO statistics of every
  factorization (perturbed pivots, inertia) are counted.

Recorded per cell: status (``converged``, or the failure message verbatim with its type), saved
steps, continuation steps, Newton iterations (accepted solves, and those of failed attempts),
wall time, the largest energy rise over an accepted Newton step (relative, ``(E_k - E_{k-1}) /
max(1, |E_{k-1}|)``, the scale of the line search's round-off band ``1e3 eps``), non-finite values
(states, energies, residuals, forces), the largest final scaled residual (whether some step was
accepted by the round-off *stagnation* test above ``rtol``), the factorization statistics, the
conditioning of the reduced tangent at the last state (1-norm condition estimates
``||A||_1 ||A^-1||_1`` via :func:`scipy.sparse.linalg.onenormest`, of ``K_y`` and of the
equilibrated ``S K_y S`` that Newton factorizes, the range of ``|diag K_y|``, the inertia), the
force at every saved depth and its relative difference to the 1D axisymmetric solver
(:func:`femshell.reference.axisym.indentation_path`; valid while the 2D state is axisymmetric, which the
wrinkle counter :func:`femshell.post.fields.wrinkles_of_state` checks at the last state).

The tolerance study (group ``tolerance``) reruns the stiffest cells (tau = 1e4 and 1888, Morley,
point and flat) with ``[solver] tol`` = 1e-10 and pairs them with their tol = 1e-9 cells: relative
changes of force, energy, pressurized energy and wrinkle counts.

Groups: ``tau_nu`` (every tau x nu, Morley, point, to delta = 5), ``element_indenter`` (tau = 188,
1888, 1e4 x Morley/Argyris x point/flat, to delta = 3; trimmed to the compute budget, see
:func:`matrix`), ``tolerance``, ``coarse_fine`` (level -1 against the level -2 cells), ``deep``
(delta = 60 at tau = 188 and 1e4).  Every cell has a wall-time budget (``Cell.budget_s``): past
it the cell stops and is reported as stopped, not as a solver failure; ``--max-minutes`` bounds
the whole run (cells not started are listed as not run).

All cells use the paper's dimensionless cap L / l_p = 14.967 (the tau = 188 cap) at every tau, and
``m_max = 24`` (coarse meshes: the cells test the solver, they do not resolve wrinkles).

    python validation/stress_matrix.py [--quick] [--group GROUP ...] [--out DIR] [--list]
        [--merge [--skip-done]] [--skip CELL ...] [--max-minutes M] [--render]

``--quick`` (~2 min) writes ``report_quick.{md,json}``, the full matrix ``report.{md,json}`` in
``validation/reports/stress_matrix/``.  Measured here (2-core VM shared with other runs): the
full matrix needs ~25 min of cell time; the committed report was made in two invocations
(``--merge --skip-done``) with the tau = 1e4 deep cell skipped.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from femshell.solve.newton import NOISE_CEILING

CAP = 0.8 / 0.05345224838248488      # L / l_p of the paper's cap at 1 kPa (14.967)
PUNCH = 0.005 / 0.05345224838248488  # the 5 mm flat punch (0.0935 l_p)
EPS = np.finfo(float).eps
ROUNDOFF_BAND = 1e3 * EPS            # femshell.solve.newton accepts a "flat" energy change within this,
# and up to NOISE_CEILING times it where its quadratic model predicts a change below it (noise)
NOISE_BAND = NOISE_CEILING * ROUNDOFF_BAND
OUT = Path(__file__).resolve().parent / "reports" / "stress_matrix"


@dataclasses.dataclass(frozen=True)
class Cell:
    """One case of the matrix."""

    group: str
    tau: float
    nu: float = 0.3
    element: str = "morley"
    indenter: str = "point"
    depths: tuple = (1.0, 2.0, 5.0)
    level: int = -2
    m_max: int = 24
    mesh_delta: float | None = None   # delta_max of the mesh recipe (None: the deepest depth)
    tol: float = 1e-9
    max_iter: int = 40
    max_step: float = 1.0
    budget_s: float = 240.0           # wall-time budget: the cell stops (reported) beyond it
    stability: bool = False           # [outputs] stability without [wrinkling] follow: the run
    # stops at the onset (femshell.wrinkling.guard), reported as status "onset"

    @property
    def name(self):
        tau = f"{self.tau:g}"
        s = (f"tau={tau} nu={self.nu:g} {self.element} {self.indenter} d={self.depths[-1]:g} "
             f"L{self.level}")
        if self.mesh_delta is not None:
            s += f" meshd={self.mesh_delta:g}"
        if self.tol != 1e-9:
            s += f" tol={self.tol:g}"
        if self.stability:
            s += " stability"
        return s

    def scene_dict(self):
        ind = {"kind": self.indenter, "depths": list(self.depths)}
        if self.indenter == "flat":
            ind["radius"] = PUNCH
        return {"name": self.name.replace(" ", "_"),
                "shell": {"tau": float(self.tau), "nu": self.nu, "cap_radius": CAP},
                "indenter": ind,
                "mesh": {"element": self.element, "m_max": self.m_max, "level": self.level},
                "solver": {"tol": self.tol, "max_iter": self.max_iter,
                           "max_step": self.max_step},
                "outputs": {"stability": self.stability}}


# ---------------------------------------------------------------------------------- the matrix

TAUS = (1.0, 10.0, 188.0, 1888.0, 1e4)
NUS = (0.0, 0.3, 0.49)


def matrix(quick=False):
    """The cells, by group (see the module docstring and report.md)."""
    cells = []
    if quick:
        cells += [Cell("quick", 188.0, depths=(1.0, 2.0)),
                  Cell("quick", 1e4, depths=(1.0, 2.0)),
                  Cell("quick", 1888.0, indenter="flat", depths=(1.0, 2.0)),
                  Cell("quick", 188.0, nu=0.49, element="argyris", depths=(1.0, 2.0))]
        cells += [Cell("tolerance", 1e4, depths=(1.0, 2.0), tol=1e-10)]  # pairs the 2nd
        return cells
    # A: every tau x nu, Morley, point, coarse, to delta = 5
    cells += [Cell("tau_nu", tau, nu) for tau in TAUS for nu in NUS]
    # B: stiff taus x element x indenter, to delta = 3 (just past the membrane-limit threshold
    # 2.52); Morley/point is in A.  Trimmed to the compute budget of a shared 2-core machine
    # (an Argyris cell at tau = 1e4 costs ~4 min to delta = 3 here): tau = 1888 without
    # Argyris/flat, tau = 1e4 Argyris/point to delta = 2 only
    cells += [Cell("element_indenter", 188.0, 0.3, el, ind, depths=B_DEPTHS)
              for el, ind in B_PAIRS]
    cells += [Cell("element_indenter", 1888.0, 0.3, "morley", "flat", depths=B_DEPTHS),
              Cell("element_indenter", 1888.0, 0.3, "argyris", "point", depths=B_DEPTHS,
                   budget_s=120.0),
              Cell("element_indenter", 1e4, 0.3, "morley", "flat", depths=B_DEPTHS),
              Cell("element_indenter", 1e4, 0.3, "argyris", "point", depths=(1.0, 2.0),
                   budget_s=90.0)]
    # C: deep indentation (tau = 1e4: the mesh's fine zone is sized for delta = 5, else 77k
    # triangles at level -2)
    deep = (2.0, 5.0, 15.0, 30.0, 60.0)
    cells += [Cell("deep", 188.0, depths=deep, max_step=2.0, budget_s=180.0),
              Cell("deep", 1e4, depths=deep, mesh_delta=5.0, max_step=2.0, budget_s=200.0)]
    # D: coarse vs fine (level -2 is in A)
    cells += [Cell("coarse_fine", 188.0, depths=(1.0, 2.0), level=-1)]
    # E: stability asked, no follower, past the onset: the run must stop there, located
    cells += past_onset_cells()
    return cells


def past_onset_cells():
    """Cells with ``[outputs] stability`` and no follower, indented past the onset (point and
    flat indenter; level -1, since the coarsest meshes lock and move the onset past delta = 5)."""
    return [Cell("past_onset", 188.0, depths=(2.0, 4.0), level=-1, stability=True),
            Cell("past_onset", 188.0, indenter="flat", depths=(2.0, 4.0), level=-1,
                 stability=True)]


B_DEPTHS = (1.0, 2.0, 3.0)
B_PAIRS = (("morley", "flat"), ("argyris", "point"), ("argyris", "flat"))


def tolerance_cells():
    """The tolerance study: the stiffest cells rerun at tol / 10 = 1e-10 (their tol = 1e-9 runs
    are in groups A and B)."""
    return [Cell("tolerance", 1e4, tol=1e-10), Cell("tolerance", 1888.0, tol=1e-10),
            Cell("tolerance", 1e4, indenter="flat", depths=B_DEPTHS, tol=1e-10)]


# ---------------------------------------------------------------------------------- instruments


class BudgetExceeded(RuntimeError):
    """The cell ran past its wall-time budget (raised from ``on_step``; not a solver failure)."""


class NonFiniteState(RuntimeError):
    """A Newton solve produced a NaN/Inf state, energy or residual (the cell is stopped before
    ``indent``/``pressurize`` can save it)."""


def energy_rises(history):
    """Relative energy rises ``(E_k - E_{k-1}) / max(1, |E_{k-1}|)`` over the accepted steps of one
    Newton history (the records after the initial one); an empty array for <= 1 record."""
    e = np.array([h["energy"] for h in history], dtype=float)
    if e.size < 2:
        return np.zeros(0)
    return (e[1:] - e[:-1]) / np.maximum(1.0, np.abs(e[:-1]))


def history_finite(history):
    """Whether every energy and residual of a Newton history is finite."""
    return all(math.isfinite(h["energy"]) and math.isfinite(h["residual"]) for h in history)


class Instruments:
    """Observes the Newton solves and factorizations of one cell (see the module docstring)."""

    def __init__(self):
        self.solves = 0
        self.failed_solves = 0
        self.iterations = 0
        self.failed_iterations = 0
        self.max_rise = -math.inf     # largest relative energy rise over accepted steps
        self.rise_steps = 0           # accepted steps where the energy rose at all
        self.nonfinite = []           # descriptions
        self.max_final_residual = 0.0
        self.stagnation_exits = 0     # solves "converged" with residual > rtol (round-off test)
        self.max_shift = 0.0
        self.factorizations = 0
        self.perturbed = 0            # factorizations with perturbed pivots
        self.perturbed_max = 0
        self.last = None              # (problem, y) of the last converged solve
        self.deadline = None          # perf_counter time beyond which no new solve starts
        self.failures = []            # messages of the failed Newton solves (indent halves on)

    def _history(self, history):
        rises = energy_rises(history)
        if rises.size:
            self.max_rise = max(self.max_rise, float(np.nanmax(rises)) if np.isfinite(rises).any()
                                else math.inf)
            self.rise_steps += int(np.sum(rises > 0))
        if not history_finite(history):
            self.nonfinite.append(f"non-finite energy/residual in a Newton history "
                                  f"(solve {self.solves})")
        self.max_shift = max([self.max_shift] + [h["shift"] for h in history])

    @contextlib.contextmanager
    def installed(self):
        import femshell.solve.linalg as linalg
        import femshell.solve.path as path
        import femshell.wrinkling.guard as guard
        from femshell.solve.newton import NewtonFailure

        real_newton, real_factorize = path.newton, linalg.SparseSolver._factorize
        inst = self

        def newton(problem, y0, **options):
            if inst.deadline is not None and time.perf_counter() > inst.deadline:
                raise BudgetExceeded(f"wall-time budget exceeded before Newton solve "
                                     f"{inst.solves + 1} (stopped by the stress matrix, not a "
                                     "solver failure)")
            inst.solves += 1
            try:
                result = real_newton(problem, y0, **options)
            except NewtonFailure as err:
                inst.failed_solves += 1
                inst.failures.append(str(err))
                inst.failed_iterations += max(len(err.history) - 1, 0)
                inst._history(err.history)
                if not np.all(np.isfinite(err.state)):
                    inst.nonfinite.append("non-finite state in a failed Newton solve")
                raise
            inst.iterations += result.iterations
            inst._history(result.history)
            rtol = options.get("rtol", 1e-9)
            inst.max_final_residual = max(inst.max_final_residual, result.residual)
            if not result.residual <= rtol:
                inst.stagnation_exits += 1
            bad = [what for what, v in (("state", result.state), ("energy", result.energy),
                                        ("residual", result.residual))
                   if not np.all(np.isfinite(v))]
            if bad:
                inst.nonfinite.append(f"Newton returned a non-finite {', '.join(bad)}")
                raise NonFiniteState(f"guard: Newton returned a non-finite {', '.join(bad)} "
                                     f"(solve {inst.solves}); the state was not saved")
            inst.last = (problem, result.state)
            return result

        def factorize(solver, A, *args, **kwargs):
            F, s = real_factorize(solver, A, *args, **kwargs)
            inst.factorizations += 1
            k = int(F.info.get("perturbed_pivots") or 0)
            if k:
                inst.perturbed += 1
                inst.perturbed_max = max(inst.perturbed_max, k)
            return F, s

        path.newton, guard.newton, linalg.SparseSolver._factorize = newton, newton, factorize
        try:
            yield self
        finally:
            path.newton, guard.newton = real_newton, real_newton
            linalg.SparseSolver._factorize = real_factorize

    def summary(self):
        return dict(newton_solves=self.solves, failed_solves=self.failed_solves,
                    newton_iterations=self.iterations, failed_iterations=self.failed_iterations,
                    max_rel_energy_rise=None if self.max_rise == -math.inf else self.max_rise,
                    energy_rise_steps=self.rise_steps,
                    energy_monotone=bool(self.max_rise <= NOISE_BAND),
                    max_final_residual=self.max_final_residual,
                    stagnation_exits=self.stagnation_exits, max_shift=self.max_shift,
                    factorizations=self.factorizations,
                    perturbed_factorizations=self.perturbed,
                    perturbed_pivots_max=self.perturbed_max,
                    newton_failures=self.failures[-5:])


# ---------------------------------------------------------------------------------- diagnostics


def conditioning(problem, y):
    """1-norm condition estimates of the reduced tangent ``K_y`` at ``y`` and of its equilibrated
    ``S K_y S`` (what Newton factorizes), the range of ``|diag K_y|`` and the inertia."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from femshell.solve.linalg import factorize

    K = sp.csr_matrix(problem.hessian(y))
    d = np.abs(K.diagonal())
    out = dict(diag_min=float(d.min()), diag_max=float(d.max()))
    d[d == 0.0] = 1.0
    s = 1.0 / np.sqrt(d)
    S = sp.diags(s)
    A = (S @ K @ S).tocsr()
    t0 = time.perf_counter()
    F = factorize(A, equilibrate=False)
    out["inertia"] = list(F.inertia) if F.inertia is not None else None
    out["perturbed_pivots"] = int(F.info.get("perturbed_pivots") or 0)
    n = A.shape[0]

    def solve_K(b):                  # K_y^-1 b = S (S K_y S)^-1 S b, b of shape (n,) or (n, k)
        sb = s if np.ndim(b) == 1 else s[:, None]
        return sb * F.solve(sb * b)

    inv_A = spla.LinearOperator((n, n), matvec=F.solve, rmatvec=F.solve, matmat=F.solve,
                                rmatmat=F.solve, dtype=float)
    inv_K = spla.LinearOperator((n, n), matvec=solve_K, rmatvec=solve_K, matmat=solve_K,
                                rmatmat=solve_K, dtype=float)
    out["cond1_equilibrated"] = float(spla.norm(A, 1) * spla.onenormest(inv_A))
    out["cond1"] = float(spla.norm(K, 1) * spla.onenormest(inv_K))
    out["cond_s"] = time.perf_counter() - t0
    return out


def reference_forces(cell, depths):
    """1D axisymmetric forces at ``depths`` (None entries where the 1D solver failed)."""
    from femshell.reference.axisym import indentation_path

    t0 = time.perf_counter()
    try:
        refs = indentation_path(list(depths), cell.tau, cell.nu, cap_radius=CAP,
                                indenter=cell.indenter,
                                punch_radius=PUNCH if cell.indenter == "flat" else None)
        forces = [float(r.force) for r in refs]
        err = None
    except Exception as e:                       # reported, not hidden
        forces, err = [None] * len(depths), f"{type(e).__name__}: {e}"
    return forces, err, time.perf_counter() - t0


def wrinkle_summary(model, x, delta):
    from femshell.post.fields import wrinkles_of_state

    wc = wrinkles_of_state(model, x, delta)
    m = wc.m[wc.wrinkled]
    return dict(wrinkled_rings=int(wc.wrinkled.sum()), m_max=int(m.max()) if m.size else 0,
                m_median=float(np.median(m)) if m.size else 0.0,
                m=[int(v) for v in wc.m], rho=[float(r) for r in wc.rho])


# ---------------------------------------------------------------------------------- one cell


def build(cell):
    """Scene (validated), mesh, model and clamped-edge constraints of a cell."""
    from femshell.fem.mesh import mesh_quality, polar_mesh, recipe_for
    from femshell.fem.model import ShellModel
    from femshell.run import mesh_recipe
    from femshell.io.scene import parse_scene, resolved_m_max

    scene = parse_scene(cell.scene_dict())
    recipe = mesh_recipe(scene)
    if cell.mesh_delta is not None:
        recipe = recipe_for(scene.shell.cap_radius, resolved_m_max(scene),
                            delta_max=cell.mesh_delta, tau=scene.shell.tau,
                            punch_radius=scene.indenter.radius if cell.indenter == "flat" else None,
                            elements_per_wavelength=scene.mesh.elements_per_wavelength,
                            level=scene.mesh.level)
    mesh = polar_mesh(recipe)
    model = ShellModel(mesh, scene.shell.tau, scene.shell.nu, element=scene.mesh.element,
                       inplane=scene.mesh.inplane)
    return scene, mesh, model, model.clamped_edge(), mesh_quality(mesh)


def run_cell(cell, reference=True, wrinkles=True, keep_states=False):
    """Run one cell; never raises (a failure is the ``status`` and ``message`` of the result)."""
    from femshell.solve.path import indent, pressurize
    from femshell.wrinkling.guard import OnsetCrossed, StabilityGuard, onset_of_crossing

    row = dict(cell=cell.name, **dataclasses.asdict(cell))
    row["depths"] = list(cell.depths)
    inst = Instruments()
    saved, steps, states = [], [], {}
    nonfinite_saved = []
    t0 = time.perf_counter()
    inst.deadline = t0 + cell.budget_s

    def check(record, x, where):
        vals = [("state", x)] + [(k, record[k]) for k in ("energy", "force", "residual")
                                 if k in record]
        bad = [k for k, v in vals if not np.all(np.isfinite(v))]
        if bad:                                   # (the Newton guard should have stopped it)
            nonfinite_saved.append(f"{where}: non-finite {', '.join(bad)}")

    def on_pressure(record, x):
        check(record, x, f"pressurize {record['load_factor']:g}")
        steps.append(dict(stage="pressurize", **record))

    def on_indent(record, x):
        check(record, x, f"indent {record['delta']:g}")
        if time.perf_counter() - t0 > cell.budget_s and record["delta"] < cell.depths[-1]:
            raise BudgetExceeded(f"wall-time budget {cell.budget_s:g} s exceeded at delta = "
                                 f"{record['delta']:.6g} (stopped by the stress matrix, not a "
                                 "solver failure)")
        steps.append(dict(record))
        if record["saved"]:
            saved.append(dict(delta=record["delta"], force=record["force"],
                              energy=record["energy"], residual=record["residual"]))
            if keep_states:
                states[record["delta"]] = x.copy()

    model = x_last = None
    try:
        scene, mesh, model, constraints, quality = build(cell)
        row.update(triangles=int(quality["triangles"]), dofs=int(model.n_dofs),
                   min_angle=float(quality["min_angle"]))
        opts = dict(rtol=scene.solver.tol, max_iter=scene.solver.max_iter)
        with inst.installed():
            x_p = pressurize(model, constraints, pressure_steps=scene.solver.pressure_steps,
                             on_step=on_pressure, **opts).state
            row["pressurized_energy"] = steps[-1]["energy"]
            kind, radius = scene.indenter.kind, scene.indenter.radius or None
            guard = StabilityGuard(model, constraints, x_p, kind, radius) \
                if cell.stability else None
            out = indent(model, constraints, x_p, scene.indenter.depths, kind=kind,
                         punch_radius=radius, initial_step=scene.solver.initial_step,
                         min_step=scene.solver.min_step, max_step=scene.solver.max_step,
                         on_step=on_indent, follower=guard, **opts)
        x_last = out[-1][1]
        row.update(status="converged", message="")
    except OnsetCrossed as crossed:
        row.update(status="onset", message=str(crossed))
        row["onset"] = onset_of_crossing(model, constraints, x_p, crossed, kind, radius,
                                         newton_options=dict(rtol=scene.solver.tol))
        x_last = crossed.stable[1]
    except BudgetExceeded as err:
        row.update(status="budget", message=str(err))
        x_last = None
    except Exception as err:
        row.update(status="failed", message=f"{type(err).__name__}: {err}",
                   traceback=traceback.format_exc(limit=6))
        x_last = getattr(err, "state", None)
    row["wall_s"] = time.perf_counter() - t0
    row.update(inst.summary())
    row["continuation_steps"] = sum(1 for s in steps if s["stage"] == "indent")
    row["pressure_steps"] = sum(1 for s in steps if s["stage"] == "pressurize")
    row["saved"] = saved
    row["steps"] = [[st["stage"], st.get("load_factor", st.get("delta")),
                     st["newton_iterations"]] for st in steps]
    row["last_delta"] = saved[-1]["delta"] if saved else None
    row["force_last"] = saved[-1]["force"] if saved else None
    row["energy_last"] = saved[-1]["energy"] if saved else None
    row["nonfinite"] = inst.nonfinite + nonfinite_saved
    row["finite"] = not row["nonfinite"]
    # conditioning at the last converged state
    if inst.last is not None:
        try:
            row["conditioning"] = conditioning(*inst.last)
        except Exception as err:
            row["conditioning"] = dict(error=f"{type(err).__name__}: {err}")
    if wrinkles and saved and x_last is not None and row["status"] == "converged":
        try:
            row["wrinkles"] = wrinkle_summary(model, x_last, saved[-1]["delta"])
        except Exception as err:
            row["wrinkles"] = dict(error=f"{type(err).__name__}: {err}")
    if reference and saved:
        forces, err, wall = reference_forces(cell, [s["delta"] for s in saved])
        row["reference_error"], row["reference_s"] = err, wall
        for s, f in zip(saved, forces):
            s["force_1d"] = f
            s["force_rel_diff"] = None if f is None else s["force"] / f - 1.0
    if keep_states:
        row["_states"], row["_model"] = states, model
    return row


# ---------------------------------------------------------------------------------- tolerance


def tolerance_study(rows):
    """Pairs (tol, tol/10) of the same cell: relative changes of force, energy, wrinkle counts."""
    def key(r):
        return (r["tau"], r["nu"], r["element"], r["indenter"], tuple(r["depths"]), r["level"],
                r["mesh_delta"], r["max_step"])

    by = {}
    for r in rows:
        by.setdefault(key(r), {})[r["tol"]] = r
    out = []
    for k, pair in by.items():
        tols = sorted(pair)
        if len(tols) < 2:
            continue
        loose, tight = pair[tols[-1]], pair[tols[0]]
        entry = dict(cell=loose["cell"], tol=tols[-1], tol_tight=tols[0],
                     status=(loose["status"], tight["status"]))
        if loose["status"] == tight["status"] == "converged":
            f = [(a["delta"], a["force"], b["force"], a["energy"], b["energy"])
                 for a, b in zip(loose["saved"], tight["saved"])]
            entry["force_rel_change"] = max(abs(b / a - 1) for _, a, b, _, _ in f)
            entry["energy_rel_change"] = max(abs(eb / ea - 1) for *_, ea, eb in f)
            entry["pressurized_energy_rel_change"] = abs(
                tight["pressurized_energy"] / loose["pressurized_energy"] - 1)
            entry["per_depth"] = [dict(delta=d, force=a, force_tight=b, energy=ea,
                                       energy_tight=eb) for d, a, b, ea, eb in f]
            wl, wt = loose.get("wrinkles", {}), tight.get("wrinkles", {})
            entry["wrinkled_rings"] = (wl.get("wrinkled_rings"), wt.get("wrinkled_rings"))
            if wl.get("wrinkled_rings") or wt.get("wrinkled_rings"):
                entry["m_max_abs_change"] = int(np.max(np.abs(np.subtract(wl["m"], wt["m"]))))
            entry["newton_iterations"] = (loose["newton_iterations"], tight["newton_iterations"])
            entry["max_final_residual"] = (loose["max_final_residual"],
                                           tight["max_final_residual"])
        out.append(entry)
    return out


# ---------------------------------------------------------------------------------- report


#: a cell's good outcomes: it reached its depths, or (stability cells) stopped at the onset
GOOD = ("converged", "onset")


def _onset_text(row):
    onset = row.get("onset") or {}
    return f"delta_c = {_fmt(onset.get('delta_c'), '.5g')}, m_c = {onset.get('m_c', '-')}"


def _fmt(v, spec=".2e"):
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return format(v, spec)


def markdown(rows, tol_rows, meta):
    lines = ["# Stress-test matrix of the 2D solver", "",
             f"Generated by `validation/stress_matrix.py{' --quick' if meta['quick'] else ''}` "
             f"on {meta['date']} ({meta['machine']}); wall time {meta['wall_s']:.0f} s this "
             f"invocation, {meta.get('sum_cell_wall_s', meta['wall_s']):.0f} s summed over the "
             "cells of the report. "
             "Cap L/l_p = 14.967 at every tau, m_max = 24, mesh level -2 (~2-8k triangles) "
             "unless the cell says otherwise; solver defaults (tol 1e-9, max_iter 40, "
             "initial_step 0.25, min_step 1e-4) unless stated.", "",
             "Columns: **it** accepted Newton iterations (+ those of failed attempts), **rise** "
             "the largest relative energy rise over an accepted Newton step "
             f"(must be <= the line search's round-off band 1e3 eps = {ROUNDOFF_BAND:.1e}, or "
             f"{NOISE_BAND:.1e} where its quadratic model predicted less than that; "
             "negative = the energy always fell), **fin** no NaN/Inf in any state, energy, "
             "residual or force, **res** the largest final scaled residual of a converged solve, "
             "**pp** factorizations with PARDISO perturbed pivots, **k1(SKS)** / **k1(K)** "
             "1-norm condition estimates of the equilibrated / raw reduced tangent at the last "
             "state, **neg** its negative eigenvalues, **F** the force at the last saved depth, "
             "**dF2** / **dF** F_2D/F_1D - 1 at delta = 2 / at the last depth, **wr** wrinkled "
             "rings at the last state (0: axisymmetric, 1D comparison valid).", ""]
    head = ("| group | cell | tri | status | steps | it | wall s | rise | fin | res | pp | "
            "k1(SKS) | k1(K) | neg | F | dF2 | dF | wr |")
    lines += [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        if r["status"] == "not run":
            lines.append(f"| {r['group']} | {r['cell']} | - | *not run* |"
                         + " |" * 14)
            continue
        c = r.get("conditioning", {})
        d2 = next((s for s in r["saved"] if s["delta"] == 2.0), None)
        last = r["saved"][-1] if r["saved"] else {}
        at = r["last_delta"] if r["last_delta"] is not None else 0
        status = {"converged": "converged", "budget": f"*stopped (time budget)* after delta {at:g}",
                  "onset": f"stopped at the onset {_onset_text(r)}"
                  }.get(r["status"], f"**FAILED** after delta {at:g}")
        it = f"{r['newton_iterations']}" + (f"+{r['failed_iterations']}"
                                            if r["failed_iterations"] else "")
        wr = r.get("wrinkles", {}).get("wrinkled_rings", "-")
        lines.append(
            f"| {r['group']} | {r['cell']} | {r.get('triangles', '-')} | {status} | "
            f"{r['continuation_steps']} | {it} | {r['wall_s']:.1f} | "
            f"{_fmt(r['max_rel_energy_rise'], '.1e')} | {'yes' if r['finite'] else '**NO**'} | "
            f"{_fmt(r['max_final_residual'], '.1e')} | {r['perturbed_factorizations']} | "
            f"{_fmt(c.get('cond1_equilibrated'), '.1e')} | {_fmt(c.get('cond1'), '.1e')} | "
            f"{c['inertia'][1] if c.get('inertia') else '-'} | "
            f"{_fmt(last.get('force'), '.5g')} | {_fmt(d2.get('force_rel_diff') if d2 else None, '+.1e')} | "
            f"{_fmt(last.get('force_rel_diff'), '+.1e')} | {wr} |")
    failed = [r for r in rows if r["status"] not in GOOD]
    lines += ["", "## Failures", ""]
    if meta.get("cells_done", len(rows)) < meta.get("cells_planned", len(rows)):
        lines.append(f"(partial report: {meta['cells_done']} of {meta['cells_planned']} cells "
                     "done)")
    if not failed:
        lines.append("None: every cell converged.")
    for r in failed:
        lines.append(f"- **{r['cell']}** ({r['group']}): `{r['message']}`")
        for m in r.get("newton_failures", []):
            lines.append(f"  - Newton failure on the way (indent halved the step): `{m}`")
    ran = [r for r in rows if r["status"] != "not run"]
    bad = [r for r in ran if not r["finite"] or not r["energy_monotone"]
           or r["stagnation_exits"]]
    lines += ["", "## Guards", ""]
    if not bad:
        lines.append("No cell computed a NaN/Inf into a state, no accepted Newton step raised "
                     "the energy beyond round-off, and every converged solve met its tolerance "
                     "(no round-off stagnation exits).")
    for r in bad:
        lines.append(f"- {r['cell']}: finite={r['finite']} {r['nonfinite']}, max rise "
                     f"{_fmt(r['max_rel_energy_rise'])}, stagnation exits "
                     f"{r['stagnation_exits']}")
    refs = [r for r in rows if r.get("reference_error")]
    if refs:
        lines += ["", "## 1D reference failures", ""]
        lines += [f"- {r['cell']}: `{r['reference_error']}`" for r in refs]
    if tol_rows:
        lines += ["", "## Tolerance robustness (tol -> tol/10)", "",
                  "| cell | tol | it (tol, tol/10) | max rel. change of F | of energy | "
                  "of pressurized energy | wrinkled rings | m change |",
                  "|---|---|---|---|---|---|---|---|"]
        for t in tol_rows:
            if "force_rel_change" not in t:
                lines.append(f"| {t['cell']} | {t['tol']:g} | status {t['status']} | | | | | |")
                continue
            lines.append(f"| {t['cell']} | {t['tol']:g} -> {t['tol_tight']:g} | "
                         f"{t['newton_iterations'][0]}, {t['newton_iterations'][1]} | "
                         f"{t['force_rel_change']:.1e} | {t['energy_rel_change']:.1e} | "
                         f"{t['pressurized_energy_rel_change']:.1e} | "
                         f"{t['wrinkled_rings'][0]}, {t['wrinkled_rings'][1]} | "
                         f"{t.get('m_max_abs_change', 'not wrinkled')} |")
    lines.append("")
    return "\n".join(lines)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items() if not k.startswith("_")}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else str(v)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a ~2-minute subset")
    parser.add_argument("--group", nargs="+", default=None,
                        help="only these groups (tau_nu, element_indenter, deep, coarse_fine, "
                             "tolerance)")
    parser.add_argument("--out", default=str(OUT))
    parser.add_argument("--list", action="store_true", help="list the cells and exit")
    parser.add_argument("--merge", action="store_true",
                        help="keep the other cells of an existing report (rerun cells replace "
                             "theirs)")
    parser.add_argument("--skip", nargs="+", default=(),
                        help="cell names not to run (listed as not run)")
    parser.add_argument("--skip-done", action="store_true",
                        help="with --merge: do not rerun cells the report already has")
    parser.add_argument("--render", action="store_true",
                        help="only rewrite report.md from report.json (no computation)")
    parser.add_argument("--max-minutes", type=float, default=20.0,
                        help="global wall budget: cells not started by then are listed as not run")
    args = parser.parse_args(argv)
    cells = matrix(args.quick)
    if not args.quick:   # the cheap groups and the tolerance study first, the deep column last
        order = ("tau_nu", "element_indenter", "tolerance", "coarse_fine", "deep", "past_onset")
        cells = sorted(cells + tolerance_cells(), key=lambda c: order.index(c.group))
    if args.group:
        cells = [c for c in cells if c.group in args.group]
    if args.list:
        for c in cells:
            print(f"{c.group:18s} {c.name}")
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.render:
        name = "report_quick" if args.quick else "report"
        data = json.loads((out / f"{name}.json").read_text())
        (out / f"{name}.md").write_text(markdown(data["cells"], data["tolerance"], data["meta"]))
        return 0
    rows, t0, previous = [], time.perf_counter(), []
    if args.merge:
        name = "report_quick.json" if args.quick else "report.json"
        if (out / name).is_file():
            previous = json.loads((out / name).read_text())["cells"]
    done = {r["cell"] for r in previous if r["status"] != "not run"} if args.skip_done else ()
    cells_to_run = [c for c in cells if c.name not in done]
    for i, cell in enumerate(cells_to_run):
        if cell.name in args.skip:
            rows.append(dict(cell=cell.name, **dataclasses.asdict(cell), status="not run",
                             message="not run: skipped (--skip), compute budget"))
            continue
        if time.perf_counter() - t0 > 60.0 * args.max_minutes:
            rows.append(dict(cell=cell.name, **dataclasses.asdict(cell), status="not run",
                             message=f"not run: global budget --max-minutes "
                                     f"{args.max_minutes:g} exhausted"))
            continue
        print(f"[{i + 1}/{len(cells_to_run)}] {cell.group}: {cell.name} ...", flush=True)
        row = run_cell(cell)
        rows.append(row)
        print(f"    {row['status']} {row['message'][:200]}  tri {row.get('triangles')}  "
              f"it {row['newton_iterations']}  {row['wall_s']:.1f} s  F {row['force_last']}  "
              f"rise {row['max_rel_energy_rise']}", flush=True)
        meta = write_reports(out, cells, rows, args.quick, time.perf_counter() - t0, previous)
    meta = write_reports(out, cells, rows, args.quick, time.perf_counter() - t0, previous)
    print(f"wrote the reports into {out} ({meta['wall_s']:.0f} s)")
    return 0 if all(r["status"] in GOOD for r in rows) else 1


def write_reports(out, cells, rows, quick, wall_s, previous=()):
    """report.json and report.md of the rows so far (rewritten after every cell); ``previous``:
    rows of an earlier report, kept (in their order) unless a cell of ``rows`` replaces them."""
    import os
    import platform

    if previous:
        done = {r["cell"]: r for r in rows}
        rows = [done.pop(r["cell"], r) for r in previous] + list(done.values())
        names = {c.name for c in cells}
        cells = list(cells) + [Cell(**{k: (tuple(v) if k == "depths" else v)
                                       for k, v in r.items()
                                       if k in Cell.__dataclass_fields__})
                               for r in previous if r["cell"] not in names]

    # the tolerance study pairs the tol = 1e-9 cells of A/B with their tol = 1e-10 reruns
    tol_keys = {(c.tau, c.nu, c.element, c.indenter, c.depths, c.level) for c in cells
                if c.group == "tolerance"}
    tol_rows = tolerance_study([r for r in rows if (r["tau"], r["nu"], r["element"],
                                                   r["indenter"], tuple(r["depths"]),
                                                   r["level"]) in tol_keys])
    meta = dict(quick=quick, date=time.strftime("%Y-%m-%d %H:%M"),
                machine=f"{platform.machine()}, {os.cpu_count()} cpus, load "
                        f"{os.getloadavg()[0]:.1f}",
                wall_s=wall_s, roundoff_band=ROUNDOFF_BAND, cells_planned=len(cells),
                cells_done=sum(r["status"] != "not run" for r in rows),
                sum_cell_wall_s=sum(r.get("wall_s", 0.0) for r in rows))
    name = "report_quick" if quick else "report"
    (out / f"{name}.json").write_text(json.dumps(_jsonable(dict(meta=meta, cells=rows,
                                                                tolerance=tol_rows)), indent=1))
    (out / f"{name}.md").write_text(markdown(rows, tol_rows, meta))
    return meta


if __name__ == "__main__":
    sys.exit(main())
