"""Sensor models: the velocity filter against scipy, noise statistics, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from arfic.control.base import N_MEAS
from arfic.core.errors import ConfigError
from arfic.plant.sensors import N_SENSOR_STATE, SensorParams, butterworth2, sense


@pytest.mark.parametrize("fc,dt", [(150.0, 1e-3), (20.0, 1e-3), (400.0, 1e-3), (50.0, 2e-4)])
def test_butterworth_matches_scipy(fc, dt):
    b, a = butterworth2(fc, dt)
    bs, as_ = butter(2, fc, fs=1.0 / dt)
    np.testing.assert_allclose(b, bs, rtol=1e-12)
    np.testing.assert_allclose(a, as_, rtol=1e-12, atol=1e-15)


def test_velocity_estimate_is_the_filtered_backward_difference():
    """The compiled biquad equals scipy's lfilter on the same quantised positions."""
    dt, n = 1e-3, 2000
    sp_ = SensorParams(profile="realistic", position_noise=0.0)
    sp = sp_.pack(dt)
    t = np.arange(n) * dt
    x_true = 0.01 * np.sin(2 * np.pi * 0.7 * t) + 0.02 * t
    meas, sstate = np.zeros(N_MEAS), np.zeros(N_SENSOR_STATE)
    v_est, x_meas = np.empty(n), np.empty(n)
    noise = np.zeros(4)
    for k in range(n):
        sense(t[k], np.array([x_true[k], 0.0, 1e6, 1e6, 0.0]), 0.0, 1e-3, True, sp, noise, sstate, meas)
        v_est[k], x_meas[k] = meas[2], meas[1]
    assert np.all(np.abs(x_meas - x_true) <= 0.5e-6 + 1e-15)  # quantised to 1 µm
    raw = np.diff(x_meas, prepend=x_meas[0]) / dt
    b, a = butter(2, 150.0, fs=1 / dt)
    np.testing.assert_allclose(v_est, lfilter(b, a, raw), atol=1e-12)


def test_pressure_noise_statistics():
    sp = SensorParams(profile="realistic").pack(1e-3)
    rng = np.random.default_rng(1)
    meas, sstate = np.zeros(N_MEAS), np.zeros(N_SENSOR_STATE)
    p1 = []
    for _ in range(4000):
        sense(
            0.0, np.array([0.0, 0.0, 5e6, 4e6, 1e6]), 3848.5, 3.8485e-3, True, sp, rng.standard_normal(4), sstate, meas
        )
        p1.append(meas[3])
    assert abs(np.std(p1) - 2e4) < 0.05 * 2e4 and abs(np.mean(p1) - 5e6) < 2e3


def test_ideal_sensors_are_exact():
    sp = SensorParams().pack(1e-3)
    meas = np.zeros(N_MEAS)
    x = np.array([0.1, 0.02, 5e6, 4e6, 1e6])
    sense(0.5, x, 3848.5, 3.8485e-3, True, sp, np.ones(4), np.zeros(N_SENSOR_STATE), meas)
    np.testing.assert_array_equal(meas, [0.5, 0.1, 0.02, 5e6, 4e6, 3848.5])


def test_filter_cutoff_above_nyquist_is_an_error():
    with pytest.raises(ConfigError, match="Nyquist"):
        SensorParams(profile="realistic", velocity_cutoff=600.0).pack(1e-3)


def test_noise_stream_kept_draws_are_the_generators_numbers():
    """Streams of one seed drawn in other chunk sizes, after and between kept draws, give the generator's
    own sequence; a kept draw is a copy (writing into it changes no later draw)."""
    from arfic.plant import sensors

    sensors._DRAWS.clear()
    sp = SensorParams(profile="realistic")
    want = np.random.default_rng(7).standard_normal((300, 4))
    a = sp.noise_stream(7)
    first = a(100)
    first[:] = 0.0
    got_a = np.concatenate([first, a(150), a(50)])
    got_b = np.concatenate([sp.noise_stream(7)(100), sp.noise_stream(7)(100)])  # each its own stream
    c = sp.noise_stream(7)
    got_c = np.concatenate([c(100), c(150), c(20), c(30)])  # kept, kept, then new chunks from the kept state
    assert np.array_equal(got_a[100:], want[100:])
    assert np.array_equal(got_b, np.concatenate([want[:100], want[:100]]))
    assert np.array_equal(got_c, want)
    assert np.array_equal(sp.noise_stream(8)(100), np.random.default_rng(8).standard_normal((100, 4)))
    assert len(sensors._DRAWS) <= sensors._DRAWS_MAX
