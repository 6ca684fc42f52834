r"""Pressurize and indent a small clamped cap; the force beside the 1D axisymmetric solver.

A shallow spherical cap of radius ``L = 6 l_p``, clamped at its edge, is inflated to the
dimensionless pressure ``tau = p R^2 / (E t B)^(1/2) = 60`` and then pushed at its pole by a
point indenter to the depths ``delta = 0.5, 1, 2`` (in ``l_p^2 / R``).  The indentation force

.. math::

    F = \frac{d\Pi}{d\delta} \quad (\text{units of } p\,l_p^2)

is read off the equilibrium at each depth.  Before wrinkling the state is axisymmetric, so
:func:`femshell.indentation_path` (a converged 1D finite-element solution of the same FvK
equations in ``rho``) is the reference.  On this coarse mesh
(``level = -2``, about 1.3k Morley triangles) the 2D force is above the 1D one by about 2 % at
``delta = 0.5`` and 0.5 % at ``delta = 2``; ``run(level=-1)`` halves every spacing and cuts the
gap 4-5 times (0.5 %, 0.09 %): the discretization error falls as ``h^2``.

Run it with ``python examples/pressurize_and_indent.py``: it prints the table and writes
``pressurize_and_indent.png``.
"""

from femshell import ShellModel, indent, indentation_path, polar_mesh, pressurize, recipe_for

TAU, NU, CAP = 60.0, 0.3, 6.0     # pressure, Poisson's ratio, cap radius (l_p)
DEPTHS = (0.5, 1.0, 2.0)          # indentation depths (l_p^2 / R)


def run(depths=DEPTHS, level=-2):
    """Forces of the 2D model and of the 1D solver at ``depths``.

    Returns ``dict(delta, force_2d, force_1d)``, each a list of floats, one per depth.
    """
    # the mesh: polar, graded toward the pole and resolving m <= 24 around it
    recipe = recipe_for(CAP, 24, delta_max=max(depths), tau=TAU, level=level)
    model = ShellModel(polar_mesh(recipe), TAU, NU)
    constraints = model.clamped_edge()               # W = W' = U = 0 at rho = L

    # inflate from the flat state, then indent from the pressurized equilibrium
    x_p = pressurize(model, constraints, rtol=1e-10).state
    saved = indent(model, constraints, x_p, list(depths), rtol=1e-10, initial_step=0.5)
    force_2d = [record["force"] for record, _ in saved]

    # the same cap in 1D: axisymmetric states at the same depths
    force_1d = [state.force for state in indentation_path(depths, TAU, NU, cap_radius=CAP)]
    return dict(delta=list(depths), force_2d=force_2d, force_1d=force_1d)


def print_table(result):
    """Print depth, both forces and their relative difference, one row per depth."""
    print(f"{'delta':>6} {'F (2D)':>10} {'F (1D)':>10} {'2D/1D - 1':>10}")
    for d, f2, f1 in zip(result["delta"], result["force_2d"], result["force_1d"]):
        print(f"{d:6.2f} {f2:10.6f} {f1:10.6f} {f2 / f1 - 1:+10.2e}")


if __name__ == "__main__":
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = run()
    print_table(result)
    fig, ax = plt.subplots()
    ax.plot(result["delta"], result["force_2d"], "o", label="2D (femshell)")
    ax.plot(result["delta"], result["force_1d"], "-", label="1D axisymmetric")
    ax.set(xlabel=r"$\delta$", ylabel=r"$F / (p\,l_p^2)$",
           title=rf"$\tau = {TAU:g}$, $L = {CAP:g}$")
    ax.legend()
    fig.savefig("pressurize_and_indent.png", dpi=150)
