"""Raw samples, as the sensor hub (real or simulated drivers) publishes them."""

from __future__ import annotations

from typing import Literal

import msgspec

from common.messages.base import Message

Side = Literal["left", "right"]
ImuSensor = Literal["acc", "gyro", "mag"]
IntrinsicsModel = Literal["none", "brown_conrady", "inverse_brown_conrady"]


class PpgBatch(Message, frozen=True, kw_only=True):
    """Consecutive PPG samples from one Polar sensor. `t_ns` is the host time of the last sample."""

    side: Side
    device_id: str
    rate_hz: float
    sample_t_ns: list[int]
    samples: list[list[int]]  # (n, channels) raw counts; Verity: 3 green + ambient
    channel_names: list[str] = msgspec.field(default_factory=lambda: ["green0", "green1", "green2", "ambient"])
    seq: int = 0


class ImuBatch(Message, frozen=True, kw_only=True):
    """Consecutive ACC (mG), GYRO (deg/s) or MAG (Gauss) samples from one forearm sensor."""

    side: Side
    device_id: str
    sensor: ImuSensor
    unit: str
    rate_hz: float
    sample_t_ns: list[int]
    samples: list[list[float]]  # (n, 3); MAG frame type 1 adds a calibration-status channel
    seq: int = 0


class HeartRate(Message, frozen=True, kw_only=True):
    """The BLE Heart Rate service's measurement: HR and RR intervals."""

    side: Side
    device_id: str
    hr_bpm: float
    rr_ms: list[float] = msgspec.field(default_factory=list)
    contact: bool | None = None


class RadarVitals(Message, frozen=True, kw_only=True):
    """One HLK-LD6002 reading; a field is None when this frame did not carry it or it was invalid."""

    device_id: str
    breath_bpm: float | None = None
    heart_bpm: float | None = None
    distance_m: float | None = None
    presence: bool | None = None
    phases: list[float] | None = None  # total, breath, heart phase


class FaceFrame(Message, frozen=True, kw_only=True):
    """One face-camera image as JPEG. `t_ns` is the capture time."""

    camera_id: str
    width: int
    height: int
    jpeg: bytes
    seq: int = 0


class CameraIntrinsics(msgspec.Struct, frozen=True, kw_only=True):
    """Pinhole intrinsics with an optional distortion model (REFERENCE.md §RGB-D)."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    model: IntrinsicsModel = "none"
    coeffs: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0])


class RgbdFrame(Message, frozen=True, kw_only=True):
    """Colour + depth aligned to colour. Depth is Z16: metres = value × depth_scale, 0 = no data."""

    camera_id: str
    width: int
    height: int
    color_format: Literal["jpeg", "png", "rgb8"]
    color: bytes
    depth_format: Literal["png16", "raw16"]
    depth: bytes
    depth_scale: float
    intrinsics: CameraIntrinsics
    seq: int = 0


class SensorStatus(Message, frozen=True, kw_only=True):
    """Availability of one device: published on every change and periodically."""

    device_id: str
    kind: Literal["polar", "radar", "face_camera", "rgbd_camera", "arm"]
    side: str | None = None
    available: bool
    reason: str = ""
    rate_hz: float = 0.0
    reconnects: int = 0
