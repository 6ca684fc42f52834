"""The case function of validation/work_precision.py on its cheapest case (Morley + P2, level -2).

A 2032-triangle mesh, pressurize + indent to delta = 1 by a point indenter.  The force bound 3e-2
is ~2x this mesh's error against the converged 1D solver (+1.30e-2 at delta = 1, point indenter,
Morley, resolved mesh, level -2; validation/reports/compare_1d/compare_1d.md), which this case
repeats: it catches a broken case function or a regression, not the last digit.
"""

import math

from conftest import validation_script


def test_morley_p2_coarsest_case_record():
    wp = validation_script("work_precision")
    rec = wp.run_case("morley", "P2", -2)
    assert (rec["element"], rec["inplane"], rec["level"]) == ("morley", "P2", -2)
    for key in ("wall_s", "setup_s", "force", "force_1d", "force_error", "hoop_error",
                "hoop_error_abs", "hoop_error_rho", "hoop_scale_1d"):
        assert math.isfinite(rec[key]), key
    assert all(math.isfinite(v) for v in rec["loadavg_before"] + rec["loadavg_after"])
    assert rec["triangles"] > 0 and rec["dofs"] > rec["triangles"]
    assert rec["wall_s"] > 0
    assert 0.25 <= rec["hoop_error_rho"] <= 6.0
    assert abs(rec["force_error"]) < 3e-2
    assert 0 < rec["hoop_error"] < 0.2        # measured 2.9e-2 (near rho = 0.32)
