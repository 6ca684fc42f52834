import os

import matplotlib

matplotlib.use("Agg")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")


import importlib.util  # noqa: E402
import pathlib  # noqa: E402
import sys  # noqa: E402

import pytest  # noqa: E402


def validation_script(name):
    """The module of ``validation/<name>.py`` (validation scripts are not a package), registered
    in ``sys.modules`` so that its dataclasses can look their module up."""
    path = pathlib.Path(__file__).resolve().parents[1] / "validation" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def vertex_deflection_dofs(model):
    """Global indices of the deflection's vertex-value dofs, in vertex order (shape
    ``(n_vertices,)``): where a test sets ``W`` at the mesh vertices."""
    import numpy as np

    return np.arange(model.n_dofs)[model.deflection_dofs][model.deflection_basis.nodal_dofs[0]]


#: the coarse cap of the wrinkling / follower fast tests: tau = 20, radius 5, far below onset
TINY_TAU, TINY_CAP = 20.0, 5.0


@pytest.fixture(scope="module")
def tiny():
    """A coarse cap (2.6k triangles, tau = 20, radius 5), pressurized: the onset is far beyond
    delta = 1.  Returns ``(model, constraints, x_p)``."""
    from femshell.fem.mesh import polar_mesh, recipe_for
    from femshell.fem.model import ShellModel
    from femshell.solve.path import pressurize

    mesh = polar_mesh(recipe_for(TINY_CAP, 16, delta_max=1.0, tau=TINY_TAU, level=-2))
    model = ShellModel(mesh, TINY_TAU, 0.3)
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, pressure_steps=1).state
    return model, constraints, x_p


@pytest.fixture(scope="module")
def can_render():
    """Skip unless off-screen rendering works on this machine."""
    from femshell.io import render

    try:
        render.check_rendering()
    except RuntimeError as exc:
        pytest.skip(str(exc))
