"""The simulated sensors: grids, latency, quantisation, bias and the seeded noise."""

from __future__ import annotations

import numpy as np
import pytest

from models.parameters import ParameterError, SensorSet, SensorSpec, load_sensors
from workbench.sim.sensors import MEASURED, Sensors


def _spec(**values) -> SensorSpec:
    base = {"rate_hz": 100.0, "noise": 0.0, "bias": 0.0, "resolution": 0.0, "latency_s": 0.0}
    return SensorSpec(**(base | values))


def _set(**specs) -> SensorSet:
    names = ("a_x", "a_y", "r", "omega", "delta", "omega_m", "M_m", "V_batt", "I_batt")
    return SensorSet(**{n: specs.get(n, _spec()) for n in names})


def test_latency_rate_and_quantisation_without_noise():
    sensors = Sensors(_set(r=_spec(rate_hz=50.0, latency_s=0.02, resolution=0.1)), 0.01, 10, seed=0)
    truth = np.outer(np.arange(11) * 0.26, np.ones(len(MEASURED)))
    for k in range(11):
        sensors.measure(k, truth[k])
    col = MEASURED.index("r")
    held = [sensors.latest(k)[col] for k in range(11)]
    # taken every second sample, 2 samples late, rounded to 0.1
    expected = [0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.6, 1.6, 2.1]
    np.testing.assert_allclose(held, expected, atol=1e-12)
    assert sensors.taken(3)[col] == 0 and sensors.taken(4)[col] == 1
    assert np.isnan(sensors.at(3)[col]) and sensors.at(4)[col] == pytest.approx(1.0)
    other = MEASURED.index("a_y")  # 100 Hz, no latency, no quantisation
    np.testing.assert_allclose(sensors.latest(7)[other], 7 * 0.26)


def test_noise_and_bias_follow_the_seed_and_their_levels():
    spec = _set(a_y=_spec(noise=0.05, bias=0.1))
    col = MEASURED.index("a_y")

    def series(seed: int) -> np.ndarray:
        s = Sensors(spec, 0.01, 2000, seed)
        for k in range(2001):
            s.measure(k, np.zeros(len(MEASURED)))
        return s.values[:, col]

    a, b, c = series(7), series(7), series(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert np.std(a) == pytest.approx(0.05, rel=0.1)  # white noise about the run's bias
    biases = [np.mean(series(seed)) for seed in range(40)]
    assert np.std(biases) == pytest.approx(0.1, rel=0.3)


def test_default_sensor_file_loads_and_a_negative_noise_is_refused(tmp_path):
    sensors = load_sensors()
    assert sensors.omega.latency_s >= sensors.r.latency_s > 0
    bad = tmp_path / "bad.yaml"
    bad.write_text("omega: {noise: -1}\n")
    with pytest.raises(ParameterError, match=r"sensors\.omega\.noise.*-1"):
        load_sensors(bad)
