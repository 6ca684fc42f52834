"""VTK time series: read back with pyvista, fields and time values intact."""

import numpy as np
import pytest
from skfem import MeshTri

from femshell.io.export import VtkSeries, read_pvd

pv = pytest.importorskip("pyvista")


def test_series_reads_back_in_pyvista(tmp_path):
    mesh = MeshTri.init_circle(3)
    series = VtkSeries(tmp_path, mesh.p, mesh.t)
    x, y = mesh.p
    for delta in (0.5, 1.0, 2.0):
        series.write_step(delta, {"W": -delta * np.exp(-(x**2 + y**2)),
                                  "U": np.column_stack([x, y]) * delta})
    assert [t for t, _ in read_pvd(tmp_path / "shell.pvd")] == [0.5, 1.0, 2.0]
    reader = pv.get_reader(str(tmp_path / "shell.pvd"))
    assert np.allclose(reader.time_values, [0.5, 1.0, 2.0])
    reader.set_active_time_value(2.0)
    grid = reader.read()[0]
    assert grid.n_points == mesh.p.shape[1] and grid.n_cells == mesh.t.shape[1]
    assert np.allclose(grid.point_data["W"], -2.0 * np.exp(-(x**2 + y**2)))
    assert grid.point_data["U"].shape == (mesh.p.shape[1], 2)


def test_nan_field_refused(tmp_path):
    mesh = MeshTri()
    series = VtkSeries(tmp_path, mesh.p, mesh.t)
    with pytest.raises(FloatingPointError, match="W"):
        series.write_step(0.0, {"W": np.array([0.0, np.nan, 0.0, 0.0])})
    assert not (tmp_path / "shell.pvd").exists()
