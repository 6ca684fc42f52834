"""validation/ring_profiles.py: the strongest azimuthal modes of a ring, on a known signal."""

import numpy as np

from conftest import validation_script


def test_strongest_modes_of_a_period_doubled_ring():
    # the d33 delta = 25 profile's shape: ten deep folds, shallow troughs between (cos 10 + cos 20)
    rp = validation_script("ring_profiles")
    theta = np.linspace(0.0, 2.0 * np.pi, 4096, endpoint=False)
    rows = np.stack([3.0 + np.cos(10 * theta) + 0.9 * np.cos(20 * theta)
                     + 0.1 * np.sin(16 * theta), np.cos(40 * theta)])
    modes, amplitude = rp.strongest_modes(rows)
    np.testing.assert_array_equal(modes[0], [10, 20, 16])
    np.testing.assert_allclose(amplitude[0], [1.0, 0.9, 0.1], rtol=1e-9)   # exact: on-grid modes
    assert modes[1, 0] == 40 and amplitude[1, 0] == 1.0


def test_glide_probe_reads_a_rotation_as_the_same_phase_shift_on_every_ring():
    # validation/glide_probe.py: W = A(rho) cos(m (theta - theta0)) on a polar point cloud; the
    # pattern rotated by dtheta moves the phase by -m dtheta on every ring, the amplitudes fixed
    # (nearest-node sampling of a 2048-sector cloud: phase to ~1e-3, amplitude to 1e-2, its
    # change under the rotation to 1e-3)
    gp = validation_script("glide_probe")
    m, radii = 41, np.array([0.6, 0.9, 1.2, 1.4])
    rho, theta = np.meshgrid(np.linspace(0.5, 1.5, 101), np.linspace(0, 2 * np.pi, 2048,
                                                                     endpoint=False))
    points = np.stack([(rho * np.cos(theta)).ravel(), (rho * np.sin(theta)).ravel()])

    def pattern(theta0):
        return ((1.0 + rho) * np.cos(m * (theta - theta0)) + 0.3 * rho).ravel()

    (a0, p0), (a1, p1) = gp.mode_on_rings(points, pattern(0.0), radii, m), \
        gp.mode_on_rings(points, pattern(2e-3), radii, m)
    np.testing.assert_allclose(a0, 1.0 + radii, rtol=1e-2)
    np.testing.assert_allclose(a1, a0, rtol=1e-3)
    np.testing.assert_allclose(p1 - p0, -m * 2e-3, atol=2e-3)
