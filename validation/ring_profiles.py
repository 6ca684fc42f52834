r"""Ring profiles of a saved step: the deflection ``W`` beside the minimum principal stress.

The wrinkle count (``wrinkles.csv``) is the number of troughs of the MPS on each ring
(:func:`femshell.post.wrinkle_count.count_troughs`).  Where that count and the MPS's FFT peak disagree by a
factor of two (``m_err`` in the FT report), this script shows what the shell itself does: it
samples ``W - <W>_ring`` (the wrinkles proper) and the MPS field of the VTK series on a few rings
(nearest node, as the paper's griddata) and gives, per ring and field, the trough count and the
three strongest azimuthal modes with their amplitudes relative to the strongest.

Usage::

    python validation/ring_profiles.py RUN_DIR DELTA RHO[,RHO...] OUT.png [--field mps]

Writes ``OUT.png`` (one row per ring: ``W`` left, the MPS right) and prints the table as
markdown.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import meshio  # noqa: E402
import numpy as np  # noqa: E402

from femshell.io.export import read_pvd  # noqa: E402
from femshell.post.wrinkle_count import (count_troughs, nearest_node_sampler, ring_angles,  # noqa: E402
                               sample_rings)


def strongest_modes(rows, n=3, min_mode=1):
    """The ``n`` strongest azimuthal modes ``>= min_mode`` of each ring and their amplitudes
    relative to the strongest; shapes ``(rings, n)``."""
    spectrum = np.abs(np.fft.rfft(rows - rows.mean(axis=1, keepdims=True), axis=1))
    spectrum[:, :min_mode] = 0.0
    modes = np.argsort(spectrum, axis=1)[:, ::-1][:, :n]
    amplitude = np.take_along_axis(spectrum, modes, axis=1)
    return modes, amplitude / np.maximum(amplitude[:, :1], np.finfo(float).tiny)


def ring_profiles(run_dir, delta, radii, field="mps", n_theta=4096):
    """``theta`` and ``{"W": rows, field: rows}`` (each ``(len(radii), n_theta)``, ``W`` minus
    its ring mean) of the saved step at ``delta`` in ``run_dir``'s VTK series."""
    run_dir = Path(run_dir)
    names = [f for t, f in read_pvd(run_dir / "shell.pvd") if np.isclose(t, delta, atol=1e-9)]
    if not names:
        raise SystemExit(f"no saved step at delta = {delta} in {run_dir / 'shell.pvd'}")
    mesh = meshio.read(run_dir / names[-1])
    points = np.asarray(mesh.points)[:, :2]
    theta = ring_angles(n_theta)
    rows = {}
    for name in ("W", field):
        values = np.asarray(mesh.point_data[name], dtype=float)
        sampled = sample_rings(nearest_node_sampler(points, values), radii, n_theta)
        rows[name] = sampled - sampled.mean(axis=1, keepdims=True) if name == "W" else sampled
    return theta, rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir")
    parser.add_argument("delta", type=float)
    parser.add_argument("radii", help="comma-separated ring radii rho")
    parser.add_argument("out")
    parser.add_argument("--field", default="mps", help="the counting field (point data name)")
    args = parser.parse_args(argv)
    radii = np.array([float(r) for r in args.radii.split(",")])
    theta, rows = ring_profiles(args.run_dir, args.delta, radii, args.field)

    fig, axes = plt.subplots(radii.size, 2, figsize=(11, 1.9 * radii.size), sharex=True,
                             squeeze=False)
    print(f"| rho | field | troughs | strongest modes (relative amplitude) |\n|---|---|---|---|")
    for col, name in enumerate(("W", args.field)):
        troughs = count_troughs(rows[name])
        modes, amplitude = strongest_modes(rows[name])
        for i, rho in enumerate(radii):
            ax = axes[i, col]
            ax.plot(np.degrees(theta), rows[name][i], lw=0.7)
            ax.axhline(0.0, color="0.6", lw=0.5, ls="--")
            top = ", ".join(f"{m} ({a:.2f})" for m, a in zip(modes[i], amplitude[i]))
            ax.set_title(rf"{name}, $\rho$ = {rho:g}: {troughs[i]} troughs; modes {top}",
                         fontsize=8)
            print(f"| {rho:g} | {name} | {troughs[i]} | {top} |")
    for ax in axes[-1]:
        ax.set_xlabel(r"$\theta$ (degrees)")
        ax.set_xlim(0, 360)
    axes[0, 0].set_ylabel(r"$W - \langle W\rangle$")
    axes[0, 1].set_ylabel(args.field)
    fig.suptitle(f"{Path(args.run_dir).name}, delta = {args.delta:g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
