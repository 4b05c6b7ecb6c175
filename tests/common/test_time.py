import numpy as np
import pytest

from common.time import NS_PER_MS, NS_PER_S, OffsetEstimator, VirtualClock


def test_offset_estimate_sits_at_the_minimum_delay_despite_jitter():
    rng = np.random.default_rng(1)
    true_offset = 123 * NS_PER_S
    est = OffsetEstimator(window=128)
    for i in range(500):
        device = i * 20 * NS_PER_MS
        delay = int(rng.exponential(5 * NS_PER_MS)) + 1 * NS_PER_MS
        est.update(device, device + true_offset + delay)
    assert abs(est.offset_ns - (true_offset + 1 * NS_PER_MS)) < 1 * NS_PER_MS
    assert est.to_host(0) == est.offset_ns


def test_a_device_clock_jump_is_detected_and_followed():
    est = OffsetEstimator(window=64, jump_threshold_ns=500 * NS_PER_MS, jump_confirm=3)
    for i in range(50):
        est.update(i * NS_PER_S, i * NS_PER_S + 10 * NS_PER_S)
    assert est.offset_ns == 10 * NS_PER_S
    # device clock reset to its fixed start date: device time jumps back by a day
    for i in range(50, 60):
        est.update(i * NS_PER_S - 86_400 * NS_PER_S, i * NS_PER_S + 10 * NS_PER_S)
    assert est.jumps == 1
    assert est.offset_ns == (86_400 + 10) * NS_PER_S


def test_a_single_outlier_is_not_a_jump():
    est = OffsetEstimator(jump_confirm=3)
    for i in range(10):
        est.update(i, i + 1000)
    est.update(10, 10 + 5 * NS_PER_S)
    est.update(11, 11 + 1000)
    assert est.jumps == 0 and est.offset_ns == 1000


def test_estimator_refuses_use_before_any_observation_and_bad_settings():
    with pytest.raises(RuntimeError, match="no observation yet"):
        OffsetEstimator().to_host(1)
    with pytest.raises(ValueError, match="window"):
        OffsetEstimator(window=0)


def test_virtual_clock_never_goes_back():
    clock = VirtualClock(start_ns=100)
    clock.advance_to(200)
    with pytest.raises(ValueError, match="cannot go back"):
        clock.advance_to(150)
