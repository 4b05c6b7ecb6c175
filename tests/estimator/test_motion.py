"""MotionExtractor: IMU statistics, jerk, tremor band power, activity, coverage and masks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.estimator.motion import MOTION_FEATURE_NAMES, MotionExtractor
from sim.signals.imu import ForearmTrajectory, ImuSynth, still

NS = 1_000_000_000
FS = 52.0


def grid(seconds: float, fs: float = FS) -> np.ndarray:
    return np.rint(np.arange(1, int(seconds * fs) + 1) * NS / fs).astype(np.int64)


def resting_acc(t: np.ndarray, seed: int = 0) -> np.ndarray:
    acc = np.tile([0.0, 0.0, 1000.0], (len(t), 1))
    return acc + np.random.default_rng(seed).normal(0.0, 3.0, acc.shape)


def simulated(seconds: float, motion, tremor: float = 1.0, seed: int = 1) -> MotionExtractor:
    synth, ex = ImuSynth(np.random.default_rng(seed)), MotionExtractor()
    for k in range(1, int(seconds * 10) + 1):
        for kind, (t, v) in synth.step(k * NS // 10, motion, tremor).items():
            ex.push(kind, t, v)
    return ex


def test_feature_list_is_fixed_unique_and_within_16_to_24():
    assert 16 <= len(MOTION_FEATURE_NAMES) <= 24
    assert len(set(MOTION_FEATURE_NAMES)) == len(MOTION_FEATURE_NAMES)
    f = MotionExtractor().features(0)
    assert f.names == MOTION_FEATURE_NAMES
    assert f.values.dtype == np.float32 and f.mask.dtype == bool


def test_injected_8hz_tremor_raises_absolute_and_relative_band_power():
    t = grid(2.0)
    calm, shaky = MotionExtractor(), MotionExtractor()
    calm.push("acc", t, resting_acc(t))
    tremor = resting_acc(t)
    tremor[:, 1] += 20.0 * np.sin(2 * np.pi * 8.0 * t / NS)
    shaky.push("acc", t, tremor)
    c, s = calm.features(int(t[-1])).as_dict(), shaky.features(int(t[-1])).as_dict()
    # A 20 mG sinusoid carries 200 mG² of power.
    assert s["tremor_power_mg2"] == pytest.approx(200.0, rel=0.25)
    assert c["tremor_power_mg2"] < 20.0
    assert s["tremor_rel"] > 0.8 > 0.5 > c["tremor_rel"]


@pytest.mark.parametrize("fs", [26.0, 104.0, 208.0])
def test_a_sensor_started_at_another_verity_rate_fills_the_whole_window(fs):
    t = grid(3.0, fs)
    tremor = resting_acc(t)
    tremor[:, 1] += 20.0 * np.sin(2 * np.pi * 8.0 * t / NS)
    ex = MotionExtractor()
    ex.push("acc", t, tremor, rate_hz=fs)
    f = ex.features(int(t[-1])).as_dict()
    assert f["acc_coverage"] == pytest.approx(1.0, abs=1.5 / (2 * fs))
    assert f["tremor_power_mg2"] == pytest.approx(200.0, rel=0.25)  # the spectrum of a full, gap-free window
    assert ex.counts.rate_changes["acc"] == 1 and ex.counts.samples["acc"] == len(t)


def test_an_empty_batch_is_nothing_to_add():
    ex = MotionExtractor()
    assert ex.push("gyro", np.array([], np.int64), np.zeros((0, 3))) == 0
    assert ex.push("gyro", np.array([], np.int64), np.array([])) == 0


def test_tremor_factor_of_the_simulated_forearm_raises_tremor_power():
    rest = simulated(3.0, still(), tremor=0.0).features(3 * NS).as_dict()
    normal = simulated(3.0, still(), tremor=1.0).features(3 * NS).as_dict()
    fatigued = simulated(3.0, still(), tremor=3.0).features(3 * NS).as_dict()
    assert rest["tremor_power_mg2"] < normal["tremor_power_mg2"] < fatigued["tremor_power_mg2"]
    assert fatigued["tremor_power_mg2"] > 5 * normal["tremor_power_mg2"]


def swinging_forearm(seconds: float) -> ForearmTrajectory:
    t = np.linspace(0, seconds, int(seconds * 200) + 1)
    angle = np.deg2rad(40.0) * np.sin(2 * np.pi * 0.7 * t)
    pos = np.column_stack((0.15 * np.sin(2 * np.pi * 0.7 * t), np.zeros_like(t), 0.05 * np.cos(2 * np.pi * 1.4 * t)))
    return ForearmTrajectory((t * NS).astype(np.int64), Rotation.from_rotvec(np.outer(angle, [1, 0, 0])), pos)


def test_activity_rises_with_arm_motion():
    resting = simulated(4.0, still()).features(4 * NS).as_dict()
    moving = simulated(4.0, swinging_forearm(5.0)).features(4 * NS).as_dict()
    assert resting["activity"] < 0.05
    assert moving["activity"] > 0.5
    assert moving["gyro_mag_mean_dps"] > 10 * resting["gyro_mag_mean_dps"]
    assert moving["jerk_rms_mg_per_s"] > resting["jerk_rms_mg_per_s"]


def test_acc_magnitude_is_one_g_and_mag_field_half_a_gauss_at_rest():
    f = simulated(3.0, still(Rotation.from_euler("xyz", [20, -35, 70], degrees=True))).features(3 * NS).as_dict()
    assert f["acc_mag_mean_mg"] == pytest.approx(1000.0, abs=20.0)
    assert f["mag_mag_mean_gauss"] == pytest.approx(0.49, abs=0.05)
    assert f["acc_coverage"] == f["gyro_coverage"] == f["mag_coverage"] == pytest.approx(1.0, abs=0.02)


def test_jerk_of_an_acceleration_ramp_is_its_slope():
    t = grid(2.0)
    acc = np.column_stack((100.0 * t / NS, np.zeros(len(t)), np.full(len(t), 1000.0)))
    ex = MotionExtractor()
    ex.push("acc", t, acc)
    assert ex.features(int(t[-1])).as_dict()["jerk_rms_mg_per_s"] == pytest.approx(100.0, rel=1e-3)


def test_a_missing_sensor_is_masked_and_shows_zero_coverage():
    t = grid(2.0)
    ex = MotionExtractor()
    ex.push("acc", t, resting_acc(t))
    f = ex.features(int(t[-1])).as_dict()
    assert f["gyro_coverage"] == 0.0 and f["mag_coverage"] == 0.0
    absent = [n for n in MOTION_FEATURE_NAMES if n.startswith(("gyro_", "mag_")) and not n.endswith("coverage")]
    assert len(absent) == 10 and all(f[n] is None for n in absent)
    assert f["activity"] is not None and f["acc_mag_mean_mg"] is not None


def test_a_gap_masks_the_spectrum_but_keeps_the_statistics():
    t = grid(2.0)
    keep = (t < 0.6 * NS) | (t > 1.2 * NS)
    ex = MotionExtractor()
    ex.push("acc", t[keep], resting_acc(t[keep]))
    f = ex.features(int(t[-1])).as_dict()
    assert f["tremor_power_mg2"] is None and f["tremor_rel"] is None
    assert f["acc_mag_std_mg"] is not None
    assert f["acc_coverage"] == pytest.approx(keep.mean(), abs=0.02)


def test_window_slides_and_old_samples_leave_it():
    t = grid(2.0)
    ex = MotionExtractor()
    ex.push("gyro", t, np.full((len(t), 3), 30.0))
    assert ex.features(int(t[-1])).as_dict()["activity"] == pytest.approx(1.0)
    assert ex.features(int(t[-1]) + 3 * NS).as_dict()["activity"] is None


def test_late_samples_are_dropped_and_unordered_batches_refused():
    t = grid(1.0)
    ex = MotionExtractor()
    assert ex.push("gyro", t, np.zeros((len(t), 3))) == len(t)
    assert ex.push("gyro", t[-5:], np.zeros((5, 3))) == 0
    assert ex.counts.late_dropped["gyro"] == 5
    later = t[-1] + np.array([3, 1, 2]) * NS // 52
    assert ex.push("gyro", later, np.zeros((3, 3))) == 0
    assert ex.counts.batches_refused["gyro"] == 1


def test_non_finite_rows_are_dropped_and_counted():
    t = grid(1.0)
    v = np.zeros((len(t), 3))
    v[4, 2] = np.inf
    ex = MotionExtractor()
    assert ex.push("mag", t, v) == len(t) - 1
    assert ex.counts.nonfinite_dropped["mag"] == 1


def test_bad_stream_name_or_shape_is_refused_with_a_clear_error():
    ex = MotionExtractor()
    with pytest.raises(ValueError, match="unknown IMU stream 'ppg'"):
        ex.push("ppg", np.arange(3), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"need \(n, 3\)"):
        ex.push("acc", np.arange(3), np.zeros((3, 4)))


def test_masked_values_are_zero_and_unmasked_finite_under_sparse_input():
    ex = MotionExtractor()
    t = grid(2.0)[::3]
    ex.push("acc", t, resting_acc(t))
    f = ex.features(int(t[-1]))
    assert np.all(np.isfinite(f.values)) and np.all(f.values[~f.mask] == 0.0)
    assert f.as_dict()["acc_mag_mean_mg"] is not None
    assert f.as_dict()["tremor_power_mg2"] is None
