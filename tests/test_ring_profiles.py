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
