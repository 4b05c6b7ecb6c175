"""Turns decoded device data into wire messages and publishes them (always on the service thread)."""

from __future__ import annotations

import numpy as np

from common import keys
from common.messages import FaceFrame, HeartRate, ImuBatch, PpgBatch, RadarVitals, SensorStatus
from common.runtime import ServiceContext
from services.sensor_hub.polar.heart_rate import HeartRateMeasurement
from services.sensor_hub.radar.ld6002 import RadarReading

_IMU_SENSORS = {"acc", "gyro", "mag"}


class SampleSink:
    """One publisher per key; counts what it published per device for the health message."""

    def __init__(self, ctx: ServiceContext):
        self.ctx = ctx
        self.site = ctx.site
        self.published: dict[str, int] = {}
        self._seq: dict[str, int] = {}

    def _next_seq(self, key: str) -> int:
        n = self._seq[key] = self._seq.get(key, -1) + 1
        return n

    def _count(self, device_id: str) -> None:
        self.published[device_id] = self.published.get(device_id, 0) + 1

    def polar_samples(
        self, device_id: str, kind: str, side: str, host_ns: np.ndarray, samples: np.ndarray, unit: str, rate_hz: float
    ) -> None:
        if len(host_ns) == 0:
            return
        t = [int(v) for v in host_ns]
        if kind == "ppg":
            key = keys.ppg(self.site, side)
            msg = PpgBatch(
                t_ns=t[-1],
                side=side,  # type: ignore[arg-type]
                device_id=device_id,
                rate_hz=rate_hz,
                sample_t_ns=t,
                samples=np.asarray(samples, dtype=np.int64).tolist(),
                seq=self._next_seq(key),
            )
        elif kind in _IMU_SENSORS:
            key = keys.imu(self.site, side, kind)
            msg = ImuBatch(
                t_ns=t[-1],
                side=side,  # type: ignore[arg-type]
                device_id=device_id,
                sensor=kind,  # type: ignore[arg-type]
                unit=unit,
                rate_hz=rate_hz,
                sample_t_ns=t,
                samples=np.asarray(samples, dtype=np.float64).tolist(),
                seq=self._next_seq(key),
            )
        else:
            raise ValueError(f"unknown Polar stream {kind!r}")
        self.ctx.publish(key, msg)
        self._count(device_id)

    def heart_rate(self, device_id: str, side: str, host_ns: int, m: HeartRateMeasurement) -> None:
        msg = HeartRate(
            t_ns=host_ns,
            side=side,  # type: ignore[arg-type]
            device_id=device_id,
            hr_bpm=float(m.bpm),
            rr_ms=[float(v) for v in m.rr_intervals_ms],
            contact=m.contact_detected if m.contact_supported else None,
        )
        self.ctx.publish(keys.heart_rate(self.site, side), msg)
        self._count(device_id)

    def radar(self, device_id: str, t_ns: int, reading: RadarReading) -> None:
        fields: dict[str, object] = {}
        value = reading.value
        if reading.kind == "breath_rate":
            fields["breath_bpm"] = float(value) if value else None  # 0 means "no reading"
        elif reading.kind == "heart_rate":
            fields["heart_bpm"] = float(value) if value else None
        elif reading.kind == "distance":
            fields["distance_m"] = None if value is None else float(value) / 100.0
        elif reading.kind == "presence":
            fields["presence"] = bool(value)
        elif reading.kind == "phases":
            fields["phases"] = [float(v) for v in value]  # type: ignore[union-attr]
        self.ctx.publish(keys.radar(self.site), RadarVitals(t_ns=t_ns, device_id=device_id, **fields))
        self._count(device_id)

    def face_frame(self, device_id: str, frame: FaceFrame) -> None:
        self.ctx.publish(keys.face_frame(self.site), frame)
        self._count(device_id)

    def status(self, status: SensorStatus) -> None:
        self.ctx.publish(keys.sensor_status(self.site, status.device_id), status)
