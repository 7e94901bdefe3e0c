"""Tests of the metrics on synthetic signals with known answers."""

import math

from adaptive_rbf_control import metrics
import numpy as np
import pytest


def test_rms_of_a_sine_is_amplitude_over_root_two():
    t = np.arange(0.0, 5.0, 1e-3)  # whole periods of 1 Hz
    error = 0.3 * np.sin(2 * math.pi * t)
    assert metrics.rms(error) == pytest.approx(0.3 / math.sqrt(2), rel=1e-9)
    both = np.column_stack((error, 2.0 * error))
    np.testing.assert_allclose(metrics.rms(both), [0.3 / math.sqrt(2), 0.6 / math.sqrt(2)])


def test_rms_and_peak_after_a_time():
    t = np.arange(0.0, 10.0, 0.01)
    error = np.where(t < 4.0, 5.0, 0.5 * np.sin(2 * math.pi * t))
    assert metrics.rms(error, t, after_s=4.0) == pytest.approx(0.5 / math.sqrt(2), rel=1e-6)
    assert metrics.peak(error) == 5.0
    assert metrics.peak(error, t, after_s=4.0) == pytest.approx(0.5, rel=1e-3)
    with pytest.raises(ValueError, match='needs the sample times'):
        metrics.rms(error, after_s=1.0)
    with pytest.raises(ValueError, match='no sample'):
        metrics.rms(error, t, after_s=11.0)


def test_settling_time_of_a_first_order_response():
    """Response 1 - exp(-(t - 2) / tau) to an event at 2 s enters the 2 % band at tau ln 50."""
    tau, dt = 0.5, 1e-4
    t = np.arange(0.0, 6.0, dt)
    y = np.where(t < 2.0, 0.0, 1.0 - np.exp(-(t - 2.0) / tau))
    settling = metrics.settling_time(t, y, 1.0, 2.0, 0.02)
    assert settling == pytest.approx(tau * math.log(50.0), abs=2 * dt)


def test_settling_time_counts_the_last_exit_and_edge_cases():
    t = np.arange(0.0, 10.0, 0.1)
    y = np.zeros_like(t)
    y[(t > 3.0) & (t < 3.5)] = 1.0  # leaves the band once, comes back
    assert metrics.settling_time(t, y, 0.0, 1.0, 0.1) == pytest.approx(3.5 - 1.0, abs=1e-9)
    assert metrics.settling_time(t, np.zeros_like(t), 0.0, 1.0, 0.1) == 0.0
    y[-1] = 1.0
    assert metrics.settling_time(t, y, 0.0, 1.0, 0.1) == math.inf
    with pytest.raises(ValueError, match='band'):
        metrics.settling_time(t, y, 0.0, 1.0, 0.0)


def test_total_variation_rate():
    t = np.arange(0.0, 2.0 + 1e-9, 1e-4)
    smooth = 0.7 * np.sin(2 * math.pi * 1.5 * t)
    assert metrics.total_variation_rate(smooth, t) == pytest.approx(4 * 0.7 * 1.5, rel=1e-3)
    chatter = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)
    assert metrics.total_variation_rate(chatter, t) == pytest.approx(2.0 * (t.size - 1) / 2.0)


def test_achieved_rate_and_missed_ticks():
    stamps = np.arange(0.0, 1.0, 0.01)  # 100 Hz
    assert metrics.achieved_rate(stamps) == pytest.approx(100.0)
    assert metrics.missed_ticks(stamps, 0.01) == 0
    gaps = np.delete(stamps, [10, 11, 50])  # three ticks lost
    assert metrics.missed_ticks(gaps, 0.01) == 3
    jitter = stamps + np.random.default_rng(0).uniform(-0.002, 0.002, stamps.size)
    assert metrics.missed_ticks(jitter, 0.01) == 0


def test_percentiles():
    values = np.arange(101.0)
    assert metrics.percentiles(values, (50, 90, 99)) == {50.0: 50.0, 90.0: 90.0, 99.0: 99.0}
    assert set(metrics.percentiles(values)) == {50.0, 90.0, 99.0, 99.9}
    with pytest.raises(ValueError, match='in \\[0, 100\\]'):
        metrics.percentiles(values, (120,))
