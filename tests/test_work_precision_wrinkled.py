"""The pure comparison functions of validation/work_precision_wrinkled.py (no FE run).

Two synthetic wrinkles.csv tables (as csv.DictReader gives them: strings) with known answers:
the m(rho) error is the median over the rings both tables call wrinkled of |m - m_ref| / m_ref,
rings wrinkled in one table only are counted apart, and the dominant m is the most frequent one.
"""

import math

import pytest

from conftest import validation_script


def _table(delta, rings):
    """wrinkles.csv-like rows: ``rings`` = [(rho, m, wrinkled), ...]."""
    return [dict(delta=f"{delta:g}", rho=f"{rho:.6f}", m=str(m), wrinkled=str(bool(w)))
            for rho, m, w in rings]


@pytest.fixture(scope="module")
def wpw():
    return validation_script("work_precision_wrinkled")


REF = _table(5.0, [(0.5, 10, False), (1.0, 10, True), (1.5, 10, True), (2.0, 12, True),
                   (2.5, 20, True), (3.0, 0, False)])
RUN = _table(5.0, [(0.5, 0, False), (1.0, 11, True), (1.5, 10, True), (2.0, 12, True),
                   (2.5, 20, False), (3.0, 8, True)])


def test_m_rho_error_median_over_common_wrinkled_rings(wpw):
    err = wpw.m_rho_error(RUN, REF, 5.0)
    # common wrinkled rings: rho = 1.0 (1/10), 1.5 (0), 2.0 (0) -> median 0, max 0.1
    assert err["rings"] == 3
    assert err["median"] == pytest.approx(0.0)
    assert err["max"] == pytest.approx(0.1)
    assert err["exact"] == pytest.approx(2 / 3)
    assert err["only_run"] == 1 and err["only_ref"] == 1       # rho = 3.0 / rho = 2.5


def test_m_rho_error_of_a_different_wave_number(wpw):
    run = _table(5.0, [(1.0, 15, True), (1.5, 15, True), (2.0, 18, True), (2.5, 30, True)])
    err = wpw.m_rho_error(run, REF, 5.0)
    # 5/10, 5/10, 6/12, 10/20: all 0.5
    assert err["rings"] == 4 and err["median"] == pytest.approx(0.5)
    assert err["exact"] == 0.0
    assert wpw.m_rho_error(REF, REF, 5.0)["median"] == 0.0


def test_wrinkled_flag_as_femshell_writes_it(wpw):
    # wrinkles.csv holds the flag as 1 / 0 (WrinkleCount.to_rows)
    run = [dict(r, wrinkled="1" if r["wrinkled"] == "True" else "0") for r in RUN]
    assert wpw.m_rho_error(run, REF, 5.0) == wpw.m_rho_error(RUN, REF, 5.0)
    assert wpw.zone(run, 5.0) == wpw.zone(RUN, 5.0)


def test_other_depths_and_no_common_ring(wpw):
    both = REF + _table(4.0, [(1.0, 30, True)])
    assert wpw.m_rho_error(both, REF, 5.0)["median"] == 0.0     # the delta = 4 row is ignored
    none = wpw.m_rho_error(_table(5.0, [(1.0, 10, False)]), REF, 5.0)
    assert math.isnan(none["median"]) and none["rings"] == 0 and none["only_ref"] == 4


def test_dominant_m_zone_and_relative_error(wpw):
    assert wpw.dominant_m(REF, 5.0) == 10
    assert wpw.dominant_m(_table(5.0, [(1, 12, True), (2, 11, True)]), 5.0) == 11   # tie: smaller
    assert wpw.dominant_m(_table(5.0, [(1, 12, False)]), 5.0) is None
    assert wpw.zone(RUN, 5.0) == pytest.approx((1.0, 3.0))
    assert all(math.isnan(v) for v in wpw.zone(REF, 4.0))
    assert wpw.relative_error(-1.01, -1.0) == pytest.approx(0.01)
    assert math.isnan(wpw.relative_error(None, 1.0))


def test_choose_reference_is_the_finest_finished_morley_p2(wpw):
    cases = [dict(element="morley", inplane="P2", level=0, status="complete"),
             dict(element="morley", inplane="P2", level=1, status="failed"),
             dict(element="argyris", inplane="P2", level=2, status="complete"),
             dict(element="morley", inplane="P2", level=-1, status="complete")]
    assert wpw.choose_reference(cases)["level"] == 0
    assert wpw.choose_reference(cases, level=-1)["level"] == -1
    assert wpw.choose_reference(cases, level=1) is None


def test_scene_text_is_a_valid_follow_scene(wpw):
    scene = wpw.parse("argyris", "P1", -1)
    assert scene.mesh.element == "argyris" and scene.mesh.inplane == "P1"
    assert scene.mesh.level == -1 and scene.wrinkling.follow and scene.outputs.wrinkles
    assert scene.outputs.fiber == "bottom" and tuple(scene.indenter.depths) == (4.0, 5.0)
