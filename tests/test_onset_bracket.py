"""Where the onset bracket's trial depths go (`femshell.wrinkling.onset.OnsetBracket`), driven by
a synthetic neutral curve: the count-guided rule must end in the same window as bisection (the
first cos / sin pair unstable at `hi`, `lo` stable, within `tol`) in fewer trials, and never in
many more on a count law it does not model."""

import numpy as np
import pytest

from femshell.wrinkling.onset import OnsetBracket, onset_by_count

TOL, PAIR_TOL = 1e-2, 1e-7   # the default scene's [wrinkling] onset_tol, pair_tol


def parabolic_count(delta, delta_0=2.7258, a=9.8e-4, m_0=20.37):
    """Negative eigenvalues of an axisymmetric state at ``delta``: a cos / sin pair for every
    wave number m whose neutral depth ``delta_0 + a (m - m_0)^2`` lies below it (the near-
    threshold neutral curve, flat near its minimum; constants as on the default scene, where
    N^2 grows at ~16,000 per unit depth)."""
    m = np.arange(1, 200)
    return 2 * int(np.sum(delta_0 + a * (m - m_0) ** 2 < delta))


def v_shaped_count(delta, delta_0=2.7258, a=2e-3, m_0=20.37):
    """The same with a neutral curve linear in |m - m_0|: N grows linearly, N^2 is convex."""
    m = np.arange(1, 200)
    return 2 * int(np.sum(delta_0 + a * np.abs(m - m_0) < delta))


def narrow(count, rule, lo=2.0, hi=3.0):
    """Run the bracket as `locate_onset` does, the follower's unstable step giving the first
    count; returns the bracket and its trial depths."""
    bracket = OnsetBracket(lo, hi, TOL, PAIR_TOL, rule, counts=[(hi, count(hi))])
    trials = []
    while bracket.is_open():
        t = bracket.trial()
        assert bracket.lo < t < bracket.hi
        trials.append(t)
        n = count(t)
        if n == 0:
            bracket.stable(t)
        else:
            bracket.unstable(t, n)
        assert len(trials) < 60
    return bracket, trials


def first_crossing(count, lo=2.0, hi=3.0):
    while hi - lo > 1e-12:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if count(mid) == 0 else (lo, mid)
    return hi


@pytest.mark.parametrize("count", [parabolic_count, v_shaped_count])
def test_count_guided_trials_end_where_bisection_does(count):
    crossing = first_crossing(count)
    for rule in ("count", "bisection"):
        bracket, _ = narrow(count, rule)
        # the same stopping window: lo stable, hi one cos / sin pair, the onset between them
        assert count(bracket.lo) == 0 and bracket.negative_hi == count(bracket.hi) == 2
        assert bracket.lo < crossing <= bracket.hi
        assert bracket.hi - bracket.lo <= TOL * bracket.hi


def test_count_guided_trials_need_fewer_points_on_the_near_threshold_curve():
    _, guided = narrow(parabolic_count, "count")
    _, halved = narrow(parabolic_count, "bisection")
    # measured: 11 bisection points (the default scene's own count), 8 guided
    assert len(halved) == 11
    assert len(guided) <= 8


#: The 1D near-threshold neutral curve delta_c(m) of the paper's cap (tau = 188.8, point load,
#: far field): `femshell.reference.near_threshold.critical_depth(188.8, m, indenter="point",
#: delta_start=1.0, tol=1e-7)`, m = 8, 10, ..., 48 (flat near m = 18, asymmetric, nearly linear
#: in m far from its minimum)
NT_M = np.arange(8, 49, 2)
NT_DELTA_C = np.array([3.390003, 3.185421, 3.081371, 3.02768, 3.002991, 2.996722, 3.003013,
                       3.018328, 3.040389, 3.067652, 3.099022, 3.133701, 3.171089, 3.210726,
                       3.252253, 3.295382, 3.339886, 3.385576, 3.432299, 3.479927, 3.528354])


def test_count_guided_trials_save_a_sixth_on_the_papers_neutral_curve():
    from scipy.interpolate import CubicSpline

    every_m = np.arange(8, 49)
    delta_c = CubicSpline(NT_M, NT_DELTA_C)(every_m)
    saved, worst, cases = 0, 0, 0
    for lo in (1.5, 2.0, 2.5, 2.8, 2.9):          # the last stable step and the step length
        for h in (0.25, 0.5, 1.0):
            for shift in np.linspace(0.0, 0.01, 5):  # where the integers fall on the curve
                def count(d):
                    return 2 * int(np.sum(delta_c + shift < d))
                if count(lo + h) == 0:
                    continue
                guided = narrow(count, "count", lo, lo + h)
                halved = narrow(count, "bisection", lo, lo + h)
                for bracket, _ in (guided, halved):
                    assert bracket.negative_hi == 2 and count(bracket.lo) == 0
                n_guided, n_halved = len(guided[1]), len(halved[1])
                saved += n_halved - n_guided
                worst = max(worst, n_guided - n_halved)
                cases += 1
    # measured: 39 brackets, 322 bisection points against 262 guided (-19 %), at worst +2
    assert cases == 39
    assert saved >= 0.15 * 322 and worst <= 2


def test_count_guided_trials_stay_within_twice_bisection_where_the_model_is_wrong():
    # a neutral curve linear in |m - m_0|: N^2 is convex and the model's onset lags above the
    # true one until a third count picks N ~ delta - delta_c (measured: 9 against 7)
    _, guided = narrow(v_shaped_count, "count")
    _, halved = narrow(v_shaped_count, "bisection")
    assert len(guided) <= 2 * len(halved)


def test_the_count_model_is_exact_on_a_square_root_law():
    # N^2 = c (delta - delta_c) through any two points gives delta_c and c back
    c, delta_c = 16384.0, 2.7256
    counts = [(d, np.sqrt(c * (d - delta_c))) for d in (2.75, 2.7344, 3.0)]
    estimate, slope, p = onset_by_count(counts)
    assert p == 2 and estimate == pytest.approx(delta_c, rel=1e-12)
    assert slope == pytest.approx(c, rel=1e-12)
    # and N = c (delta - delta_c), a linear law, is told from it by the third point
    linear = [(d, c * (d - delta_c)) for d in (2.75, 2.7344, 3.0)]
    estimate, slope, p = onset_by_count(linear)
    assert p == 1 and estimate == pytest.approx(delta_c, rel=1e-12)
    assert onset_by_count(counts[:1]) is None
    assert onset_by_count([(2.8, 6), (2.9, 6)]) is None     # no growth: no model
