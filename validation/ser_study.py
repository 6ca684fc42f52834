"""SER against the decade rule for femshell.solve.newton's Levenberg--Marquardt shift, wrinkled solves.

The issue asks for damped steps with the switched-evolution-relaxation (SER) rule on the wrinkled
branch.  :func:`femshell.solve.newton.newton` has two rules for lowering its shift ``μ`` (relative to
``diag |K|``) after an iteration that did not have to raise it: ``shift_rule="decade"`` (the
default, ``μ ← μ / 10``) and ``"ser"`` (``μ ← μ min(10, ‖R_new‖ / ‖R_old‖)``, Mulder & van Leer
1985, Kelley & Keyes 1998); both backtrack on the energy (Armijo).  This script also runs
``"ptc"``: pure pseudo-transient continuation with the SER rule and *no* line search (every step
``(K + μ D) p = -R``, shift raised tenfold until positive definite, taken in full; the energy may
rise), a loop of its own here (:func:`pseudo_transient`) built on the same shifted solve, so the
default path of ``newton`` is untouched.

The cap is validation/work_precision_wrinkled.py's (tau = 60, nu = 0.3, L / l_p = 6, point
indenter, m_max = 40; its scene through :func:`work_precision_wrinkled.parse`), Morley + P2 at
``--level`` (default -1: 7280 triangles).  Preparation (cached in WORK, decade rule): pressurize,
walk the axisymmetric path and bisect the onset (:func:`femshell.wrinkling.find_onset`,
``tol = 1e-2`` as the scene's ``onset_tol``).  Then every rule solves the same problems from the
same starting points:

(a) **switch**: the axisymmetric state at the onset bracket's unstable end ``δ_s`` plus the
    critical mode at ``max |δW| = 1e-2 δ_s`` (as ``BranchFollower._switch_at_onset``); and
    (a-noise) plus seeded white noise on the vertex deflections instead (``imperfection(kind=
    "random")``, the follower's seed rule), which leaves the wave number free;
(b) **steps**: from the decade rule's wrinkled state of (a), the depth ``δ_s + inc_1`` (tangent
    predictor, as :func:`femshell.solve.path.indent` after a perturbed step), then from the decade
    rule's state there ``+ inc_2`` (secant predictor), ...;
(c) **kick**: the first decade end state of (a)/(b) that is a saddle, perturbed by its lowest
    mode (``1e-2 δ``, as ``BranchFollower._escape``), and (c-noise) by white noise; if none is
    a saddle, the axisymmetric saddle at ``δ_s + inc_1`` (plain Newton from the tangent
    predictor; many unstable pairs) -- labelled so in the report.

Each solve records Newton iterations, ``NewtonResult.factorizations`` (shifted solves, one per
iteration), every numerical factorization (counted on ``SparseSolver._factorize``: including the
shifts rejected by the inertia), wall time (``MKL_NUM_THREADS = OMP_NUM_THREADS = 1`` expected),
final energy and scaled residual, the per-iteration history (residual, energy, shift, step), the
inertia of the reduced tangent at the end state
(``femshell.wrinkling.equilibrium_stability``: minimum or saddle), the dominant wave number
(``femshell.wrinkling.wave_number``), the asymmetry, and the difference of the end state from the
decade rule's (``max |W - W_decade| / max |W_decade|``).

Run::

    python validation/ser_study.py [OUT_DIR] [--work /tmp/ser_study] [--level -1]
        [--increments 0.25 0.5] [--rules decade ser ptc] [--max-iter 150] [--report-only]

Writes ``ser_study_L<level>.json`` into WORK and OUT_DIR, and ``report.md`` (every level found in
OUT_DIR, with ``notes.md`` appended if present) and one ``ser_study_L<level>.png`` per level into
OUT_DIR (default ``validation/reports/ser_study``).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import logging
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import work_precision_wrinkled as wpw  # noqa: E402  (the cap and its scene)

RULES = ("decade", "ser", "ptc")
AMPLITUDE = 1e-2            # max |dW| / delta of every perturbation (the follower's default)
ONSET_TOL = 1e-2            # the scene's onset_tol
log = logging.getLogger("ser_study")


# --------------------------------------------------------------------------------------------
# Pure pseudo-transient continuation (no line search), and the counting of factorizations
# --------------------------------------------------------------------------------------------

def pseudo_transient(problem, y0, rtol=1e-9, max_iter=150, mu0=1e-4, mu_min=1e-8, mu_max=1e8,
                     stol=1e-12, rtol_stagnation=1e-6):
    r"""Pseudo-transient continuation with the SER time step and no line search.

    ``(K + μ D) p = -R`` (``D = diag |K|``, ``μ ~ 1 / Δt`` dimensionless), ``y ← y + p`` always;
    ``μ`` is raised tenfold from ``max(μ, mu0)`` until the factorization is positive definite
    (:func:`femshell.solve.newton._shifted_step`), and after an iteration that did not raise it
    ``μ ← μ min(10, ‖R_new‖ / ‖R_old‖)`` (0 below ``mu_min``) -- SER (Mulder & van Leer 1985;
    Kelley & Keyes 1998, SIAM J. Numer. Anal. 35, 508).  Converged at ``r <= rtol``, or at an
    unshifted step ``<= stol (1 + ‖y‖_∞)`` with ``r <= rtol_stagnation``.  Returns a
    :class:`femshell.solve.newton.NewtonResult`; raises :class:`femshell.solve.newton.NewtonFailure` on a
    non-finite state or after ``max_iter`` steps.
    """
    from femshell.solve.linalg import shared_solver
    from femshell.solve.newton import NewtonFailure, NewtonResult, _shifted_step

    y = np.array(y0, dtype=float)
    g, energy = problem.gradient(y), problem.energy(y)
    ref = problem.residual_scale
    res, mu, t0 = np.linalg.norm(g) / ref, 0.0, time.perf_counter()
    solver = shared_solver(symmetric=True, n=y.size)
    history = [dict(iteration=0, residual=res, energy=energy, step=0.0, shift=0.0, wall_s=0.0)]
    solves = 0
    for k in range(1, max_iter + 1):
        if res <= rtol:
            break
        mu_tried = mu
        try:
            p, mu, _ = _shifted_step(solver, problem.hessian(y), g, mu, mu0, mu_max)
        except np.linalg.LinAlgError as err:
            raise NewtonFailure(f"ptc: {err} at iteration {k}", y, history) from err
        solves += 1
        step = np.abs(p).max() / (1.0 + np.abs(y).max())
        y = y + p
        g, energy = problem.gradient(y), problem.energy(y)
        res, res_old = np.linalg.norm(g) / ref, res
        history.append(dict(iteration=k, residual=res, energy=energy, step=1.0, shift=mu,
                            wall_s=time.perf_counter() - t0))
        if not (np.isfinite(res) and np.isfinite(energy)):
            raise NewtonFailure(f"ptc: non-finite residual/energy at iteration {k}", y, history)
        stalled = mu == 0.0 and step <= stol and res <= rtol_stagnation
        if mu == mu_tried:
            mu = mu * min(10.0, res / res_old)
            mu = mu if mu >= mu_min else 0.0
        if stalled:
            break
    else:
        if not res <= rtol:
            raise NewtonFailure(f"ptc: no convergence in {max_iter} iterations (scaled residual "
                                f"{res:.3e} > rtol {rtol:g})", y, history)
    return NewtonResult(state=y, iterations=len(history) - 1, residual=res, energy=energy,
                        history=history, factorizations=solves)


@contextlib.contextmanager
def counted_factorizations():
    """Count every numerical factorization (``SparseSolver._factorize`` calls, behind
    ``factorize`` and ``factorize_equilibrated``, failed ones too) inside the block:
    ``with counted_factorizations() as count: ...; count[0]``."""
    from femshell.solve.linalg import SparseSolver

    real, count = SparseSolver._factorize, [0]

    def factorize(self, A, *args, **kwargs):
        count[0] += 1
        return real(self, A, *args, **kwargs)

    SparseSolver._factorize = factorize
    try:
        yield count
    finally:
        SparseSolver._factorize = real


# --------------------------------------------------------------------------------------------
# The cap, its onset, and one solve per rule
# --------------------------------------------------------------------------------------------

class Cap:
    """Model, constraints, pressurized state and onset of the study's cap (cached in ``work``)."""

    def __init__(self, level, work):
        from femshell.solve.path import indenter_dofs, pressurize
        from femshell.run import build_model
        from femshell.wrinkling import find_onset

        self.scene = wpw.parse("morley", "P2", level)
        _, self.model, self.constraints, self.info = build_model(self.scene)
        self.tol, self.max_iter = self.scene.solver.tol, self.scene.solver.max_iter
        dofs, s = indenter_dofs(self.model, "point")
        self._dofs, self._s = dofs, s
        cache = Path(work) / f"prep_L{int(level)}.npz"
        t0 = time.perf_counter()
        if cache.exists():
            with np.load(cache) as data:
                self.x_p, self.x_s, self.mode = data["x_p"], data["x_s"], data["mode"]
                self.onset = json.loads(str(data["onset"]))
            self.prep_s = self.onset["prep_s"]
            log.info("prep: from %s", cache)
        else:
            self.x_p = pressurize(self.model, self.constraints,
                                  pressure_steps=self.scene.solver.pressure_steps,
                                  rtol=self.tol, max_iter=self.max_iter).state
            onset = find_onset(self.model, self.constraints, self.x_p, 1.25 * wpw.NT_DELTA_C,
                               kind="point", tol=ONSET_TOL, k=4, eigen=False,
                               newton_options=dict(rtol=self.tol, max_iter=self.max_iter),
                               initial_step=self.scene.solver.initial_step,
                               max_step=self.scene.solver.max_step)
            self.x_s, self.mode = onset.state, onset.mode
            self.prep_s = time.perf_counter() - t0
            self.onset = dict(delta_c=onset.delta_c, m_c=onset.m_c, bracket=list(onset.bracket),
                              mode_delta=onset.mode_delta, negative=onset.negative,
                              lowest_eigenvalue=onset.lowest_eigenvalue, prep_s=self.prep_s)
            Path(work).mkdir(parents=True, exist_ok=True)
            np.savez(cache, x_p=self.x_p, x_s=self.x_s, mode=self.mode,
                     onset=json.dumps(self.onset))
        self.prescribed = self.constraints.with_prescribed(dofs, self.x_p[dofs])

    def at(self, delta):
        """Constraints of depth ``delta`` (one ``Z`` for all, as :func:`femshell.solve.path.indent`)."""
        dofs = self._dofs
        return self.prescribed.with_values(dofs, self.x_p[dofs] - delta * self._s[dofs])

    def state_record(self, cons, x, x_axi=None):
        """Inertia, wave numbers and asymmetry of the equilibrium ``x``; ``x_axi``: the
        axisymmetric equilibrium of the same depth, for the wave number of the wrinkles."""
        from femshell.wrinkling import wave_number
        from femshell.wrinkling.onset import equilibrium_stability

        rec, _, _ = equilibrium_stability(self.model, cons, x, 4, None, eigen=False)
        if rec["negative_eigenvalues"] > 0:     # how negative (a pattern's neutral rotation
            # is a zero mode, its sign round-off)
            rec, _, _ = equilibrium_stability(self.model, cons, x, 4, None, eigen=True)
        out = dict(negative_eigenvalues=int(rec["negative_eigenvalues"]),
                   lowest_eigenvalue=float(rec["lowest_eigenvalue"]),
                   minimum=rec["negative_eigenvalues"] == 0, asymmetry=rec["asymmetry"],
                   wave_number=wave_number(self.model, x), stability_s=rec["stability_wall_s"])
        if x_axi is not None:       # near the onset the mesh's m = 0 mod 8 harmonics of the
            # axisymmetric part outweigh the small wrinkles in the state's own spectrum
            out["wrinkle_wave_number"] = wave_number(self.model, x - x_axi)
            out["wrinkle_amplitude"] = float(np.abs(self.model.nodal_deflection(x - x_axi)).max())
        return out

    def kick(self, cons, x, delta, kind="mode", mode=None, kick=1):
        """The follower's perturbation of ``x``: its lowest mode (or ``mode``) or seeded white
        noise (``kind="random"``), ``max |dW| = 1e-2 δ``."""
        from femshell.wrinkling import imperfection
        from femshell.wrinkling.follow import kick_seed

        return imperfection(self.model, cons, x, kind, AMPLITUDE * delta,
                            seed=kick_seed(0, delta, kick), mode=mode)

    def axisymmetric(self, delta, start):
        """The axisymmetric equilibrium at ``delta`` (a saddle past the onset) by plain Newton
        from the tangent predictor of the axisymmetric ``start``, or None if that fails."""
        from femshell.solve.newton import NewtonFailure
        from femshell.solve.path import tangent_predictor
        from femshell.wrinkling import axisymmetric_newton

        cons = self.at(delta)
        try:
            x, _, _ = axisymmetric_newton(self.model, cons,
                                          tangent_predictor(self.model, cons, start),
                                          rtol=self.tol)
        except NewtonFailure as err:
            log.warning("no axisymmetric state at delta %g: %s", delta, err)
            return None
        return x


def solve(cap, cons, x0, rule, max_iter, x_axi=None):
    """One solve of ``rule`` from the global state ``x0``: ``(record, x or None)``."""
    from femshell.fem.model import EquilibriumProblem
    from femshell.solve.newton import NewtonFailure, newton

    problem = EquilibriumProblem(cap.model, cons)
    y0 = cons.restrict(x0)
    e0 = problem.energy(y0)
    rec = dict(rule=rule, energy_start=float(e0), loadavg_before=os.getloadavg()[0])
    t0 = time.perf_counter()
    with counted_factorizations() as count:
        try:
            if rule == "ptc":
                result = pseudo_transient(problem, y0, rtol=cap.tol, max_iter=max_iter)
            else:
                result = newton(problem, y0, rtol=cap.tol, max_iter=max_iter, shift_rule=rule)
        except NewtonFailure as err:
            result, failure = None, err
    rec.update(wall_s=time.perf_counter() - t0, factorizations=count[0])
    if result is None:
        h = failure.history
        rec.update(status="failed", error=str(failure), iterations=len(h) - 1,
                   solves=None, energy=float(h[-1]["energy"]), residual=float(h[-1]["residual"]),
                   history=h)
        x = None
    else:
        rec.update(status="converged", iterations=result.iterations,
                   solves=result.factorizations, energy=float(result.energy),
                   residual=float(result.residual), history=result.history)
        x = cons.expand(result.state)
    h = rec["history"]
    e = np.array([r["energy"] for r in h])
    rec["history"] = [{k: float(v) for k, v in r.items()} for r in h]
    rec["max_shift"] = float(max(r["shift"] for r in h))
    rec["damped_steps"] = int(sum(r["step"] < 1.0 for r in h[1:]))     # backtracked
    rec["energy_rises"] = int(np.sum(np.diff(e) > 1e3 * np.finfo(float).eps * np.abs(e[:-1])))
    if x is not None:
        rec.update(cap.state_record(cons, x, x_axi))
    rec["loadavg_after"] = os.getloadavg()[0]
    log.info("%-6s %-9s its %3s  factorizations %3d  %.1f s  E %.12g  r %.1e  %s  m %s",
             rule, rec["status"], rec["iterations"], rec["factorizations"], rec["wall_s"],
             rec["energy"], rec["residual"],
             {True: "minimum", False: "saddle"}.get(rec.get("minimum"), "-"),
             rec.get("wave_number", "-"))
    return rec, x


def run_case(cap, name, label, delta, cons, x0, rules, max_iter, cases, states, x_axi=None):
    """Solve one case with every rule; the decade rule's state (else the first converged) is
    kept in ``states[name]`` for the next cases."""
    recs, xs = [], {}
    for rule in rules:
        rec, x = solve(cap, cons, x0, rule, max_iter, x_axi)
        recs.append(rec)
        xs[rule] = x
    # the reference: the decade rule's end state, else the first rule's that converged
    ref_rule = next((r["rule"] for r in recs if xs[r["rule"]] is not None), None)
    ref = None if ref_rule is None else xs[ref_rule]
    if ref is not None:
        w_ref = cap.model.nodal_deflection(ref)
        e_ref = next(r["energy"] for r in recs if r["rule"] == ref_rule)
        for rec in recs:
            x = xs[rec["rule"]]
            if x is not None:
                w = cap.model.nodal_deflection(x)
                rec["dW_vs_ref"] = float(np.abs(w - w_ref).max() / np.abs(w_ref).max())
                rec["dE_vs_ref"] = float(rec["energy"] - e_ref)
    cases.append(dict(case=name, label=label, delta=float(delta), reference=ref_rule,
                      solves=recs))
    states[name] = (delta, cons, ref)
    return ref


def study(level, work, increments, rules, max_iter):
    from femshell.solve.path import tangent_predictor

    t_start = time.perf_counter()
    os.environ.pop("FEMSHELL_SHIFT_RULE", None)     # the preparation uses the default rule
    cap = Cap(level, work)
    d_s = float(cap.onset["mode_delta"])
    depths = [d_s]
    for inc in increments:
        depths.append(depths[-1] + inc)
    axi = {d_s: cap.x_s}            # the axisymmetric saddles, for the wrinkles' wave number
    for a, b in zip(depths, depths[1:]):
        if axi.get(a) is not None:
            axi[b] = cap.axisymmetric(b, axi[a])
    cases, states = [], {}
    # (a) the switch at the onset: the critical mode, and white noise
    cons_a = cap.at(d_s)
    dx, imp = cap.kick(cons_a, cap.x_s, d_s, mode=cap.mode, kick=0)
    x_a = run_case(cap, "a", f"switch at the onset: axisymmetric saddle + critical mode (m = "
                   f"{imp['wave_number']})", d_s, cons_a, cap.x_s + dx, rules, max_iter, cases,
                   states, axi[d_s])
    dx, imp = cap.kick(cons_a, cap.x_s, d_s, kind="random", kick=0)
    run_case(cap, "a-noise", "switch at the onset: axisymmetric saddle + white noise (seeded)",
             d_s, cons_a, cap.x_s + dx, rules, max_iter, cases, states, axi[d_s])
    # (b) later wrinkled steps, each from the decade rule's state of the step before
    x_prev, x_prev2 = x_a, None
    for j, (a, b) in enumerate(zip(depths, depths[1:]), start=1):
        if x_prev is None:
            break
        cons = cap.at(b)
        if x_prev2 is None:
            guess, how = tangent_predictor(cap.model, cons, x_prev), "tangent"
        else:
            guess, how = x_prev + (x_prev - x_prev2) * (b - a) / (a - depths[j - 2]), "secant"
        x_new = run_case(cap, f"b{j}", f"wrinkled step {a:.4f} -> {b:.4f} ({how} predictor)", b,
                         cons, guess, rules, max_iter, cases, states, axi.get(b))
        x_prev, x_prev2 = x_new, x_prev
    # (c) a kick off a saddle: the first saddle among the decade rule's end states, else the
    # axisymmetric saddle one increment past the onset; by its lowest mode, and by noise
    saddle = next((c for c in cases for r in c["solves"] if r["rule"] == "decade"
                   and r.get("minimum") is False), None)
    if saddle is not None:
        delta, cons, x = states[saddle["case"]]
        what = f"kick off the saddle of case {saddle['case']}"
    elif len(depths) > 1 and axi.get(depths[1]) is not None:
        delta, x = depths[1], axi[depths[1]]
        cons = cap.at(delta)
        neg = cap.state_record(cons, x)["negative_eigenvalues"]
        what = (f"no saddle among the end states; kick off the axisymmetric saddle at "
                f"{delta:.4f} ({neg} negative eigenvalues)")
    else:
        delta = None
    if delta is not None:
        dx, imp = cap.kick(cons, x, delta)
        run_case(cap, "c", f"{what} by its lowest mode (m = {imp['wave_number']})",
                 delta, cons, x + dx, rules, max_iter, cases, states, axi.get(delta))
        dx, imp = cap.kick(cons, x, delta, kind="random")
        run_case(cap, "c-noise", f"{what} by white noise (seeded)", delta, cons, x + dx,
                 rules, max_iter, cases, states, axi.get(delta))
    meta = dict(level=int(level), element="morley", inplane="P2", tau=wpw.TAU, nu=wpw.NU,
                cap_radius=wpw.CAP, m_max=wpw.M_MAX, triangles=int(cap.info["triangles"]),
                dofs=int(cap.model.n_dofs), free_dofs=int(cap.constraints.n_free), rtol=cap.tol,
                max_iter=int(max_iter), increments=list(increments), rules=list(rules),
                onset=cap.onset, amplitude=AMPLITUDE, prep_s=cap.prep_s,
                machine=platform.platform(), cpu_count=os.cpu_count(),
                threads=dict(MKL_NUM_THREADS=os.environ.get("MKL_NUM_THREADS"),
                             OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS")),
                finished=datetime.datetime.now(datetime.timezone.utc).isoformat(
                    timespec="seconds"),
                total_s=time.perf_counter() - t_start)
    return dict(meta=meta, cases=cases)


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------

def _fmt(v, spec=".2e"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def conclusions(data):
    """Sentences computed from the measured numbers of one level."""
    out = []
    cases = data["cases"]
    totals = {}
    for c in cases:
        for r in c["solves"]:
            t = totals.setdefault(r["rule"], dict(f=0, w=0.0, ok=0, n=0))
            t["f"] += r["factorizations"]
            t["w"] += r["wall_s"]
            t["n"] += 1
            t["ok"] += r["status"] == "converged"
    out.append("Totals over the cases: " + "; ".join(
        f"`{k}` {t['f']} factorizations, {t['w']:.0f} s, {t['ok']}/{t['n']} converged"
        for k, t in totals.items()) + ".")
    unshifted = [c["case"] for c in cases if all(r["max_shift"] == 0.0 for r in c["solves"])]
    if unshifted:
        out.append("No rule shifted at all (positive-definite tangent at every iterate) in "
                   "case(s) " + ", ".join(unshifted) + ": there the rules are the same Newton "
                   "iteration.")
    for c in cases:
        ok = [r for r in c["solves"] if r["status"] == "converged"]
        if not ok:
            out.append(f"Case {c['case']}: no rule converged.")
            continue
        fewest = min(r["factorizations"] for r in ok)
        best = [r["rule"] for r in ok if r["factorizations"] == fewest]
        ref = next(r for r in ok if r["rule"] == c["reference"])
        same, other = [], []
        for r in ok:
            if r is ref:
                continue
            differ = [what for what, bad in (
                ("energy", abs(r["dE_vs_ref"]) > 1e-9 * max(1.0, abs(ref["energy"]))),
                ("m", r.get("wrinkle_wave_number", r["wave_number"])
                 != ref.get("wrinkle_wave_number", ref["wave_number"])),
                ("inertia", r["minimum"] != ref["minimum"]))
                if bad]
            if not differ:
                same.append(r["rule"])
            else:
                note = ", ".join(differ)
                if differ == ["inertia"]:
                    note += (f": {r['negative_eigenvalues']} against {ref['negative_eigenvalues']}"
                             f" negative at dW = {r['dW_vs_ref']:.1e}, lowest eigenvalues "
                             f"{_fmt(r.get('lowest_eigenvalue'), '.1e')} / "
                             f"{_fmt(ref.get('lowest_eigenvalue'), '.1e')}")
                other.append(f"`{r['rule']}` ({note})")
        failed = [r["rule"] for r in c["solves"] if r["status"] != "converged"]
        if len(best) == len(ok) and len(ok) > 1:
            s = f"Case {c['case']}: a tie ({fewest} factorizations each)"
        else:
            s = (f"Case {c['case']}: fewest factorizations " + ", ".join(f"`{r}`" for r in best)
                 + f" ({fewest}" + "".join(f"; `{r['rule']}` {r['factorizations']}" for r in ok
                                           if r["rule"] not in best) + ")")
        if same:
            s += "; " + ", ".join(f"`{r}`" for r in same) + f" reached `{ref['rule']}`'s " \
                 "energy (within 1e-9 relative), wave number and inertia"
        if other:
            s += f"; differing from `{ref['rule']}` in: " + "; ".join(other)
        if failed:
            s += "; failed: " + ", ".join(f"`{r}`" for r in failed)
        out.append(s + ".")
    return out


def figure(data, path):
    """Residual and energy per iteration of every case and rule of one level, into ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = data["cases"]
    fig, axes = plt.subplots(2, len(cases), figsize=(4.2 * len(cases), 7), squeeze=False)
    colours = dict(decade="C0", ser="C1", ptc="C2")
    for j, c in enumerate(cases):
        e_min = min(min(h["energy"] for h in r["history"]) for r in c["solves"])
        for r in c["solves"]:
            it = [h["iteration"] for h in r["history"]]
            style = (":" if r["status"] != "converged" else
                     "--" if r["rule"] == "ptc" else "-")     # ptc often traces ser's path
            axes[0, j].semilogy(it, [h["residual"] for h in r["history"]], style,
                                color=colours.get(r["rule"]), label=f"{r['rule']} "
                                f"({r['factorizations']} fact.)")
            axes[1, j].semilogy(it, [max(h["energy"] - e_min, 1e-16) for h in r["history"]],
                                style, color=colours.get(r["rule"]))
        axes[0, j].set_title(f"({c['case']}) delta = {c['delta']:.4f}", fontsize=10)
        axes[0, j].legend(fontsize=8)
        axes[1, j].set_xlabel("iteration")
    axes[0, 0].set_ylabel("scaled residual")
    axes[1, 0].set_ylabel("E - min E of the case")
    for ax in axes.flat:
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    fig.suptitle(f"Morley + P2 level {data['meta']['level']}: residual and energy per "
                 "iteration (dotted: failed)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(out):
    levels = {}
    for path in sorted(out.glob("ser_study_L*.json")):
        data = json.loads(path.read_text())
        levels[data["meta"]["level"]] = data
    if not levels:
        raise SystemExit(f"no ser_study_L*.json in {out}")
    lines = ["# SER against the decade rule on wrinkled-branch solves", "",
             "Written by `validation/ser_study.py` (numbers measured by it; regenerate with "
             "`--report-only`).  Cap: tau = 60, nu = 0.3, L/l_p = 6, point indenter "
             "(validation/work_precision_wrinkled.py's scene), Morley + P2.  Rules: `decade` "
             "(`femshell.solve.newton.newton`'s default, `mu <- mu / 10`), `ser` (`shift_rule=\"ser\"`, "
             "`mu <- mu min(10, r_new / r_old)`), both with the Armijo backtracking; `ptc` "
             "(this script's `pseudo_transient`: SER shift, full steps, no line search).  "
             "`fact.`: every numerical factorization, rejected shifts included (`solves`: "
             "NewtonResult.factorizations, one accepted shifted solve per iteration); `max mu`: "
             "the largest shift used; `damped`: iterations whose step the line search "
             "shortened; `E rises`: accepted steps that raised the energy beyond round-off; "
             "`E - E_ref`, `dW`: energy difference and `max |W - W_ref| / max |W_ref|` of the end "
             "state against the case's reference, the decade rule's (else the first rule that "
             "converged); "
             "`state`: inertia of the reduced tangent at the end state (minimum or saddle with "
             "its negative count and, for a saddle, the lowest eigenvalue, Jacobi metric); "
             "`m`: `femshell.wrinkling.wave_number` of the end state, `m "
             "wrinkles`: that of the end state minus the axisymmetric saddle of the same depth "
             "(plain Newton; near the onset the mesh's m = 0 mod 8 harmonics of the axisymmetric "
             "part outweigh the small wrinkles in the state's own spectrum).  "
             "Wall times: single solves on a shared 2-core machine with MKL_NUM_THREADS = "
             "OMP_NUM_THREADS = 1 (`load`: the 1-min load average before the solve).", ""]
    for level, data in sorted(levels.items()):
        m = data["meta"]
        on = m["onset"]
        lines += [f"## Level {level}: {m['triangles']} triangles, {m['dofs']} dofs", "",
                  f"Onset (decade rule, `find_onset` tol {ONSET_TOL:g}): delta_c = "
                  f"{on['delta_c']:.4f}, bracket [{on['bracket'][0]:.4f}, {on['bracket'][1]:.4f}],"
                  f" m_c = {on['m_c']}, {on['negative']} negative eigenvalues at delta_s = "
                  f"{on['mode_delta']:.4f} (preparation {m['prep_s']:.0f} s).  rtol = "
                  f"{m['rtol']:g}, max_iter = {m['max_iter']}, increments {m['increments']}.  "
                  f"Finished {m['finished']}, {m['total_s']:.0f} s in all.", "",
                  "| case | delta | rule | status | its | fact. (solves) | wall s | E "
                  "| E - E_ref | residual | max mu | damped | E rises | state | m | m wrinkles "
                  "| asymmetry | dW | load |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for c in data["cases"]:
            for r in c["solves"]:
                state = "-" if r.get("minimum") is None else (
                    "minimum" if r["minimum"] else f"**saddle** ({r['negative_eigenvalues']}, "
                    f"{_fmt(r.get('lowest_eigenvalue'), '.1e')})")
                status = r["status"] if r["status"] == "converged" else "**failed**"
                lines.append(
                    f"| {c['case']} | {c['delta']:.4f} | {r['rule']} | {status} | "
                    f"{r['iterations']} | {r['factorizations']} ({_fmt(r['solves'], 'd')}) | "
                    f"{r['wall_s']:.1f} | {r['energy']:.10f} | "
                    f"{_fmt(r.get('dE_vs_ref'), '+.1e')} | {r['residual']:.1e} | "
                    f"{r['max_shift']:.1e} | {r['damped_steps']} | {r['energy_rises']} | "
                    f"{state} | "
                    f"{r.get('wave_number', '-')} | {r.get('wrinkle_wave_number', '-')} | "
                    f"{_fmt(r.get('asymmetry'), '.1e')} | "
                    f"{_fmt(r.get('dW_vs_ref'), '.1e')} | {r['loadavg_before']:.2f} |")
        lines += [""] + [f"- ({c['case']}) {c['label']}" for c in data["cases"]]
        failures = [(c["case"], r["rule"], r["error"]) for c in data["cases"]
                    for r in c["solves"] if r["status"] != "converged"]
        lines += [f"- failure ({k}, `{rule}`): {err}" for k, rule, err in failures]
        lines += ["", "**Measured**: " + " ".join(conclusions(data)), ""]
        figure(data, out / f"ser_study_L{level}.png")
        lines += [f"![residual and energy per iteration, level {level}](ser_study_L{level}.png)",
                  ""]
    notes = out / "notes.md"
    if notes.exists():                  # a hand-written reading of the numbers, kept on re-runs
        lines += [notes.read_text().strip(), ""]
    (out / "report.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path, default=HERE / "reports" / "ser_study")
    parser.add_argument("--work", type=Path, default=Path("/tmp/ser_study"))
    parser.add_argument("--level", type=int, default=-1)
    parser.add_argument("--increments", type=float, nargs="+", default=[0.25, 0.5])
    parser.add_argument("--rules", nargs="+", choices=RULES, default=list(RULES))
    parser.add_argument("--max-iter", type=int, default=150)
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    logging.getLogger("femshell").setLevel(logging.WARNING)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        if "decade" not in args.rules:
            parser.error("--rules needs decade (the reference of every comparison)")
        rules = ["decade"] + [r for r in args.rules if r != "decade"]
        data = study(args.level, args.work, args.increments, rules, args.max_iter)
        text = json.dumps(data, indent=1)
        for folder in (args.work, args.out):
            (folder / f"ser_study_L{args.level}.json").write_text(text)
    report(args.out)


if __name__ == "__main__":
    main()
