"""Wrinkle counting on rings (femshell.post.wrinkle_count), on synthetic fields with known counts.

The exact answers are those built into the fields: ``cos(m(rho) theta)`` has ``m(rho)`` troughs
on the ring ``rho``.  Noise is Gaussian with a fixed seed.
"""

import csv

import numpy as np
import pytest

from femshell.post import wrinkle_count as wrinkles

RADII = np.linspace(0.2, 1.5, 14)


def true_m(rho):
    """Wave number built into :func:`graded_field`: m = round(20 + 30 rho)."""
    return np.round(20 + 30 * np.asarray(rho))


def graded_field(x, y):
    """cos(m(rho) theta) with m = round(20 + 30 rho): the count changes from ring to ring."""
    return np.cos(true_m(np.hypot(x, y)) * np.arctan2(y, x))


def polar_cloud(n_rings, n_sectors, radius=2.0):
    """Nodes of a polar mesh (shape (2, n)), alternate rings staggered by half a sector."""
    r = np.linspace(0.0, radius, n_rings)[1:]
    t = 2 * np.pi * np.arange(n_sectors) / n_sectors
    rr, tt = np.meshgrid(r, t, indexing="ij")
    tt = tt + (np.arange(r.size)[:, None] % 2) * np.pi / n_sectors
    return np.vstack([np.r_[0.0, (rr * np.cos(tt)).ravel()],
                      np.r_[0.0, (rr * np.sin(tt)).ravel()]])


def test_clean_graded_field_exact():
    # every criterion returns the built-in m exactly on a clean signal
    result = wrinkles.count_wrinkles(graded_field, RADII, n_theta=2048)
    m = true_m(RADII)
    assert np.array_equal(result.m, m)
    assert np.array_equal(result.m_fft, m)
    assert np.array_equal(result.m_prominence, m)
    assert result.wrinkled.all()
    # m_err: criteria agree, neighbours differ by 3 -> 3/2 (definition in WrinkleCount)
    assert np.allclose(result.m_err, 1.5)
    assert (result.inner_radius, result.outer_radius) == (RADII[0], RADII[-1])


@pytest.mark.parametrize("noise", [0.05, 0.10, 0.20])
def test_noisy_graded_field(noise):
    # Gaussian noise of 5-20 % of the amplitude: the smoothed hysteresis count is exact (measured
    # on 50 seeds: exact up to 30 %); without smoothing, 20 % noise gave errors up to 2 troughs
    # on 62 % of the seeds (a ~3.6 sigma swing across the 0.6 h band), hence the smoothing.
    # The prominence count is exact too (raw, without smoothing: +-1 at 20 % on 6 % of seeds).
    rng = np.random.default_rng(int(100 * noise))
    signal = wrinkles.sample_rings(graded_field, RADII, 2048)
    signal = signal + noise * rng.standard_normal(signal.shape)
    m = true_m(RADII)
    assert np.array_equal(wrinkles.count_troughs(signal), m)
    assert np.array_equal(wrinkles.fft_wave_number(signal), m)
    assert np.array_equal(wrinkles.count_prominent_troughs(signal), m)


def test_noise_beyond_design_is_flagged():
    # 50 % noise: trough and prominence counts may be off by one (measured on 4-8 % of 50
    # seeds), the FFT stays exact -> the error bar m_err covers the true m on every ring
    rng = np.random.default_rng(50)

    def noisy(x, y):
        return graded_field(x, y) + 0.5 * rng.standard_normal(np.shape(x))

    result = wrinkles.count_wrinkles(noisy, RADII)
    m = true_m(RADII)
    assert np.array_equal(result.m_fft, m)
    assert np.max(np.abs(result.m - m)) <= 1
    assert np.max(np.abs(result.m_prominence - m)) <= 1
    assert np.all(result.m_err >= np.abs(result.m - m))
    # and without smoothing both counts degrade (measured: off by several to tens)
    signal = wrinkles.sample_rings(noisy, RADII, 2048)
    assert np.max(np.abs(wrinkles.count_troughs(signal, smoothing=0) - m)) > 1
    assert np.max(np.abs(wrinkles.count_prominent_troughs(signal, smoothing=0) - m)) > 1


def test_hysteresis_ignores_ripple_and_notches():
    # cos(m theta) + 0.15 sin(10 m theta): the ripple's slope (1.5 m) beats the signal's at
    # every upward crossing, so a naive count of downward zero crossings gives 2 m (measured 50);
    # the hysteresis band (0.6 h ~ 0.7 > ripple 0.15) does not.  A notch of depth 0.2 on each
    # crest is not a trough either.
    theta = wrinkles.ring_angles(8192)
    m = 25
    rippled = np.cos(m * theta) + 0.15 * np.sin(10 * m * theta)
    naive = np.count_nonzero((rippled[1:] < 0) & (rippled[:-1] >= 0))
    assert naive == 2 * m
    assert wrinkles.count_troughs(rippled) == m
    notched = np.cos(m * theta) - 0.2 * np.exp(-((np.cos(m * theta) - 1) / 0.01) ** 2)
    assert wrinkles.count_troughs(notched) == m
    # shapes: 1D ring -> scalar, (a, b, n) -> (a, b); a constant ring has no trough
    assert wrinkles.count_troughs(np.cos(7 * theta)).shape == ()
    assert wrinkles.count_troughs(np.ones((2, 3, 64))).tolist() == [[0] * 3] * 2
    assert wrinkles.fft_wave_number(np.ones((2, 64))).tolist() == [0, 0]


@pytest.mark.parametrize("depth, exact", [(0.3, True), (0.5, True), (0.7, False)])
def test_amplitude_modulation(depth, exact):
    # (1 + depth cos theta) cos(40 theta) + 10 % noise.  The troughs at the weak side reach
    # -(1 - depth); the low band is at -0.3 h ~ -0.3 (1 + depth): exact up to depth 0.5
    # (amplitude 3:1 around the ring); at 0.7 (5.7:1) the weakest troughs are missed (measured
    # 30-31 of 40 over 20 seeds), while the FFT still finds 40.
    theta = wrinkles.ring_angles(2048)
    rng = np.random.default_rng(1)
    signal = (1 + depth * np.cos(theta + 0.3)) * np.cos(40 * theta)
    signal = signal + 0.1 * rng.standard_normal(theta.shape)
    assert wrinkles.fft_wave_number(signal) == 40
    if exact:
        assert wrinkles.count_troughs(signal) == 40
    else:
        assert 25 <= wrinkles.count_troughs(signal) < 40


def test_mps_like_signal_with_flat_crests():
    # MPS in the wrinkled zone: compressive troughs, relaxed (zero) in between
    theta = wrinkles.ring_angles(2048)
    signal = np.minimum(np.cos(33 * theta), 0.0)
    assert wrinkles.count_troughs(signal) == 33
    assert wrinkles.count_prominent_troughs(signal) == 33
    assert wrinkles.fft_wave_number(signal) == 33


def dislocated_field(x, y, m0=30, rho0=1.0, width=0.01):
    """A wrinkle appears between rings: phase m0 theta + s(rho) (theta - sin theta), with s
    stepping from 0 to 1 across rho0, so rings inside carry m0 and rings outside m0 + 1 (the
    extra wrinkle is inserted around theta = pi; at rho0 the ring sees a phase defect)."""
    r = np.hypot(x, y)
    t = np.mod(np.arctan2(y, x), 2 * np.pi)
    s = 0.5 * (1 + np.tanh((r - rho0) / width))
    return -0.2 + np.cos(m0 * t + s * (t - np.sin(t)))


def test_dislocation_between_rings():
    radii = np.array([0.8, 0.85, 0.9, 0.95, 1.05, 1.1, 1.15, 1.2])
    result = wrinkles.count_wrinkles(dislocated_field, radii)
    assert np.array_equal(result.m, [30, 30, 30, 30, 31, 31, 31, 31])
    assert np.array_equal(result.m_fft, result.m)
    # only the two rings either side of the dislocation carry the neighbour uncertainty 1/2
    assert np.array_equal(result.m_err, [0, 0, 0, 0.5, 0.5, 0, 0, 0])


def test_non_wrinkled_rings():
    # wrinkles in the annulus 0.5 < rho < 1.0 only; pure tension (0.5 + 1e-9 noise) elsewhere
    rng = np.random.default_rng(3)

    def field(x, y):
        r = np.hypot(x, y)
        inside = (r > 0.5) & (r < 1.0)
        return np.where(inside, -0.1 + np.cos(40 * np.arctan2(y, x)),
                        0.5 + 1e-9 * rng.standard_normal(np.shape(x)))

    radii = np.linspace(0.2, 1.3, 12)
    result = wrinkles.count_wrinkles(field, radii)
    inside = (radii > 0.5) & (radii < 1.0)
    assert np.array_equal(result.wrinkled, inside)
    assert np.array_equal(result.m, np.where(inside, 40, 0))
    assert result.inner_radius == pytest.approx(0.6) and result.outer_radius == pytest.approx(0.9)
    # uniformly compressed, unbuckled ring: compressive but variation 1e-3 << 0.1 |mean|
    flat = wrinkles.count_wrinkles(
        lambda x, y: -0.5 + 1e-3 * rng.standard_normal(np.shape(x)), [1.0])
    assert not flat.wrinkled[0] and flat.m[0] == 0
    assert np.isnan(flat.inner_radius) and np.isnan(flat.outer_radius)
    # an ovalised ring (m = 2) is not wrinkled (min_wave_number = 3)
    oval = wrinkles.count_wrinkles(lambda x, y: np.cos(2 * np.arctan2(y, x)), [1.0])
    assert not oval.wrinkled[0]


def test_nearest_node_matches_exact_when_resolved():
    # polar cloud with 256 sectors: >= 3.9 nodes per wavelength for m <= 65 -> nearest-node counts
    # equal the exact (callable) counts on every ring (measured: still exact at 200 sectors,
    # 3.1 nodes per wavelength; the smoothing irons out the nearest-node staircase)
    radii = np.linspace(0.3, 1.5, 7)
    points = polar_cloud(121, 256)
    exact = wrinkles.count_wrinkles(graded_field, radii)
    nearest = wrinkles.count_wrinkles((points, graded_field(*points)), radii)
    for name in ("m", "m_fft", "m_prominence"):
        assert np.array_equal(getattr(nearest, name), getattr(exact, name))
    assert np.array_equal(nearest.m, true_m(radii))
    # the (n, 2) layout is accepted too
    sampler = wrinkles.nearest_node_sampler(points.T, graded_field(*points))
    assert np.array_equal(sampler(points[0], points[1]), graded_field(*points))


def test_nearest_node_under_resolved():
    # measured on the staggered cloud: 2.4 nodes per wavelength (128 sectors, m = 53 on rho = 1.1)
    # gives 3 spurious troughs while the FFT stays exact, so m_err >= |m - m_true| flags it;
    # below 2 nodes per wavelength (64 sectors, m = 41 on rho = 0.7) the signal aliases to
    # 64 - 41 = 23 and no criterion can recover m (the count is wrong, not flagged).
    points = polar_cloud(121, 128)
    result = wrinkles.count_wrinkles((points, graded_field(*points)), [1.1])
    assert result.m[0] != 53 and result.m_fft[0] == 53
    assert result.m_err[0] >= abs(result.m[0] - 53)
    points = polar_cloud(121, 64)
    aliased = wrinkles.sample_rings((points, graded_field(*points)), [0.7], 2048)
    assert wrinkles.fft_wave_number(aliased)[0] == 64 - 41


def test_sample_rings_geometry_and_errors():
    # sampler sees flat arrays; row i holds ring radii[i] at theta_j = 2 pi j / n
    got = wrinkles.sample_rings(lambda x, y: np.hypot(x, y) + np.arctan2(y, x) * 0, [0.5, 2.0], 16)
    assert got.shape == (2, 16) and np.allclose(got, [[0.5], [2.0]])
    x_of_ring = wrinkles.sample_rings(lambda x, y: x, [1.0], 8)[0]
    assert np.allclose(x_of_ring, np.cos(2 * np.pi * np.arange(8) / 8))
    with pytest.raises(ValueError, match="non-finite values on rings"):
        wrinkles.sample_rings(lambda x, y: np.where(np.hypot(x, y) > 1, np.nan, 0.0),
                              [0.5, 1.5], 16)
    with pytest.raises(ValueError, match="n_theta must be an integer >= 8"):
        wrinkles.sample_rings(graded_field, [1.0], 4)
    with pytest.raises(ValueError, match="field must be a callable"):
        wrinkles.sample_rings(np.zeros(3), [1.0], 16)
    with pytest.raises(ValueError, match="one value per"):
        wrinkles.sample_rings(lambda x, y: np.zeros(3), [1.0], 16)
    with pytest.raises(ValueError, match="lower must be in"):
        wrinkles.count_troughs(np.zeros((1, 16)), lower=1.5)


def test_rows_and_csv(tmp_path):
    result = wrinkles.count_wrinkles(graded_field, RADII[:3])
    rows = result.to_rows(delta=5.0)
    assert list(rows[0]) == ["delta", "rho", "m", "m_fft", "m_prominence", "m_err", "wrinkled",
                             "level", "amplitude"]
    assert rows[1]["m"] == true_m(RADII[1]) and rows[1]["wrinkled"] == 1
    path = tmp_path / "wrinkles.csv"
    result.to_csv(path, delta=5.0)
    with open(path) as handle:
        back = list(csv.DictReader(handle))
    assert [int(r["m"]) for r in back] == true_m(RADII[:3]).astype(int).tolist()
    assert float(back[2]["rho"]) == pytest.approx(RADII[2], rel=1e-15)


def test_partly_wrinkled_ring():
    # MPS-like troughs on half the ring only (cos(40 theta) for theta < pi: 20 troughs), with a
    # weak tilt 0.1 cos(theta): the counts give the 20 wrinkles; the FFT gives the local wave
    # number 40 (mode >= 3; an m = 1 tilt of 0.2 would win the plain argmax) -> m_err = 20.
    theta = wrinkles.ring_angles(2048)
    signal = np.where(theta < np.pi, np.minimum(np.cos(40 * theta), 0.0), 0.0)
    signal = signal + 0.1 * np.cos(theta)
    assert wrinkles.count_troughs(signal) == 20
    assert wrinkles.count_prominent_troughs(signal) == 20
    assert wrinkles.fft_wave_number(signal, min_mode=3) == 40
    assert wrinkles.fft_wave_number(signal + 0.1 * np.cos(theta)) == 1


def test_minimum_principal_stress_of_a_wrinkled_annulus():
    # stress given in polar form, radial tension 1, hoop -0.2 + 0.5 cos(36 theta) (< 1 always, so
    # the MPS is the hoop stress, by hand), rotated to Cartesian: the MPS pipeline counts 36
    from femshell.fem import stress

    def mps(x, y):
        t = np.arctan2(y, x)
        c, s = np.cos(t), np.sin(t)
        s_rr, s_tt = 1.0, -0.2 + 0.5 * np.cos(36 * t)
        sigma = np.array([s_rr * c ** 2 + s_tt * s ** 2, s_rr * s ** 2 + s_tt * c ** 2,
                          (s_rr - s_tt) * s * c])
        return stress.minimum_principal_stress(sigma)

    result = wrinkles.count_wrinkles(mps, [0.5, 1.0])
    assert np.array_equal(result.m, [36, 36]) and result.wrinkled.all()
    assert result.level == pytest.approx([-0.2, -0.2], abs=1e-12)


def test_max_wave_number_rejects_unresolved_pattern():
    # a "pattern" at m = 32 on a ring of 64 sectors (2 elements per wavelength) is the mesh's
    # imprint, not a wrinkle; at m = 12 (5.3 per wavelength) it counts
    theta = np.linspace(0, 2 * np.pi, 2048, endpoint=False)
    for m, expected in ((32, False), (12, True)):
        def field(x, y, m=m):
            return -1.0 + 2.0 * np.cos(m * np.arctan2(y, x))
        result = wrinkles.count_wrinkles(field, [1.0], n_theta=theta.size,
                                         max_wave_number=64 // 4)
        assert bool(result.wrinkled[0]) is expected
        if expected:
            assert result.m[0] == m


def test_sampled_rings_count_as_the_sampler_they_came_from():
    # the run samples the MPS once for both the count and spectra.npz: the count of the
    # sampled rings must be the count of the sampler, ring by ring
    from femshell.post.wrinkle_count import count_wrinkles, sample_rings

    radii = np.linspace(0.5, 1.5, 7)

    def field(x, y):
        r, t = np.hypot(x, y), np.arctan2(y, x)
        return -1.0 + np.cos(np.round(12 * r) * t)

    direct = count_wrinkles(field, radii, n_theta=1024)
    sampled = count_wrinkles(sample_rings(field, radii, 1024), radii)
    for name in direct.columns:
        np.testing.assert_array_equal(getattr(direct, name), getattr(sampled, name))
    assert direct.wrinkled.sum() >= 5
    assert np.all(direct.m[direct.wrinkled] == np.round(12 * radii)[direct.wrinkled])
    with pytest.raises(ValueError, match="do not match"):
        count_wrinkles(sample_rings(field, radii, 1024), radii[:3])
