"""Simulated forearm IMU: kinematic consistency with a known motion, units, rates, tremor, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from sim.signals.imu import IMU_RATES_HZ, ForearmTrack, ForearmTrajectory, ImuSynth, still

NS = 1_000_000_000


def collect(synth: ImuSynth, seconds: float, motion, tremor: float = 0.0, **kwargs) -> dict:
    parts: dict[str, list] = {"acc": [], "gyro": [], "mag": []}
    for k in range(1, int(seconds * 10) + 1):
        for kind, (t, v) in synth.step(k * NS // 10, motion, tremor, **kwargs).items():
            parts[kind].append((t, v))
    return {k: (np.concatenate([p[0] for p in v]), np.concatenate([p[1] for p in v])) for k, v in parts.items()}


def quiet() -> ImuSynth:
    return ImuSynth(np.random.default_rng(0), acc_noise_mg=1.0, gyro_noise_dps=0.02, mag_noise_gauss=0.001, bias=False)


def turn_about_x(seconds: float, degrees: float) -> ForearmTrajectory:
    """A smooth (cosine-profile) turn of the forearm about its own x axis, from rest to rest."""
    t = np.linspace(0, seconds, 201)
    angle = np.deg2rad(degrees) * (1 - np.cos(np.pi * t / seconds)) / 2
    return ForearmTrajectory((t * NS).astype(np.int64), Rotation.from_rotvec(np.outer(angle, [1, 0, 0])))


def test_gyro_integrates_to_the_orientation_change():
    data = collect(quiet(), 3.0, turn_about_x(3.0, 90.0))
    t, gyro = data["gyro"]
    turned = np.trapezoid(gyro, t / NS, axis=0)
    assert turned[0] == pytest.approx(90.0, abs=2.0)
    assert np.all(np.abs(turned[1:]) < 1.0)


def test_acc_follows_gravity_into_the_turned_sensor_frame():
    data = collect(quiet(), 3.0, turn_about_x(3.0, 90.0))
    acc = data["acc"][1]
    # At rest the accelerometer reads +1 g along the axis pointing up: z before, y after 90° about x.
    np.testing.assert_allclose(acc[0], [0, 0, 1000], atol=5)
    np.testing.assert_allclose(acc[-1], [0, 1000, 0], atol=5)
    assert np.all(np.abs(np.linalg.norm(acc, axis=1) - 1000) < 10)


def test_acc_magnitude_is_1000_mg_and_mag_is_the_earth_field_at_rest():
    pose = still(Rotation.from_euler("zyx", [30, 10, -50], degrees=True))
    data = collect(ImuSynth(np.random.default_rng(1)), 2.0, pose)
    assert np.mean(np.linalg.norm(data["acc"][1], axis=1)) == pytest.approx(1000, abs=20)
    assert np.mean(np.linalg.norm(data["mag"][1], axis=1)) == pytest.approx(0.496, abs=0.04)
    assert np.all(np.abs(data["gyro"][1]) < 2.0)


def test_linear_acceleration_appears_in_the_accelerometer():
    t = np.linspace(0, 4, 401)
    pos = np.column_stack((0.5 * 2.0 * t**2, np.zeros_like(t), np.zeros_like(t)))  # 2 m/s² along x
    traj = ForearmTrajectory((t * NS).astype(np.int64), Rotation.identity(len(t)), pos)
    acc = collect(quiet(), 3.0, traj)["acc"][1]
    assert np.median(acc[:, 0]) == pytest.approx(2.0 / 9.80665 * 1000, abs=5)


def test_sensors_stream_at_their_rates_on_seamless_grids():
    data = collect(ImuSynth(np.random.default_rng(2)), 5.0, still())
    for kind, (t, v) in data.items():
        rate = IMU_RATES_HZ[kind]
        np.testing.assert_array_equal(t, np.rint(np.arange(len(t)) * NS / rate).astype(np.int64))
        assert len(t) == int(5 * rate) + 1 and v.shape == (len(t), 3)


def test_tremor_is_an_8_to_12_hz_oscillation_scaled_by_the_factor():
    def gyro_rms(tremor: float) -> tuple[float, float]:
        t, g = collect(quiet(), 4.0, still(), tremor=tremor)["gyro"]
        spec = np.abs(np.fft.rfft(g - g.mean(axis=0), axis=0)) ** 2
        f = np.fft.rfftfreq(len(t), 1 / IMU_RATES_HZ["gyro"])
        band = spec[(f >= 8) & (f <= 12)].sum() / spec[f > 0.5].sum()
        return float(np.sqrt(np.mean((g - g.mean(axis=0)) ** 2))), float(band)

    base, band = gyro_rms(1.0)
    strong, _ = gyro_rms(3.0)
    assert base == pytest.approx(1.0, rel=0.4) and band > 0.8
    assert strong == pytest.approx(3 * base, rel=0.1)


def test_dropout_emits_nothing():
    chunk = ImuSynth(np.random.default_rng(3)).step(NS, still(), fault="dropout")
    assert all(len(t) == 0 for _, (t, _) in chunk.items())


def test_same_seed_gives_identical_samples():
    a = collect(ImuSynth(np.random.default_rng(4)), 2.0, turn_about_x(2.0, 45.0), tremor=1.0)
    b = collect(ImuSynth(np.random.default_rng(4)), 2.0, turn_about_x(2.0, 45.0), tremor=1.0)
    for kind in a:
        np.testing.assert_array_equal(a[kind][0], b[kind][0])
        np.testing.assert_array_equal(a[kind][1], b[kind][1])


def _spinning_pose(k: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.01 * k, 0.4 * np.sin(k / 7.0), 0.02 * k]).as_matrix()
    T[:3, 3] = [0.1 * np.sin(k / 9.0), 0.002 * k, 0.05 * np.cos(k / 5.0)]
    return T


def test_a_long_running_track_answers_recent_times_as_one_that_saw_only_the_recent_poses():
    # 1,000 poses wrap the track's buffers (twice maxlen) many times; what it says about its last poses depends
    # only on them, so a track fed just the last 12 must give the very same numbers
    period = 20_000_000
    long, short = ForearmTrack(period, maxlen=16), ForearmTrack(period, maxlen=16)
    for k in range(1_000):
        long.add(k * period, _spinning_pose(k))
        if k >= 988:
            short.add(k * period, _spinning_pose(k))
    tq = np.linspace(996 * period, 999 * period, 13).astype(np.int64)
    for a, b in zip(dataclasses.astuple(long(tq)), dataclasses.astuple(short(tq)), strict=True):
        np.testing.assert_array_equal(a, b)
    # and poses inside a period are not kept
    long.add(999 * period + period // 2, np.eye(4))
    np.testing.assert_array_equal(long(tq).rotation, short(tq).rotation)


def test_too_few_poses_are_refused():
    with pytest.raises(ValueError, match="≥ 4 increasing pose times"):
        ForearmTrajectory(np.arange(3), Rotation.identity(3))


def test_a_streamed_pose_track_slerps_like_scipy_and_differentiates_its_poses():
    t = np.arange(40) * 20_000_000
    angle = np.deg2rad(60.0) * np.sin(np.arange(40) / 10.0)
    rots = Rotation.from_rotvec(np.outer(angle, [0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]))
    pos = np.column_stack((0.5 * 3.0 * (t / NS) ** 2, np.zeros(40), np.zeros(40)))  # 3 m/s² along x
    track = ForearmTrack()
    for k in range(40):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = rots[k].as_matrix(), pos[k]
        track.add(int(t[k]), T)
    tq = np.linspace(t[30], t[38], 17).astype(np.int64)
    state = track(tq)
    np.testing.assert_allclose(state.rotation, Slerp(t, rots)(tq).as_matrix(), atol=1e-9)
    rate = np.gradient(angle, t / NS)
    expected = np.interp(tq, t, rate)
    gyro_about_axis = state.angular_velocity @ (np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]))
    np.testing.assert_allclose(gyro_about_axis, expected, atol=0.02)
    np.testing.assert_allclose(state.linear_acceleration[:, 0], 3.0, atol=1e-6)
