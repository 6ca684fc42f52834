r"""Wrinkling onset on a small cap, beside the 1D near-threshold analysis.

A clamped cap of radius ``L = 6 l_p`` at ``tau = 40`` is indented at its pole.  The
axisymmetric state loses stability at a critical depth ``delta_c``: the lowest eigenvalue of the
reduced tangent stiffness crosses zero, and its eigenvector is a wrinkle ``cos(m_c theta)``.
:func:`femshell.find_onset` walks the 2D path, checks the stability at each step from
``check_from`` on, and bisects between the last stable and the first unstable depth until the
bracket is ``tol`` wide.

The 1D near-threshold (NT) analysis, :func:`femshell.near_threshold_onset`, linearizes the same
FvK energy about the 1D axisymmetric state in modes ``w(rho) cos(m theta)`` and finds the first
depth where some ``m`` makes the second variation indefinite: for this cap ``delta_c = 4.0844``,
``m_c = 9``.  On this mesh (``level = -1`` with the recipe's near-threshold band, 4k Morley
triangles) the 2D onset comes about 3 % early, with the same ``m_c``: a coarse band softens
the discrete modes a little.

Run it with ``python examples/onset_small_cap.py``: it prints both onsets and plots the number of
unstable modes at the depths checked (``onset_small_cap.png``).
"""

from femshell import (ShellModel, find_onset, near_threshold_onset, polar_mesh, pressurize,
                      recipe_for)

TAU, NU, CAP = 40.0, 0.3, 6.0     # pressure, Poisson's ratio, cap radius (l_p)
DELTA_MAX = 4.5                   # deepest depth walked: 1.1 x the 1D onset


def run(level=-1):
    """The 2D onset and the 1D NT onset of the cap.

    Returns ``dict(delta_c, m_c, bracket, delta_c_1d, m_c_1d, steps)``; ``steps`` are the
    stability records of the walk and the bisection (``delta``, ``negative_eigenvalues``, ...).
    """
    # the near-threshold band (rho <= 1.5) is refined: coarser, the wrinkles lock
    recipe = recipe_for(CAP, 12, delta_max=DELTA_MAX, tau=TAU, level=level, onset_band=True)
    model = ShellModel(polar_mesh(recipe), TAU, NU)
    constraints = model.clamped_edge()
    x_p = pressurize(model, constraints, pressure_steps=1).state

    # walk to DELTA_MAX, checking stability from delta = 3.6, then bisect to a 1 % bracket
    onset = find_onset(model, constraints, x_p, DELTA_MAX, tol=1e-2, pair_tol=1e-2,
                       check_from=0.8 * DELTA_MAX, initial_step=0.5, max_step=1.0)

    # the 1D NT analysis of the same clamped cap, scanned from delta = 3.5
    nt = near_threshold_onset(TAU, NU, cap_radius=CAP, delta_start=3.5, tol=1e-4)
    return dict(delta_c=onset.delta_c, m_c=onset.m_c, bracket=onset.bracket,
                delta_c_1d=nt.delta_c, m_c_1d=nt.m_c, steps=onset.steps)


if __name__ == "__main__":
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = run()
    lo, hi = result["bracket"]
    print(f"2D: delta_c = {result['delta_c']:.4f} in [{lo:.4f}, {hi:.4f}], m_c = {result['m_c']}")
    print(f"1D: delta_c = {result['delta_c_1d']:.4f}, m_c = {result['m_c_1d']}")
    print(f"2D / 1D - 1 = {result['delta_c'] / result['delta_c_1d'] - 1:+.2%}")
    checked = sorted((s["delta"], s["negative_eigenvalues"]) for s in result["steps"]
                     if "negative_eigenvalues" in s)
    fig, ax = plt.subplots()
    ax.plot(*zip(*checked), "o", label="2D: negative eigenvalues")
    ax.axvspan(lo, hi, color="C0", alpha=0.3, label=r"2D $\delta_c$ bracket")
    ax.axvline(result["delta_c_1d"], color="k", ls="--", label=r"1D NT $\delta_c$")
    ax.set(xlabel=r"$\delta$", ylabel="unstable modes",
           title=rf"$\tau = {TAU:g}$, $L = {CAP:g}$")
    ax.legend()
    fig.savefig("onset_small_cap.png", dpi=150)
