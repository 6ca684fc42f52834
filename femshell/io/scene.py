"""Scene files: TOML <-> validated, frozen dataclasses; physical (SI) <-> dimensionless.

A scene says which shell, which indenter, which mesh and which outputs.  The shell may be given
dimensionless (``tau``, ``nu``, ``cap_radius``) or physical in SI units (``E``, ``nu``, ``R``, ``t``,
``L``, ``pressure``); the physical form is converted here, once, with the paper's scalings
(Taffetani & Vella 2017, section 2.2, EQ:nondimensionalization):

    l_p   = (p R^3 / (E t))^(1/2)                capillary length            [m]
    B     = E t^3 / (12 (1 - nu^2))               bending stiffness           [N m]
    tau   = p R^2 / (E t B)^(1/2)                 dimensionless pressure      [-]
    delta = delta_dim R / l_p^2                   dimensionless indentation   [-]

Everything downstream of :func:`load_scene` is dimensionless.  Every key, its unit, default and
allowed range is listed in :data:`SCHEMA` (and in docs/user-guide.md, generated from the same table).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from femshell.options import DynamicOptions, OptionsError
from femshell.reference.theory import TABLE_EDGE, ZONE_OUTER

__all__ = [
    "SceneError",
    "PhysicalShell",
    "Shell",
    "Indenter",
    "MeshSpec",
    "SolverSpec",
    "Outputs",
    "Wrinkling",
    "Scene",
    "load_scene",
    "parse_scene",
    "scene_to_toml",
    "capillary_length",
    "bending_stiffness",
    "dimensionless_pressure",
    "default_scene_path",
    "packaged_scenes",
]


class SceneError(ValueError):
    """A scene file or value that femshell cannot run; the message names the key and the fix."""


# --------------------------------------------------------------------------------------------
# Physical <-> dimensionless (one place for each scaling, section 2.2 of the paper)
# --------------------------------------------------------------------------------------------


def bending_stiffness(E: float, t: float, nu: float) -> float:
    """Bending stiffness ``B = E t^3 / (12 (1 - nu^2))`` [N m]."""
    return E * t**3 / (12.0 * (1.0 - nu**2))


def capillary_length(E: float, t: float, R: float, pressure: float) -> float:
    """Shell capillary length ``l_p = (p R^3 / (E t))^(1/2)`` [m]."""
    return math.sqrt(pressure * R**3 / (E * t))


def dimensionless_pressure(E: float, t: float, R: float, nu: float, pressure: float) -> float:
    """``tau = p R^2 / (E t B)^(1/2)`` [-]; tau^2 is the shell's bendability."""
    return pressure * R**2 / math.sqrt(E * t * bending_stiffness(E, t, nu))


# --------------------------------------------------------------------------------------------
# Dataclasses
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PhysicalShell:
    """The shell in SI units, kept so that results can be reported in physical units.

    E [Pa], R [m], t [m], L [m] (planform radius of the cap: half the base chord), pressure [Pa].
    """

    E: float
    R: float
    t: float
    L: float
    pressure: float

    def length_scale(self) -> float:
        """The capillary length l_p [m] that all dimensionless lengths are measured in."""
        return capillary_length(self.E, self.t, self.R, self.pressure)


@dataclass(frozen=True)
class Shell:
    """The dimensionless shell: ``tau`` [-], Poisson's ratio ``nu`` [-], cap radius ``L / l_p`` [-]."""

    tau: float
    nu: float
    cap_radius: float
    physical: PhysicalShell | None = None


@dataclass(frozen=True)
class Indenter:
    """Indenter kind ("point", "flat" or "none"), punch radius (l_p units) and saved depths (delta)."""

    kind: str = "point"
    radius: float = 0.0
    depths: tuple[float, ...] = ()


@dataclass(frozen=True)
class MeshSpec:
    """Element choice and mesh resolution (see :mod:`femshell.fem.mesh` for the recipe)."""

    element: str = "morley"
    inplane: str = "P2"
    m_max: int | str = "auto"
    elements_per_wavelength: float = 6.0
    level: int = 0
    punch_layer: bool = True
    layout: str = "polar"
    first_sectors: int = 8
    jitter: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class SolverSpec:
    """Damped Newton and continuation settings (:class:`femshell.options.NewtonOptions` and
    :class:`femshell.options.StepControl` fields a scene may set; :data:`SCHEMA` says which)."""

    tol: float = 1e-9
    max_iter: int = 40
    pressure_steps: int = 2
    initial_step: float = 0.25
    min_step: float = 1e-4
    max_step: float = 1.0
    backend: str = "auto"
    rtol_stagnation: float = 1e-6
    fast_iterations: int = 4
    slow_iterations: int = 10
    step_growth: float = 1.5
    step_shrink: float = 0.7
    first_attempt_max_iter: int = 40
    path: str = "quasi-static"
    linear: str = "direct"
    forcing_max: float = 1e-2
    krylov_max_iter: int = 15
    factor_precision: str = "double"
    chord_contraction: float = 0.0


@dataclass(frozen=True)
class Outputs:
    """Which stages and outputs run (each only when asked)."""

    stability: bool = False
    wrinkles: bool = False
    vtk: bool = False
    plots: bool = False
    fiber: str = "mid"
    sampling: str = "fe"


@dataclass(frozen=True)
class Wrinkling:
    """Following the shell past the wrinkling threshold (see :class:`femshell.wrinkling.BranchFollower`)."""

    follow: bool = False
    locate_onset: bool = True
    onset_tol: float = 1e-3
    imperfection: str = "mode"
    amplitude: float = 1e-2
    seed: int = 0
    max_kicks: int = 3
    slide_max_iterations: int = 300
    asymmetry_tol: float = 1e-8
    neutral_eigenvalue: float = 1e-10
    pair_tol: float = 1e-7
    onset_trials: str = "bisection"


@dataclass(frozen=True)
class Scene:
    """A validated scene: everything a run needs, dimensionless."""

    name: str
    shell: Shell
    indenter: Indenter = field(default_factory=Indenter)
    mesh: MeshSpec = field(default_factory=MeshSpec)
    solver: SolverSpec = field(default_factory=SolverSpec)
    outputs: Outputs = field(default_factory=Outputs)
    wrinkling: Wrinkling = field(default_factory=Wrinkling)
    source: str | None = None
    # [dynamic]: the dynamic path's options (the SCHEMA's keys; the other fields at defaults)
    dynamic: DynamicOptions = field(default_factory=DynamicOptions)

    @property
    def max_depth(self) -> float:
        return max(self.indenter.depths, default=0.0)


# --------------------------------------------------------------------------------------------
# The schema: one row per key (type, unit, default, range, meaning); the user guide's table comes from it
# --------------------------------------------------------------------------------------------

_REQ = object()  # marks a key without a default
_DYNAMIC = DynamicOptions()  # the [dynamic] keys' defaults


@dataclass(frozen=True)
class Key:
    type: str  # "float", "int", "bool", "str", "floats", "int|auto"
    unit: str
    default: Any
    allowed: str
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()


SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("str", "-", "scene", "non-empty text", "name of the scene, used in outputs"),
    },
    "shell": {
        "tau": Key("float", "-", _REQ, "(0, 1e6]", "dimensionless pressure p R^2/(E t B)^(1/2) "
                   "(dimensionless form)", lo=0, hi=1e6, lo_open=True),
        "nu": Key("float", "-", 0.3, "[0, 0.5)", "Poisson's ratio", lo=0, hi=0.5, hi_open=True),
        "cap_radius": Key("float", "l_p", _REQ, "(0, 1e3]", "planform radius of the cap L/l_p "
                          "(dimensionless form)", lo=0, hi=1e3, lo_open=True),
        "E": Key("float", "Pa", _REQ, "> 0", "Young's modulus (physical form)", lo=0, lo_open=True),
        "R": Key("float", "m", _REQ, "> 0", "radius of curvature of the sphere (physical form)",
                 lo=0, lo_open=True),
        "t": Key("float", "m", _REQ, "(0, R)", "thickness (physical form)", lo=0, lo_open=True),
        "L": Key("float", "m", _REQ, "(0, R]", "planform radius of the cap, half the base chord "
                 "(physical form)", lo=0, lo_open=True),
        "pressure": Key("float", "Pa", _REQ, "> 0", "internal pressure (physical form); p = 0 is "
                        "refused: l_p is undefined there", lo=0, lo_open=True),
    },
    "indenter": {
        "kind": Key("str", "-", "point", "point | flat | none", "point indenter (imposed W at the "
                    "pole), flat punch (imposed uniform deflection on a disk), or none "
                    "(pressurize only; also the default when the scene has no [indenter] section)", choices=("point", "flat", "none")),
        "radius": Key("float", "l_p (m if the shell is physical)", 0.0, "(0, cap radius)",
                      "punch radius; required for kind = flat", lo=0),
        "depths": Key("floats", "- (delta = delta_dim R / l_p^2)", (), "increasing, each in (0, 200]",
                      "indentation depths at which results are saved and reported"),
    },
    "mesh": {
        "element": Key("str", "-", "morley", "morley | argyris", "deflection element: modified "
                       "Morley (bending on Morley, membrane on its P1 interpolant) or Argyris",
                       choices=("morley", "argyris")),
        "inplane": Key("str", "-", "P2", "P1 | P2", "in-plane displacement element",
                       choices=("P1", "P2")),
        "m_max": Key("int|auto", "-", "auto", "auto or an integer in [1, 4096]", "largest azimuthal "
                     "wave number the mesh resolves; auto = 1.25 x the far-from-threshold edge "
                     "prediction 2.26 tau^(1/2) delta_max^(1/2) (at least 24)", lo=1, hi=4096),
        "elements_per_wavelength": Key("float", "-", 6.0, "[2, 64]", "sectors per azimuthal "
                                       "wavelength 2 pi/m_max", lo=2, hi=64),
        "level": Key("int", "-", 0, "[-2, 6]", "refinement level: every spacing scaled by 2^-level",
                     lo=-2, hi=6),
        "punch_layer": Key("bool", "-", True, "true | false", "resolve the bending layer at a "
                           "flat punch's rim (width 2^(1/2)/tau): the force to < 1e-3, at the "
                           "cost of more triangles near the rim (the default scene, which "
                           "turns it off: 65.8k -> 76.8k, +17 %)"),
        "layout": Key("str", "-", "polar", "polar | graded", "ring vertex counts: polar (doubling "
                      "outward, rotation order 8: the discrete states carry m = 8, 16, ...) or "
                      "graded (following the radius in multiples of a prime above m_max, zipped: "
                      "no harmonic m <= m_max)", choices=("polar", "graded")),
        "first_sectors": Key("int", "-", 8, "even, [4, 64]", "layout = polar: vertices on the "
                             "first ring around the pole, so every ring has first_sectors 2^k "
                             "(the mesh's rotation order; e.g. 22 or 26 for orders 11, 13)",
                             lo=4, hi=64),
        "jitter": Key("float", "-", 0.0, "[0, 0.4]", "turn every ring vertex along its ring by a "
                      "seeded uniform fraction in [-jitter/2, jitter/2] of its sector: same "
                      "rings and triangles, rotation order 1 (0: off)", lo=0, hi=0.4),
        "seed": Key("int", "-", 0, "[0, 2^31)", "seed of the jitter", lo=0, hi=2**31 - 1),
    },
    "solver": {
        "tol": Key("float", "-", 1e-9, "[1e-14, 1e-3]", "Newton tolerance on the scaled residual "
                   "||R||/||F_pressure||", lo=1e-14, hi=1e-3),
        "max_iter": Key("int", "-", 40, "[1, 1000]",
                        "Newton iterations per step (with [wrinkling] follow: a step's first "
                        "attempt stops at first_attempt_max_iter; its retries past the switch "
                        "and the slides off saddles go on in chunks of this while the energy "
                        "falls, up to 300)", lo=1, hi=1000),
        "pressure_steps": Key("int", "-", 2, "[1, 1000]", "load steps of the pressure ramp",
                              lo=1, hi=1000),
        "initial_step": Key("float", "-", 0.25, "(0, 100]", "first indentation step in delta",
                            lo=0, hi=100, lo_open=True),
        "min_step": Key("float", "-", 1e-4, "(0, initial_step]", "smallest step before the run "
                        "stops with a message", lo=0, hi=100, lo_open=True),
        "max_step": Key("float", "-", 1.0, "[initial_step, 100]", "largest indentation step",
                        lo=0, hi=100, lo_open=True),
        "backend": Key("str", "-", "auto", "auto | pardiso | superlu", "sparse direct solver",
                       choices=("auto", "pardiso", "superlu")),
        "rtol_stagnation": Key("float", "-", 1e-6, "[1e-14, 1e-2]", "scaled residual accepted "
                               "where Newton stagnates at the energy's round-off (a nearly "
                               "neutral wrinkle mode); a step stopped so is timed by its "
                               "iterations until the residual stayed below it",
                               lo=1e-14, hi=1e-2),
        "fast_iterations": Key("int", "-", 4, "[0, slow_iterations]", "a step that cost at "
                               "most this many Newton iterations is followed by a longer one "
                               "(x step_growth)", lo=0, hi=1000),
        "slow_iterations": Key("int", "-", 10, "[fast_iterations, 1000]", "a step that cost "
                               "more than this many Newton iterations is followed by a shorter "
                               "one (x step_shrink)", lo=0, hi=1000),
        "step_growth": Key("float", "-", 1.5, "[1, 10]", "next step over the step taken after "
                           "a fast step (at most max_step)", lo=1, hi=10),
        "step_shrink": Key("float", "-", 0.7, "(0, 1]", "next step over the step taken after "
                           "a slow step", lo=0, hi=1, lo_open=True),
        "first_attempt_max_iter": Key("int", "-", 40, "[1, 1000]", "with [wrinkling] follow: "
                                      "Newton iterations of a step's first attempt before it is "
                                      "retried from the same state with max_iter (a step not "
                                      "converged by 40 rarely is by 100)", lo=1, hi=1000),
        "path": Key("str", "-", "quasi-static", "quasi-static | dynamic", "how the depth is "
                    "followed: adaptive Newton continuation, or dynamic relaxation as ABAQUS "
                    "ran it (implicit, damped, the depth ramped in time; [dynamic]), each saved "
                    "depth held, relaxed and polished by Newton, its inertia counted",
                    choices=("quasi-static", "dynamic")),
        "linear": Key("str", "-", "direct", "direct | inexact", "the Newton system: a fresh "
                      "factorization per iteration, or CG preconditioned by the last one "
                      "(kept across iterations and steps; refactorized where CG meets negative "
                      "curvature or passes krylov_max_iter); the stability check's inertia is "
                      "always a full factorization", choices=("direct", "inexact")),
        "forcing_max": Key("float", "-", 1e-2, "[1e-10, 0.5]", "linear = inexact: the largest "
                           "(and the first) Eisenstat-Walker forcing term, CG's relative "
                           "residual", lo=1e-10, hi=0.5),
        "krylov_max_iter": Key("int", "-", 15, "[1, 1000]", "linear = inexact: CG iterations "
                               "past which the kept factorization is refactorized", lo=1, hi=1000),
        "factor_precision": Key("str", "-", "double", "double | single", "linear = inexact: "
                                "the kept (preconditioner) factorizations in double or single "
                                "precision (PARDISO's iparm(28); SuperLU: double); the Krylov "
                                "solve stays in double", choices=("double", "single")),
        "chord_contraction": Key("float", "-", 0.0, "[0, 0.9]", "linear = direct: a damped-"
                                 "Newton iteration after an unshifted one first tries the "
                                 "chord step on that one's factorization, kept where it cuts "
                                 "the residual to this fraction (e.g. 0.25); 0: a fresh "
                                 "factorization every iteration", lo=0, hi=0.9),
    },
    "outputs": {
        "stability": Key("bool", "-", False, "true | false", "stability check at every step"),
        "wrinkles": Key("bool", "-", False, "true | false", "count wrinkles ring by ring"),
        "vtk": Key("bool", "-", False, "true | false", "write the VTK time series"),
        "plots": Key("bool", "-", False, "true | false", "write matplotlib figures and off-screen "
                     "renders of the saved steps"),
        "fiber": Key("str", "-", "mid", "mid | top | bottom", "where the minimum principal stress "
                     "that counts wrinkles is taken: mid-surface (membrane) or a face "
                     "(top = outer, along +W)", choices=("mid", "top", "bottom")),
        "sampling": Key("str", "-", "fe", "fe | nearest", "how the MPS is sampled on rings: P1 "
                        "finite-element interpolation, or the nearest vertex (as the paper's "
                        "griddata 'nearest')", choices=("fe", "nearest")),
    },
    "wrinkling": {
        "follow": Key("bool", "-", False, "true | false", "follow the shell past the wrinkling "
                      "threshold: stability (inertia) at every indentation step, the onset "
                      "located, the axisymmetric branch left there by an imperfection, and a "
                      "fresh small perturbation whenever a step lands on a saddle"),
        "locate_onset": Key("bool", "-", True, "true | false", "bisect for the onset delta_c "
                            "and m_c between the last stable and the first unstable step "
                            "(summary.json 'onset')"),
        "onset_tol": Key("float", "-", 1e-3, "[1e-6, 0.1]", "relative width of the onset "
                         "bracket", lo=1e-6, hi=0.1),
        "imperfection": Key("str", "-", "mode", "mode | random", "perturbation that leaves a "
                            "saddle: the lowest eigenmode(s), or seeded white noise on W",
                            choices=("mode", "random")),
        "amplitude": Key("float", "- (x delta)", 1e-2, "(0, 1]", "max |dW| of a perturbation, "
                         "relative to the current depth delta", lo=0, hi=1, lo_open=True),
        "seed": Key("int", "-", 0, "[0, 2^31)", "random seed of the perturbations (phase of a "
                    "degenerate mode pair, or the noise)", lo=0, hi=2**31 - 1),
        "max_kicks": Key("int", "-", 3, "[0, 20]", "perturbations per step before a saddle is "
                         "accepted (and reported as such)", lo=0, hi=20),
        "slide_max_iterations": Key("int", "-", 300, "[1, 100000]", "damped-Newton iterations a "
                                    "slide off a saddle (a kick's, or a step's retry) may take "
                                    "in all, in chunks that go on while the energy falls",
                                    lo=1, hi=100000),
        "asymmetry_tol": Key("float", "-", 1e-8, "[1e-14, 1e-2]", "asymmetry (max |W - W_mean| / "
                             "max |W| over the mesh's rotations) above which a state has left "
                             "the axisymmetric branch", lo=1e-14, hi=1e-2),
        "neutral_eigenvalue": Key("float", "-", 1e-10, "(0, 1e-4]", "|lowest eigenvalue| (Jacobi "
                                  "metric) below which a wrinkled state's single negative "
                                  "eigenvalue is the pattern's neutral rotation: no kick",
                                  lo=0, hi=1e-4, lo_open=True),
        "pair_tol": Key("float", "-", 1e-7, "[1e-12, 0.1]", "relative onset bracket down to "
                        "which the bisection goes on while more than one cos / sin pair is "
                        "unstable (the first m to cross is the critical one)", lo=1e-12, hi=0.1),
        "onset_trials": Key("str", "-", "bisection", "bisection | count", "where the onset "
                            "bracket's trial depths go: halving always, or aimed at the first "
                            "cos / sin pair by the negative-eigenvalue count (N^2 linear in "
                            "delta past the onset; midpoints where that fails)",
                            choices=("bisection", "count")),
    },
    "dynamic": {
        "alpha": Key("float", "1/time", _DYNAMIC.alpha, "[0, 1e6]", "mass-proportional "
                     "damping of the dynamic path (critical for a mode of frequency omega at "
                     "2 omega)", lo=0, hi=1e6),
        "dt": Key("float", "time", _DYNAMIC.dt, "[dt_min, dt_max]", "first time step", lo=0,
                  hi=1e6, lo_open=True),
        "dt_min": Key("float", "time", _DYNAMIC.dt_min, "(0, dt]", "smallest time step "
                      "before the run stops with a message", lo=0, hi=1e6, lo_open=True),
        "dt_max": Key("float", "time", _DYNAMIC.dt_max, "[dt, 1e6]", "largest time step a "
                      "fast step may grow to", lo=0, hi=1e6, lo_open=True),
        "ramp_rate": Key("float", "delta/time", _DYNAMIC.ramp_rate, "(0, 100]", "indentation "
                         "rate of the ramp", lo=0, hi=100, lo_open=True),
        "noise": Key("float", "-", _DYNAMIC.noise, "[0, 1]", "std of the seeded white noise "
                     "on the free W vertex values of the initial state", lo=0, hi=1),
        "seed": Key("int", "-", _DYNAMIC.seed, "[0, 2^31)", "seed of that noise", lo=0,
                    hi=2**31 - 1),
        "start_depth": Key("float", "-", _DYNAMIC.start_depth, "[0, first depth)", "depth the "
                           "ramp starts from, reached quasi-statically (0: from the "
                           "pressurized state)", lo=0, hi=200),
        "relax_tol": Key("float", "-", _DYNAMIC.relax_tol, "(0, 1]", "a held depth is "
                         "relaxed at KE <= relax_tol x SE, then polished by Newton", lo=0,
                         hi=1, lo_open=True),
        "max_hold_time": Key("float", "time", _DYNAMIC.max_hold_time, "(0, 1e6]", "the "
                             "longest a saved depth is held for its motion to relax", lo=0,
                             hi=1e6, lo_open=True),
        "ke_se_warn": Key("float", "-", _DYNAMIC.ke_se_warn, "(0, 1e6]", "KE/SE of the ramp "
                          "above which the run warns: not quasi-static (the paper's "
                          "criterion, 0.1)", lo=0, hi=1e6, lo_open=True),
        "record_every": Key("int", "-", _DYNAMIC.record_every, "[1, 1e6]", "a steps.csv row "
                            "every this many time steps (and each ramp's and hold's last)",
                            lo=1, hi=10**6),
    },
}

_PHYSICAL = ("E", "R", "t", "L", "pressure")
_DIMLESS = ("tau", "cap_radius")


def _where(section: str, key: str) -> str:
    return f"[{section}] {key}" if section else key


def _check_value(section: str, key: str, value: Any, spec: Key) -> Any:
    """Type- and range-check one value; return it normalized (floats as float, lists as tuple)."""
    where = _where(section, key)
    kind = spec.type

    def is_number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if kind == "str":
        if not isinstance(value, str) or not value.strip():
            raise SceneError(f"{where} must be text ({spec.allowed}), got {value!r}")
        if spec.choices and value not in spec.choices:
            raise SceneError(f"{where} = {value!r} is not one of: {', '.join(spec.choices)}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise SceneError(f"{where} must be true or false, got {value!r}")
        return value
    if kind == "floats":
        if not isinstance(value, list) or not all(is_number(v) for v in value):
            raise SceneError(f"{where} must be a list of numbers ({spec.allowed}), got {value!r}")
        values = tuple(float(v) for v in value)
        for v in values:
            if not math.isfinite(v):
                raise SceneError(f"{where} contains {v}: every depth must be finite")
        return values
    if kind == "int|auto":
        if value == "auto":
            return value
        if not isinstance(value, int) or isinstance(value, bool):
            raise SceneError(f"{where} must be \"auto\" or an integer ({spec.allowed}), "
                             f"got {value!r}")
    elif kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise SceneError(f"{where} must be an integer in {spec.allowed}, got {value!r}")
    elif kind == "float":
        if not is_number(value):
            raise SceneError(f"{where} must be a number in {spec.allowed}, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(f"{where} = {value} must be finite ({spec.allowed})")
    if (section, key) in (("shell", "pressure"), ("shell", "tau")) and value == 0:
        raise SceneError(
            f"{where} = 0: an unpressurized shell has no capillary length l_p = (p R^3/E t)^(1/2), "
            "the unit of every femshell length and the scale of tau, so it cannot be run; "
            "femshell solves pressurized caps only. A tiny pressure runs (tau = 0.1, say, is "
            f"fine: bending-dominated). Out of range: allowed {spec.allowed}")
    if spec.lo is not None and (value < spec.lo or (spec.lo_open and value == spec.lo)):
        raise SceneError(f"{where} = {value!r} is out of range: allowed {spec.allowed}")
    if spec.hi is not None and (value > spec.hi or (spec.hi_open and value == spec.hi)):
        raise SceneError(f"{where} = {value!r} is out of range: allowed {spec.allowed}")
    return value


def _section(raw: dict, section: str) -> dict:
    """Check one section's keys against the schema; return the checked values (no defaults)."""
    table = raw.get(section, {}) if section else raw
    if not isinstance(table, dict):
        raise SceneError(f"[{section}] must be a table (a TOML section), got {table!r}")
    schema = SCHEMA[section]
    out = {}
    for key, value in table.items():
        if not section and key in SCHEMA and key != "":
            continue  # a section table
        if key not in schema:
            allowed = ", ".join(schema)
            raise SceneError(f"unknown key {_where(section, key)!r}: allowed keys are {allowed}")
        out[key] = _check_value(section, key, value, schema[key])
    return out


def _with_defaults(section: str, given: dict, skip: tuple[str, ...] = ()) -> dict:
    out = {}
    for key, spec in SCHEMA[section].items():
        if key in skip:
            continue
        if key in given:
            out[key] = given[key]
        elif spec.default is not _REQ:
            out[key] = spec.default
    return out


def _parse_shell(given: dict) -> Shell:
    phys = [k for k in _PHYSICAL if k in given]
    dim = [k for k in _DIMLESS if k in given]
    nu = given.get("nu", SCHEMA["shell"]["nu"].default)
    if phys and dim:
        raise SceneError(
            f"[shell] mixes physical keys ({', '.join(phys)}) with dimensionless ones "
            f"({', '.join(dim)}): give either E, R, t, L, pressure (SI) or tau, cap_radius"
        )
    if phys:
        missing = [k for k in _PHYSICAL if k not in given]
        if missing:
            raise SceneError(
                f"[shell] is physical (has {', '.join(phys)}) but lacks {', '.join(missing)}: "
                "give all of E [Pa], R [m], t [m], L [m], pressure [Pa]"
            )
        E, R, t, L, p = (given[k] for k in _PHYSICAL)
        if t >= R:
            raise SceneError(f"[shell] t = {t} m must be smaller than R = {R} m (a thin shell)")
        if L > R:
            raise SceneError(f"[shell] L = {L} m must not exceed R = {R} m (the cap's planform "
                             "radius is at most the sphere's radius)")
        lp = capillary_length(E, t, R, p)
        tau = dimensionless_pressure(E, t, R, nu, p)
        if not 0 < tau <= 1e6:
            raise SceneError(f"[shell] these values give tau = {tau:.4g}, outside (0, 1e6]: "
                             "check the pressure and thickness")
        return Shell(tau=tau, nu=nu, cap_radius=L / lp,
                     physical=PhysicalShell(E=E, R=R, t=t, L=L, pressure=p))
    missing = [k for k in _DIMLESS if k not in given]
    if missing:
        raise SceneError(
            f"[shell] lacks {', '.join(missing)}: give tau and cap_radius (dimensionless) or "
            "E, R, t, L, pressure (SI)"
        )
    return Shell(tau=given["tau"], nu=nu, cap_radius=given["cap_radius"])


def parse_scene(raw: dict, source: str | None = None) -> Scene:
    """Validate a scene given as a nested dict (as read from TOML) and return the frozen :class:`Scene`.

    Raises
    ------
    SceneError
        For an unknown key, a wrong type, a value out of range or an impossible combination; the
        message names the key and the allowed range.
    """
    if not isinstance(raw, dict):
        raise SceneError(f"a scene must be a TOML table, got {type(raw).__name__}")
    for key, value in raw.items():
        if key not in SCHEMA and key not in SCHEMA[""]:
            allowed = ", ".join(["name"] + [f"[{s}]" for s in SCHEMA if s])
            raise SceneError(f"unknown key or section {key!r}: allowed are {allowed}")
        if key in SCHEMA and key != "" and not isinstance(value, dict):
            raise SceneError(f"[{key}] must be a section (a TOML table), got {value!r}")
    top = _with_defaults("", _section(raw, ""))
    if "shell" not in raw:
        raise SceneError("the scene has no [shell] section: give tau, nu, cap_radius "
                         "(dimensionless) or E, nu, R, t, L, pressure (SI)")
    shell = _parse_shell(_section(raw, "shell"))
    indenter = _parse_indenter(raw, shell)
    mesh = MeshSpec(**_with_defaults("mesh", _section(raw, "mesh")))
    if mesh.first_sectors % 2:
        raise SceneError(f"[mesh] first_sectors = {mesh.first_sectors} must be even (the "
                         "diagonals alternate from sector to sector): e.g. 22 or 26")
    solver = _parse_solver(raw)
    outputs = Outputs(**_with_defaults("outputs", _section(raw, "outputs")))
    wrinkling = Wrinkling(**_with_defaults("wrinkling", _section(raw, "wrinkling")))
    _check_wrinkle_outputs(shell, indenter, mesh, outputs, wrinkling)
    dynamic = _parse_dynamic(raw, solver, indenter, wrinkling)
    return Scene(name=top["name"], shell=shell, indenter=indenter, mesh=mesh, solver=solver,
                 outputs=outputs, wrinkling=wrinkling, source=source, dynamic=dynamic)


def _parse_dynamic(raw: dict, solver: SolverSpec, indenter: Indenter,
                   wrinkling: Wrinkling) -> DynamicOptions:
    """The ``[dynamic]`` section as :class:`femshell.options.DynamicOptions` (consistent); the
    dynamic path needs an indenter, no follower, and a ramp that starts above no saved depth."""
    try:
        dynamic = DynamicOptions(**_section(raw, "dynamic"))
    except OptionsError as err:
        raise SceneError(f"[dynamic]: {err}") from None
    if solver.path != "dynamic":
        return dynamic
    if indenter.kind == "none":
        raise SceneError("[solver] path = \"dynamic\" needs an indenter: set [indenter] kind "
                         "and depths")
    if wrinkling.follow:
        raise SceneError("[solver] path = \"dynamic\" does not take [wrinkling] follow = true: "
                         "the dynamics leaves unstable states by itself (every saved depth is "
                         "polished and its inertia counted); set follow = false")
    if dynamic.start_depth >= indenter.depths[0]:
        raise SceneError(f"[dynamic] start_depth = {dynamic.start_depth} must be below the first "
                         f"saved depth {indenter.depths[0]} (the ramp starts there)")
    return dynamic


def _parse_indenter(raw: dict, shell: Shell) -> Indenter:
    """The ``[indenter]`` section: depths increasing in (0, 200], a flat punch's radius in l_p
    inside the cap; no section means pressurize only."""
    ind = _with_defaults("indenter", _section(raw, "indenter"))
    if "indenter" not in raw:
        ind["kind"] = "none"  # no [indenter] section: pressurize only
    depths = ind["depths"]
    if ind["kind"] == "none" and depths:
        raise SceneError("[indenter] depths given but kind = \"none\": set kind = \"point\" or "
                         "\"flat\", or remove depths")
    if ind["kind"] != "none" and not depths:
        raise SceneError("[indenter] depths is empty: give the indentation depths delta at which "
                         "to save results, e.g. depths = [1.0, 2.0, 5.0], or set kind = \"none\"")
    for a, b in zip(depths, depths[1:]):
        if not b > a:
            raise SceneError(f"[indenter] depths must be strictly increasing: {a} is followed by {b}")
    for d in depths:
        if not 0 < d <= 200:
            raise SceneError(f"[indenter] depths contains {d}: each depth must be in (0, 200]")
    radius = ind["radius"]
    if ind["kind"] == "flat":
        if shell.physical is not None:
            radius = radius / shell.physical.length_scale()  # metres -> l_p
        if not radius > 0:
            raise SceneError("[indenter] kind = \"flat\" needs radius > 0 (l_p units, or metres if "
                             "the shell is physical), e.g. radius = 0.005 for the paper's 5 mm punch")
        if radius >= shell.cap_radius:
            raise SceneError(f"[indenter] radius = {ind['radius']} is not smaller than the cap "
                             f"radius ({shell.cap_radius:.4g} l_p): the indenter must fit in the cap")
    elif radius != 0.0:
        raise SceneError(f"[indenter] radius = {radius} is only meaningful for kind = \"flat\"")
    return Indenter(kind=ind["kind"], radius=radius, depths=depths)


def _parse_solver(raw: dict) -> SolverSpec:
    """The ``[solver]`` section, with the step lengths and iteration counts consistent."""
    solver = SolverSpec(**_with_defaults("solver", _section(raw, "solver")))
    if solver.min_step > solver.initial_step:
        raise SceneError(f"[solver] min_step = {solver.min_step} exceeds initial_step = "
                         f"{solver.initial_step}")
    if solver.max_step < solver.initial_step:
        raise SceneError(f"[solver] max_step = {solver.max_step} is below initial_step = "
                         f"{solver.initial_step}")
    if solver.slow_iterations < solver.fast_iterations:
        raise SceneError(f"[solver] slow_iterations = {solver.slow_iterations} is below "
                         f"fast_iterations = {solver.fast_iterations}: a step cannot be both "
                         "fast and slow")
    return solver


def _check_wrinkle_outputs(shell, indenter, mesh, outputs, wrinkling) -> None:
    """Following and counting wrinkles need an indenter; counted wrinkles need a cap larger
    than the wrinkled zone and an ``m_max`` that resolves its edge wave number."""
    depths = indenter.depths
    if wrinkling.follow and indenter.kind == "none":
        raise SceneError("[wrinkling] follow = true needs an indenter: set [indenter] kind and "
                         "depths, or follow = false")
    if outputs.wrinkles and indenter.kind == "none":
        raise SceneError("[outputs] wrinkles = true needs an indenter: wrinkles form only under "
                         "indentation (set [indenter] kind and depths)")
    if outputs.wrinkles and depths:
        # far-from-threshold outer edge of the wrinkled zone, 1.19 delta^(1/2) (paper, sec. 5.2)
        edge = ZONE_OUTER * math.sqrt(max(depths))
        if edge >= 0.9 * shell.cap_radius:
            raise SceneError(
                f"the cap (radius {shell.cap_radius:.4g} l_p) is too small for the wrinkled zone at "
                f"delta = {max(depths)} (outer edge ~1.19 delta^(1/2) = {edge:.3g} l_p): lower the "
                "largest depth or enlarge the cap"
            )
    if outputs.wrinkles and mesh.m_max != "auto":
        needed = edge_wave_number_estimate(shell.tau, max(depths))
        if mesh.m_max < needed:
            raise SceneError(
                f"[mesh] m_max = {mesh.m_max} is too coarse for the wrinkles this scene asks for: "
                f"the far-from-threshold edge prediction at tau = {shell.tau:.4g}, delta = "
                f"{max(depths)} is m_edge = {TABLE_EDGE:g} tau^(1/2) delta^(1/2) = {needed}; "
                f"set m_max >= "
                f"{needed} or m_max = \"auto\"")


def edge_wave_number_estimate(tau: float, delta: float) -> int:
    """``ceil(m_edge)``, ``m_edge = 2.26 tau^(1/2) delta^(1/2)`` (paper, section 6): the largest
    wave number expected far from threshold, at the outer edge of the wrinkled zone."""
    return math.ceil(TABLE_EDGE * math.sqrt(tau * delta))


def resolved_m_max(scene: Scene) -> int:
    """The mesh's largest resolved wave number: ``[mesh] m_max``, or for "auto" 1.25 m_edge at the
    deepest depth (at least 24)."""
    if scene.mesh.m_max != "auto":
        return int(scene.mesh.m_max)
    if scene.max_depth <= 0:
        return 24
    return max(24, math.ceil(1.25 * edge_wave_number_estimate(scene.shell.tau, scene.max_depth)))


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file (TOML).  Raises :class:`SceneError` with a clear message."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"scene file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"cannot read scene file {str(path)!r}: {err}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{path}: not valid TOML: {err}") from None
    try:
        return parse_scene(raw, source=str(path))
    except SceneError as err:
        raise SceneError(f"{path}: {err}") from None


# --------------------------------------------------------------------------------------------
# Writing the resolved scene back (every default filled in)
# --------------------------------------------------------------------------------------------


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def scene_to_dict(scene: Scene) -> dict:
    """The resolved scene as a nested dict (dimensionless; the physical input kept as a comment)."""
    out = {"name": scene.name,
           "shell": {"tau": scene.shell.tau, "nu": scene.shell.nu,
                     "cap_radius": scene.shell.cap_radius},
           "indenter": dataclasses.asdict(scene.indenter),
           "mesh": dataclasses.asdict(scene.mesh),
           "solver": dataclasses.asdict(scene.solver),
           "outputs": dataclasses.asdict(scene.outputs),
           "wrinkling": dataclasses.asdict(scene.wrinkling),
           "dynamic": {k: getattr(scene.dynamic, k) for k in SCHEMA["dynamic"]}}
    out["indenter"]["depths"] = list(scene.indenter.depths)
    return out


def scene_to_toml(scene: Scene) -> str:
    """TOML text of the resolved scene; :func:`parse_scene` of it gives back an equal scene."""
    lines = [f"# resolved scene (every default filled in), from {scene.source or 'a dict'}"]
    if scene.shell.physical is not None:
        p = scene.shell.physical
        lines.append(f"# physical input: E = {p.E} Pa, R = {p.R} m, t = {p.t} m, L = {p.L} m, "
                     f"pressure = {p.pressure} Pa, l_p = {p.length_scale()} m")
    data = scene_to_dict(scene)
    lines.append(f"name = {_toml_value(data.pop('name'))}")
    for section, table in data.items():
        lines.append("")
        lines.append(f"[{section}]")
        for key, value in table.items():
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def schema_markdown() -> str:
    """The scene-key table of docs/user-guide.md, generated from :data:`SCHEMA`."""
    rows = ["| key | unit | default | allowed | meaning |", "|---|---|---|---|---|"]
    for section, keys in SCHEMA.items():
        for key, spec in keys.items():
            default = "required" if spec.default is _REQ else _toml_value(spec.default)
            if section == "shell" and key in _PHYSICAL + _DIMLESS:
                default = "required (one form)"
            cells = [f"`{_where(section, key)}`", spec.unit, default, spec.allowed, spec.doc]
            rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows)


# --------------------------------------------------------------------------------------------
# Packaged scenes
# --------------------------------------------------------------------------------------------

_SCENES = Path(__file__).parents[1] / "scenes"


def packaged_scenes() -> dict[str, Path]:
    """Name -> path of the scenes shipped with femshell."""
    return {p.stem: p for p in sorted(_SCENES.glob("*.toml"))}


def default_scene_path() -> Path:
    """The packaged default scene: the paper's tau = 188 ABAQUS cap."""
    return _SCENES / "default.toml"
