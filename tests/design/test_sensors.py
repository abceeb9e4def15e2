"""Encoder quantisation in the sensor model: a reading is a whole number of counts, within half a
count of the (noisy) angle; the strain gauges are not quantised; bad steps are refused."""

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.design.estimation import MeasurementModel, measurement_model
from flexcontrol.errors import InputError

COUNT = 2 * np.pi / 2 ** 16  # a 16-bit encoder, rad per count


def test_encoder_readings_are_whole_counts_within_half_a_count():
    arm = Arm.from_preset()
    exact = measurement_model(arm, noise_std=0.0)
    counted = measurement_model(arm, noise_std=0.0, encoder_resolution=COUNT)
    rng = np.random.default_rng(0)
    for x in rng.uniform(-1, 1, (50, 12)) * np.r_[3, 3, 1e-2 * np.ones(10)]:
        y, y0 = counted(0.0, x), exact(0.0, x)
        n = y[:2] / COUNT
        np.testing.assert_allclose(n, np.round(n), atol=1e-6)             # whole counts (to round-off)
        assert np.all(np.abs(y[:2] - y0[:2]) <= COUNT / 2 * (1 + 1e-9))
        np.testing.assert_array_equal(y[2:], y0[2:])                      # strain gauges: not quantised


def test_noise_then_quantisation_is_deterministic():
    arm = Arm.from_preset()
    a = measurement_model(arm, seed=4, encoder_resolution=COUNT, rate=1000.0)
    b = measurement_model(arm, seed=4, encoder_resolution=COUNT, rate=1000.0)
    x = np.r_[0.3, -0.2, np.zeros(10)]
    np.testing.assert_array_equal([a(k * 1e-3, x) for k in range(20)], [b(k * 1e-3, x) for k in range(20)])


@pytest.mark.parametrize("value", [-1.0, float("nan"), True, "1e-3"])
def test_a_bad_encoder_resolution_is_refused(value):
    with pytest.raises(InputError, match="encoder_resolution must be an angle per count >= 0 in rad"):
        measurement_model(Arm.from_preset(), encoder_resolution=value)


def test_a_resolution_of_the_wrong_size_is_refused():
    with pytest.raises(InputError, match="resolution must be 2 quantisation steps >= 0"):
        MeasurementModel(np.eye(2, 6), [0.0, 0.0], 0, resolution=[1e-3])
