"""Azimuthal spectra of the saved states, ring by ring: ``spectra.npz`` of a run folder.

Per saved depth two power spectra (power per azimuthal wave number ``m``):

- of the deflection ``W - <W>`` on the mesh's own rings of vertices nearest the counting rings
  (:func:`femshell.wrinkling.diagnostics.ring_spectrum`: an exact DFT, so the mesh's imprint on
  a discrete axisymmetric state shows at its own level, not aliased into low ``m``);
- of the minimum principal stress (MPS) on the counting rings of ``wrinkles.csv``
  (:func:`femshell.post.fields.wrinkle_radii`), sampled as the count samples it.

Why: a counted ``m`` says which wave number wins on a ring; the spectrum says by how much, and
whether the mesh's rotation order (``m = 8, 16, ...`` on the polar layout) carries power before
the onset.  Written with ``[outputs] wrinkles``, rewritten atomically after each saved depth.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from femshell.atomic import write_atomic

__all__ = ["SPECTRA_FILE", "read_spectra", "state_spectra", "write_spectra"]

SPECTRA_FILE = "spectra.npz"

#: the arrays of one depth, stacked along a first axis of depths in ``spectra.npz``
FIELDS = ("delta", "w_rho", "w_vertices", "w_power", "mps_rho", "mps_power")


def state_spectra(model, x, delta: float, m_max: int, rings) -> dict[str, np.ndarray]:
    """Power per wave number ``m = 0 .. m_max`` of ``W - <W>`` of the state ``x`` (shape
    ``(n_dofs,)``) at depth ``delta`` and of its MPS ``rings`` (``(radii, values)`` of
    :func:`femshell.post.fields.mps_rings`, the rings the count reads).

    Returns ``{"delta": (), "w_rho": (n_rings,), "w_vertices": (n_rings,), "w_power":
    (n_rings, m_max + 1), "mps_rho": (n_rings,), "mps_power": (n_rings, m_max + 1)}``: radii in
    l_p, power in units of the field squared (``A² / 4`` for ``A cos mθ``), the ring mean
    removed (``m = 0`` is 0), NaN beyond a mesh ring's resolution.
    """
    from femshell.wrinkling.diagnostics import ring_spectrum

    radii, values = rings
    w_rho, w_vertices, w_power = ring_spectrum(model.mesh.p, model.nodal_deflection(x), radii,
                                               m_max)
    n_theta = values.shape[1]
    c = np.fft.rfft(values - values.mean(axis=1, keepdims=True), axis=1) / n_theta
    mps_power = np.abs(c[:, :m_max + 1]) ** 2
    return {"delta": np.float64(delta), "w_rho": w_rho, "w_vertices": w_vertices,
            "w_power": w_power, "mps_rho": radii, "mps_power": mps_power}


def read_spectra(path) -> list[dict[str, np.ndarray]]:
    """The per-depth spectra of a ``spectra.npz`` (an empty list if there is none)."""
    path = Path(path)
    if not path.is_file():
        return []
    with np.load(path) as data:
        stacked = {k: data[k] for k in FIELDS}
    return [{k: stacked[k][i] for k in FIELDS} for i in range(stacked["delta"].size)]


def write_spectra(path, entries: list[dict[str, np.ndarray]]) -> Path:
    """Write ``entries`` (:func:`state_spectra` results, one per depth, sorted by depth, a depth
    given twice kept once: the last) atomically to ``path``."""
    by_depth = {float(e["delta"]): e for e in entries}
    ordered = [by_depth[d] for d in sorted(by_depth)]
    buf = io.BytesIO()
    np.savez(buf, **{k: np.stack([e[k] for e in ordered]) for k in FIELDS})
    write_atomic(Path(path), buf.getvalue())
    return Path(path)
