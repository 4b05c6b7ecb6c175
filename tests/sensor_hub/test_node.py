"""The sensor hub service: simulated device links through the production decoders, availability, isolation."""

from __future__ import annotations

import numpy as np
import pytest

from common import keys
from common.bus import InProcNetwork
from common.config import load_config
from common.images import encode_face_frame
from common.messages import (
    BleNotification,
    FaceFrame,
    HeartRate,
    ImuBatch,
    PpgBatch,
    RadarVitals,
    SensorStatus,
    SerialBytes,
)
from common.runtime import start_batch
from common.time import NS_PER_S, POLAR_EPOCH_OFFSET_NS
from services.sensor_hub.node import SensorHub, SensorHubConfig
from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.encode import encode_delta_frame, encode_heart_rate_measurement

SITE = "sim"
M = pmd.MeasurementType
RADAR_BREATH = bytes.fromhex("01 00 00 00 04 0A 14 E4 66 66 A2 41 1C")
RADAR_DISTANCE = bytes.fromhex("01 00 00 00 08 0A 16 EA 01 00 00 00 00 00 36 42 8A")


class Hub:
    def __init__(self, overrides=()):
        self.net = InProcNetwork(SITE)
        cfg = load_config(None, SensorHubConfig, ["runtime.health_period_s=100.0", *overrides])
        self.svc = start_batch(SensorHub, cfg, self.net)
        self.probe = self.net.session()
        self.got: dict[str, list] = {}
        for key, schema in [
            (keys.ppg(SITE, "*"), PpgBatch),
            (keys.imu(SITE, "*", "*"), ImuBatch),
            (keys.heart_rate(SITE, "*"), HeartRate),
            (keys.radar(SITE), RadarVitals),
            (keys.face_frame(SITE), FaceFrame),
            (keys.sensor_status(SITE, "*"), SensorStatus),
        ]:
            self.probe.subscribe(
                key, schema, lambda k, m, name=schema.__name__: self.got.setdefault(name, []).append(m)
            )

    def notify(self, side: str, char: str, data: bytes) -> None:
        device = f"sim-polar-{side}"
        msg = BleNotification(t_ns=self.net.clock.now_ns(), device_id=device, characteristic=char, data=data)
        self.probe.publish(keys.sim_ble(SITE, device, "notify"), msg)

    def run(self, s: float) -> None:
        self.net.run_for(s)

    def statuses(self, device: str) -> list[SensorStatus]:
        return [m for m in self.got.get("SensorStatus", []) if m.device_id == device]


def _ppg_frames(n_frames: int, per_frame: int = 12, rate: int = 55):
    rng = np.random.default_rng(3)
    device_t = 790 * 10**15
    frames, raws = [], []
    for _ in range(n_frames):
        device_t += per_frame * NS_PER_S // rate
        raw = 200_000 + np.cumsum(rng.integers(-300, 300, size=(per_frame, 4)), axis=0)
        frames.append(encode_delta_frame(M.PPG, device_t, raw, frame_type=0, reference_bits=24))
        raws.append(raw)
    return frames, raws


def test_simulated_pmd_frames_become_ppg_batches_with_host_timestamps():
    hub = Hub()
    frames, raws = _ppg_frames(5)
    for frame in frames:
        hub.notify("left", pmd.PMD_DATA_UUID, frame)
        hub.run(12 / 55)
    batches = hub.got["PpgBatch"]
    assert len(batches) == 5 and all(b.side == "left" and b.rate_hz == 55.0 for b in batches)
    for batch, raw in zip(batches, raws, strict=True):
        assert np.array_equal(np.array(batch.samples), raw)
    t = np.concatenate([b.sample_t_ns for b in batches])
    assert np.all(np.diff(t) > 0)  # SDK timestamps, mapped to host time, strictly increasing
    assert abs(t[-1] - hub.net.clock.now_ns()) < NS_PER_S
    assert t[0] > POLAR_EPOCH_OFFSET_NS  # UTC epoch, not the device's 2000 epoch


def test_acc_frames_and_heart_rate_notifications_are_published_in_sdk_units():
    hub = Hub()
    acc = np.array([[10, -20, 1000], [12, -18, 998], [11, -19, 1001]])
    hub.notify(
        "right", pmd.PMD_DATA_UUID, encode_delta_frame(M.ACC, 790 * 10**15, acc, frame_type=1, reference_bits=16)
    )
    hub.notify("right", pmd.HEART_RATE_MEASUREMENT_UUID, encode_heart_rate_measurement(72, rr_intervals_ms=[833.0]))
    hub.run(0.01)
    (imu,) = hub.got["ImuBatch"]
    assert imu.sensor == "acc" and imu.unit == "mG" and imu.side == "right"
    assert np.array_equal(np.array(imu.samples), acc)
    (hr,) = hub.got["HeartRate"]
    assert hr.hr_bpm == 72.0 and hr.rr_ms == pytest.approx([833.0], abs=1.0)


def test_a_corrupt_frame_is_counted_and_the_next_good_one_still_decodes():
    hub = Hub()
    frames, _ = _ppg_frames(2)
    hub.notify("left", pmd.PMD_DATA_UUID, frames[0][:9])
    hub.notify("left", pmd.PMD_DATA_UUID, frames[1])
    hub.run(0.01)
    assert len(hub.got["PpgBatch"]) == 1
    left = next(d for d in hub.svc.service.devices if d.device_id == "sim-polar-left")
    assert left.errors == 1


def test_radar_uart_bytes_split_and_with_garbage_become_vitals():
    hub = Hub()
    stream = b"\xff\x00garbage" + RADAR_BREATH + RADAR_DISTANCE
    for chunk in (stream[:7], stream[7:15], stream[15:]):
        hub.probe.publish(keys.sim_serial(SITE, "ld6002"), SerialBytes(t_ns=0, device_id="ld6002", data=chunk))
    hub.run(0.01)
    vitals = hub.got["RadarVitals"]
    assert vitals[0].breath_bpm == pytest.approx(20.3, abs=1e-4)
    assert vitals[1].distance_m == pytest.approx(0.455, abs=1e-6)


def test_a_silent_polar_is_reported_unavailable_while_the_other_side_stays_available():
    hub = Hub()
    frames, _ = _ppg_frames(40)
    for i, frame in enumerate(frames):
        hub.notify("right", pmd.PMD_DATA_UUID, frame)
        if i < 5:
            hub.notify("left", pmd.PMD_DATA_UUID, frame)
        hub.run(12 / 55)
    left, right = hub.statuses("sim-polar-left"), hub.statuses("sim-polar-right")
    assert left[-1].available is False and left[-1].reason.startswith("no data for")
    assert any(s.available for s in left)  # it was available before it went silent
    assert right[-1].available is True and right[-1].rate_hz > 0


def test_face_frames_from_the_simulator_are_republished_at_the_configured_rate():
    hub = Hub(["face_camera.rate_hz=5.0"])
    img = np.zeros((48, 64, 3), np.uint8)
    for _ in range(30):  # 30 Hz in for 1 s
        hub.probe.publish(keys.sim_face_camera(SITE), encode_face_frame(hub.net.clock.now_ns(), "sim", img))
        hub.run(1 / 30)
    frames = hub.got["FaceFrame"]
    assert 4 <= len(frames) <= 6 and all(f.camera_id == "face" for f in frames)


def test_one_polar_per_side_is_enforced():
    with pytest.raises(ValueError, match="one Polar per side"):
        load_and_make = SensorHubConfig(polar=[SensorHubConfig().polar[0]] * 2)
        from services.sensor_hub.node import make_devices

        make_devices(load_and_make)


def test_after_a_link_outage_the_streams_restart_and_their_samples_keep_the_sensor_rate():
    """A Verity that went silent past the stale limit was reconnected (the client restarts its streams): the
    first frame after it is spaced by the rate, not spread over the outage."""
    hub = Hub()
    frames, _ = _ppg_frames(10)
    for frame in frames[:4]:
        hub.notify("left", pmd.PMD_DATA_UUID, frame)
        hub.run(12 / 55)
    hub.run(3.0)  # the link is down for 3 s; the device's clock runs on
    rng = np.random.default_rng(4)
    device_t = 790 * 10**15 + 4 * 12 * NS_PER_S // 55 + 3 * NS_PER_S
    for _ in range(3):
        device_t += 12 * NS_PER_S // 55
        raw = 200_000 + np.cumsum(rng.integers(-300, 300, size=(12, 4)), axis=0)
        hub.notify("left", pmd.PMD_DATA_UUID, encode_delta_frame(M.PPG, device_t, raw, frame_type=0, reference_bits=24))
        hub.run(12 / 55)
    after = hub.got["PpgBatch"][4:]
    assert len(after) == 3
    for batch in after:
        assert np.allclose(np.diff(batch.sample_t_ns), NS_PER_S / 55, rtol=0.02)
    (left,) = [d for d in hub.svc.service.devices if d.device_id == "sim-polar-left"]
    assert left.reconnects == 1
