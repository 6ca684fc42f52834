"""VTK time series (one .vtu per saved step plus a .pvd index) and off-screen pictures.

The .vtu files hold P1 point data (W, U, stresses, MPS, ...) on the planform triangulation, with
the points at (x, y, 0) in units of l_p: ParaView's "Warp By Scalar" on W shows the shell.  Each
file is complete before the index names it (written to a temporary name, then renamed), so an
interrupted run leaves a readable series of every step written.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np

from femshell.atomic import atomic_path, write_atomic

__all__ = ["VtkSeries", "read_pvd"]


class VtkSeries:
    """A ``.pvd``-indexed series of ``.vtu`` files in ``folder``.

    Parameters
    ----------
    folder
        Output folder (created if missing).
    points
        Vertex coordinates, shape (2, n_points) or (n_points, 2), in l_p.
    triangles
        Vertex indices, shape (3, n_triangles) or (n_triangles, 3).
    name
        Base name of the files: ``name.pvd`` and ``name_00000.vtu``, ...
    """

    def __init__(self, folder: str | Path, points: np.ndarray, triangles: np.ndarray,
                 name: str = "shell"):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        points = np.asarray(points, dtype=float)
        if points.shape[0] == 2 and points.shape[1] != 2:
            points = points.T
        triangles = np.asarray(triangles)
        if triangles.shape[0] == 3 and triangles.shape[1] != 3:
            triangles = triangles.T
        self.points = np.column_stack([points, np.zeros(len(points))])
        self.triangles = np.ascontiguousarray(triangles, dtype=np.int64)
        self.name = name
        self.entries: list[tuple[float, str]] = read_pvd(self.pvd_path) if self.pvd_path.exists() \
            else []

    @property
    def pvd_path(self) -> Path:
        return self.folder / f"{self.name}.pvd"

    def write_step(self, time: float, point_data: dict[str, np.ndarray]) -> Path:
        """Write one step's fields (arrays of shape (n_points,) or (n_points, k)) and index it."""
        data = {}
        for key, value in point_data.items():
            value = np.asarray(value, dtype=float)
            if value.shape[0] != len(self.points):
                value = value.T
            if value.shape[0] != len(self.points):
                raise ValueError(f"field {key!r} has shape {np.shape(point_data[key])}, expected "
                                 f"({len(self.points)},) or ({len(self.points)}, k)")
            if not np.all(np.isfinite(value)):
                raise FloatingPointError(f"field {key!r} has NaN or Inf at time {time}")
            data[key] = value
        # replace an entry at the same time (a resumed run rewriting its last step)
        self.entries = [(t, f) for t, f in self.entries if not np.isclose(t, time, rtol=0,
                                                                           atol=1e-12)]
        fname = f"{self.name}_{len(self.entries):05d}.vtu"
        mesh = meshio.Mesh(self.points, [("triangle", self.triangles)], point_data=data)
        with atomic_path(self.folder / fname, suffix=".vtu") as tmp:
            meshio.write(tmp, mesh, file_format="vtu")
        self.entries.append((float(time), fname))
        self._write_index()
        return self.folder / fname

    def _write_index(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1")
        coll = ET.SubElement(root, "Collection")
        for t, fname in self.entries:
            ET.SubElement(coll, "DataSet", timestep=repr(t), part="0", file=fname)
        write_atomic(self.pvd_path, ET.tostring(root, encoding="unicode") + "\n")


def read_pvd(path: str | Path) -> list[tuple[float, str]]:
    """(time, file name) entries of a ``.pvd`` index."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]
