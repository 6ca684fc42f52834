"""femshell: finite elements for pressurized, indented shallow spherical shells.

Föppl–von Kármán shallow-shell model of Taffetani & Vella, "Regimes of wrinkling in pressurized
elastic shells" (Phil. Trans. R. Soc. A, 2017).  Everything inside the package is dimensionless:
lengths in the shell capillary length ``l_p = (p R^3 / E t)^(1/2)``, deflection ``W = R w / l_p^2``,
stresses in units of ``p R``.  Physical (SI) units appear only at the scene boundary
(:mod:`femshell.io.scene`).

Layout (each subpackage imports only those before it; none imports the command line):

- :mod:`femshell.reference` -- the 1D axisymmetric solver, its near-threshold analysis, the
  paper's closed-form predictions (imports nothing of femshell);
- :mod:`femshell.solve.linalg` -- sparse factorizations (imports nothing of femshell);
- :mod:`femshell.atomic` -- atomic file writes with the user's umask (imports nothing of femshell);
- :mod:`femshell.fem` -- polar mesh, shell model, assembly, elements, stresses;
- :mod:`femshell.post` -- fields of a state and wrinkle counting on rings;
- :mod:`femshell.solve` -- damped Newton, the loading path, stability;
- :mod:`femshell.wrinkling` -- onset, branch switch, following past the threshold;
- :mod:`femshell.io` -- scenes, run folders, VTK, figures, renders, progress;
- :mod:`femshell.run` and :mod:`femshell.sweep` -- a scene run end to end, a family of them on
  Dask;
- :mod:`femshell.cli` -- the command line.

The names below are the public API, imported on first use so that ``import femshell`` stays
light.
"""

import importlib

__version__ = "0.1.0"

_PUBLIC = {
    "polar_mesh": "femshell.fem.mesh", "recipe_for": "femshell.fem.mesh",
    "ShellModel": "femshell.fem.model",
    "pressurize": "femshell.solve.path", "indent": "femshell.solve.path",
    "newton": "femshell.solve.newton",
    "find_onset": "femshell.wrinkling", "switch_branch": "femshell.wrinkling",
    "BranchFollower": "femshell.wrinkling",
    "count_wrinkles": "femshell.post.wrinkle_count",
    "minimum_principal_stress": "femshell.fem.stress",
    "load_scene": "femshell.io.scene", "Scene": "femshell.io.scene",
    "run_scene": "femshell.run",
    "indentation_path": "femshell.reference.axisym",
    "near_threshold_onset": "femshell.reference.near_threshold",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name):
    """Import a public name's module on first use (PEP 562)."""
    try:
        module = _PUBLIC[name]
    except KeyError:
        raise AttributeError(f"module 'femshell' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)
