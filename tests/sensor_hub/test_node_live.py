"""The sensor hub's real-device paths on a live loop: the BLE client against the fake Verity, OpenCV capture
from a video file. Each runs the service's LiveContext on its own thread over a local Zenoh session."""

from __future__ import annotations

import itertools
import threading
import time

import cv2
import numpy as np

from common import keys
from common.bus import open_zenoh
from common.config import BusConfig, load_config
from common.messages import FaceFrame, PpgBatch, SensorStatus
from common.runtime import LiveContext
from services.sensor_hub.devices import PolarBleDevice
from services.sensor_hub.node import SensorHub, SensorHubConfig
from services.sensor_hub.polar.config import PolarDeviceConfig
from tests.sensor_hub.polar.fake_peripheral import FakeVerity

SITE = "live"


def _wait(pred, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


def _run_hub(cfg, devices=None):
    bus = open_zenoh(BusConfig(site=SITE, connect=[], listen=["tcp/127.0.0.1:0"]))
    ctx = LiveContext(bus, "sensor_hub")
    hub = SensorHub(cfg)
    got: dict[str, list] = {}
    for key, schema in [(keys.ppg(SITE, "*"), PpgBatch), (keys.face_frame(SITE), FaceFrame),
                        (keys.sensor_status(SITE, "*"), SensorStatus)]:  # fmt: skip
        bus.subscribe(key, schema, lambda k, m, n=schema.__name__: got.setdefault(n, []).append(m))
    hub.start(ctx)
    if devices is not None:  # swap in devices built by the test (after start wired the sink)
        for d in devices:
            d.start(ctx, hub.sink)
        hub.devices.extend(devices)
    thread = threading.Thread(target=ctx.run, daemon=True)
    thread.start()

    def close():
        ctx.stop()
        thread.join(5)
        hub.stop()
        bus.close()

    return got, close


def test_ble_polar_path_streams_through_the_hub_from_the_fake_verity():
    cfg = load_config(None, SensorHubConfig, ["polar=[]", "radar.transport='sim'", "face_camera.transport='sim'"])
    fake = FakeVerity(auto_frames=4)
    device = PolarBleDevice(PolarDeviceConfig(side="left", name="fake"), 5.0, transport=fake, clock=fake.host_clock)
    got, close = _run_hub(cfg, [device])
    try:
        assert _wait(lambda: len(got.get("PpgBatch", [])) >= 4), got.keys()
        batch = got["PpgBatch"][0]
        assert batch.side == "left" and len(batch.samples[0]) == 4
        assert _wait(lambda: any(s.device_id == "fake" and s.available for s in got.get("SensorStatus", [])))
    finally:
        close()
    assert not device._thread.alive  # stopping the hub ends the device thread


def test_opencv_face_camera_reads_a_video_file_and_publishes_jpeg_frames(tmp_path):
    path = str(tmp_path / "face.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    for i in range(40):
        frame = np.full((120, 160, 3), 40 + i, np.uint8)
        writer.write(frame)
    writer.release()
    overrides = ["polar=[]", "radar.transport='sim'", "face_camera.transport='opencv'",
                 f"face_camera.source={path!r}", "face_camera.rate_hz=50.0"]  # fmt: skip
    got, close = _run_hub(load_config(None, SensorHubConfig, overrides))
    try:
        assert _wait(lambda: len(got.get("FaceFrame", [])) >= 10)
    finally:
        close()
    frames = got["FaceFrame"]
    assert frames[0].width == 160 and frames[0].height == 120 and frames[0].jpeg[:2] == b"\xff\xd8"
    assert all(b.t_ns > a.t_ns for a, b in itertools.pairwise(frames))
