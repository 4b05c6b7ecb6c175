"""The face camera: OpenCV capture (V4L2 device or a video file) on its own thread, or the simulator's camera.

Frames go out as JPEG FaceFrame messages at the configured rate, stamped with their capture time.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Literal

import cv2
import msgspec

from common import keys
from common.images import encode_face_frame
from common.messages import FaceFrame
from common.runtime import ServiceContext
from common.time import NS_PER_S, wall_ns
from services.sensor_hub.backoff import Backoff, BackoffPolicy
from services.sensor_hub.devices import HubDevice
from services.sensor_hub.sink import SampleSink
from services.sensor_hub.threads import DeviceThread

log = logging.getLogger("asa.sensor_hub")


class FaceCameraEntry(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    transport: Literal["opencv", "sim"] = "sim"
    device_id: str = "face"
    source: str = "0"  # a V4L2 index ("0" → /dev/video0), a device path, or a video file
    width: int = 640
    height: int = 480
    rate_hz: float = 10.0
    jpeg_quality: int = 85
    reconnect: BackoffPolicy = msgspec.field(default_factory=BackoffPolicy)

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 120:
            raise ValueError(f"face camera rate_hz must be in (0, 120], got {self.rate_hz}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"face camera jpeg_quality must be 1–100, got {self.jpeg_quality}")


class OpenCvFaceCamera(HubDevice):
    """Captures with cv2.VideoCapture; a failed open or read marks the camera unavailable and retries."""

    kind = "face_camera"

    def __init__(self, entry: FaceCameraEntry, stale_after_s: float):
        super().__init__(entry.device_id, None, stale_after_s)
        self.entry = entry
        self.linked = False
        self.reason = "opening"
        self._stop = threading.Event()
        self._thread: DeviceThread | None = None

    def _open(self) -> cv2.VideoCapture:
        src = self.entry.source
        cap = cv2.VideoCapture(int(src) if src.isdigit() else src)
        if not cap.isOpened():
            raise OSError(f"face camera {src!r} did not open")
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.entry.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.entry.height)
        return cap

    def start(self, ctx: ServiceContext, sink: SampleSink) -> None:
        period = 1.0 / self.entry.rate_hz
        backoff = Backoff(self.entry.reconnect)
        seq = [0]

        def set_link(ok: bool, reason: str) -> None:
            ctx.call_soon(lambda: self._set_link(ok, reason))

        def run() -> None:
            cap = None
            next_t = time.monotonic()
            while not self._stop.is_set():
                if cap is None:
                    try:
                        cap = self._open()
                        backoff.reset()
                        set_link(True, "")
                    except OSError as exc:
                        set_link(False, str(exc))
                        self._stop.wait(backoff.next_delay())
                        continue
                ok, bgr = cap.read()
                t_ns = wall_ns()
                if not ok:
                    cap.release()
                    cap = None
                    set_link(False, f"face camera {self.entry.source!r}: read failed")
                    continue
                rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                frame = encode_face_frame(t_ns, self.device_id, rgb, seq[0], self.entry.jpeg_quality)
                seq[0] += 1
                ctx.call_soon(lambda f=frame: self._deliver(sink, f))
                next_t += period
                self._stop.wait(max(0.0, next_t - time.monotonic()))
                next_t = max(next_t, time.monotonic() - period)
            if cap is not None:
                cap.release()

        self._thread = DeviceThread("face-camera", run, self._stop.set)
        self._thread.start()

    def _set_link(self, ok: bool, reason: str) -> None:
        if ok and not self.linked and self.messages:
            self.reconnects += 1
        self.linked, self.reason = ok, reason

    def _deliver(self, sink: SampleSink, frame: FaceFrame) -> None:
        self.saw_data(frame.t_ns)
        sink.face_frame(self.device_id, frame)

    def stop(self) -> None:
        if self._thread is not None:
            self._thread.stop(timeout_s=1.5)


class SimFaceCamera(HubDevice):
    """The simulator's face camera link, republished at the configured rate."""

    kind = "face_camera"

    def __init__(self, entry: FaceCameraEntry, stale_after_s: float):
        super().__init__(entry.device_id, None, stale_after_s)
        self.min_interval_ns = int(NS_PER_S / entry.rate_hz * 0.9)
        self._last_ns = 0

    def start(self, ctx: ServiceContext, sink: SampleSink) -> None:
        def on_frame(_key: str, frame: FaceFrame) -> None:
            if frame.t_ns - self._last_ns < self.min_interval_ns:
                return
            self._last_ns = frame.t_ns
            self.saw_data(ctx.now_ns())
            sink.face_frame(self.device_id, msgspec.structs.replace(frame, camera_id=self.device_id))

        ctx.subscribe(keys.sim_face_camera(ctx.site), FaceFrame, on_frame, capacity=2)
