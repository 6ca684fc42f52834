"""Stress profiles at a fixed indentation depth: the paper's figure ``stressprofs``.

Taffetani & Vella, section 2c: at ``delta = 4`` the unbounded, point-indented shell has a
radial stress that is tensile everywhere, and a hoop stress that is compressive in an annulus
``0.5 <~ rho <~ 1.3``; as ``tau`` grows both approach the membrane limit (``tau = inf``).

This script solves the axisymmetric shallow-shell equations (:mod:`femshell.reference.axisym`) for
``tau = 100, 1000, 1e4`` and the membrane, and writes into the output folder

- ``stress_profiles.png``: sigma_rr and sigma_tt against rho, one curve per tau, and the
  distance of each hoop-stress curve from the membrane one (the approach to the limit);
- ``stress_profiles.csv``: the same data, one column per (stress, tau);
- and prints the compressive band of each curve.

Run::

    python validation/stress_profiles.py [OUT_DIR]      # default validation/out/
"""

import pathlib
import sys

import numpy as np

from femshell.reference.axisym import stress_profiles

DELTA = 4.0
TAUS = (100.0, 1000.0, 1e4, np.inf)


def _label(tau):
    return "membrane" if not np.isfinite(tau) else f"tau={tau:g}"


def compressive_band(rho, sigma_tt):
    """First and last radius where the hoop stress is negative (None if nowhere)."""
    neg = np.nonzero(sigma_tt < 0.0)[0]
    if neg.size == 0:
        return None
    return float(rho[neg[0]]), float(rho[neg[-1]])


def main(out_dir="validation/out"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rho, profiles = stress_profiles(delta=DELTA, taus=TAUS, rho_max=3.0, n_points=601)

    header = ["rho"]
    columns = [rho]
    for tau, (s_rr, s_tt) in profiles.items():
        header += [f"sigma_rr_{_label(tau)}", f"sigma_tt_{_label(tau)}"]
        columns += [s_rr, s_tt]
    np.savetxt(out / "stress_profiles.csv", np.column_stack(columns), delimiter=",",
               header=",".join(header), comments="")

    fig, (ax_rr, ax_tt, ax_gap) = plt.subplots(1, 3, figsize=(14, 4), sharex=True)
    membrane = profiles.get(np.inf)
    for tau, (s_rr, s_tt) in profiles.items():
        style = "k--" if not np.isfinite(tau) else "-"
        ax_rr.plot(rho, s_rr, style, label=_label(tau))
        ax_tt.plot(rho, s_tt, style, label=_label(tau))
        if membrane is not None and np.isfinite(tau):
            ax_gap.semilogy(rho, np.abs(s_tt - membrane[1]), label=_label(tau))
        print(f"{_label(tau):>10}: hoop stress < 0 on {compressive_band(rho, s_tt)}")
    ax_tt.axhline(0.0, color="grey", ls="-.", lw=0.8)
    ax_rr.set(xlabel=r"$\rho$", ylabel=r"$\sigma_{rr}$", ylim=(0, 3))
    ax_tt.set(xlabel=r"$\rho$", ylabel=r"$\sigma_{\theta\theta}$", ylim=(-0.5, 1.5))
    ax_gap.set(xlabel=r"$\rho$",
               ylabel=r"$|\sigma_{\theta\theta} - \sigma_{\theta\theta}^{membrane}|$")
    ax_rr.legend()
    fig.suptitle(rf"Axisymmetric stresses at $\delta = {DELTA:g}$ (unbounded shell)")
    fig.tight_layout()
    fig.savefig(out / "stress_profiles.png", dpi=150)
    plt.close(fig)
    return out


if __name__ == "__main__":
    main(*sys.argv[1:2])
