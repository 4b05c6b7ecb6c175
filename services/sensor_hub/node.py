"""The sensor hub: two Polar Verity Sense (left/right forearm), the LD6002 radar and the face camera.

Each device runs independently (its own thread for real hardware), so one failing device never stalls the
others; every device's availability goes out as SensorStatus on change and every status period.
"""

from __future__ import annotations

import msgspec

from common.config import ServiceConfig
from common.runtime import Service, ServiceContext
from services.sensor_hub.devices import (
    HubDevice,
    PolarBleDevice,
    PolarEntry,
    RadarEntry,
    RadarSerialDevice,
    SimPolarDevice,
    SimRadarDevice,
)
from services.sensor_hub.face_camera import FaceCameraEntry, OpenCvFaceCamera, SimFaceCamera
from services.sensor_hub.polar.config import PolarDeviceConfig
from services.sensor_hub.sink import SampleSink


def _sim_polar(side: str) -> PolarEntry:
    return PolarEntry(transport="sim", device=PolarDeviceConfig(side=side, name=f"sim-polar-{side}"))  # type: ignore[arg-type]


class SensorHubConfig(ServiceConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    polar: list[PolarEntry] = msgspec.field(default_factory=lambda: [_sim_polar("left"), _sim_polar("right")])
    radar: RadarEntry | None = msgspec.field(default_factory=RadarEntry)
    face_camera: FaceCameraEntry | None = msgspec.field(default_factory=FaceCameraEntry)
    stale_after_s: float = 1.0  # a device with no data for this long is published as unavailable
    status_period_s: float = 1.0


def make_devices(cfg: SensorHubConfig) -> list[HubDevice]:
    sides = [p.device.side for p in cfg.polar]
    if len(set(sides)) != len(sides):
        raise ValueError(f"sensor_hub.polar: one Polar per side, got sides {sides}")
    devices: list[HubDevice] = []
    for entry in cfg.polar:
        cls = PolarBleDevice if entry.transport == "ble" else SimPolarDevice
        devices.append(cls(entry.device, cfg.stale_after_s))
    if cfg.radar is not None:
        if cfg.radar.transport == "serial":
            devices.append(RadarSerialDevice(cfg.radar.device_id, cfg.radar.serial, cfg.stale_after_s))
        else:
            devices.append(SimRadarDevice(cfg.radar.device_id, cfg.stale_after_s))
    if cfg.face_camera is not None:
        cls = OpenCvFaceCamera if cfg.face_camera.transport == "opencv" else SimFaceCamera
        devices.append(cls(cfg.face_camera, cfg.stale_after_s))
    return devices


class SensorHub(Service):
    """Publishes raw samples (PPG, IMU, HR, radar vitals, face frames) and each device's availability."""

    name = "sensor_hub"
    Config = SensorHubConfig

    def start(self, ctx: ServiceContext) -> None:
        cfg: SensorHubConfig = self.config  # type: ignore[assignment]
        self.ctx = ctx
        self.sink = SampleSink(ctx)
        self.devices = make_devices(cfg)
        self._last_available: dict[str, bool] = {}
        for device in self.devices:
            device.start(ctx, self.sink)
        ctx.every(cfg.status_period_s, self.publish_status)
        ctx.every(min(0.2, cfg.status_period_s), self.check_changes)

    def check_changes(self, now_ns: int) -> None:
        """Publishes a SensorStatus as soon as a device's availability flips (between periodic reports)."""
        for device in self.devices:
            status = device.status(now_ns)
            if self._last_available.get(device.device_id) != status.available:
                self._last_available[device.device_id] = status.available
                self.sink.status(status)
                self.ctx.log.info(
                    "%s %s%s", device.device_id, "available" if status.available else "unavailable",
                    f": {status.reason}" if status.reason else "",
                )  # fmt: skip

    def publish_status(self, now_ns: int) -> None:
        for device in self.devices:
            status = device.status(now_ns)
            self._last_available[device.device_id] = status.available
            self.sink.status(status)

    def stop(self) -> None:
        for device in self.devices:
            device.stop()

    def health_extra(self) -> dict[str, float]:
        extra: dict[str, float] = {}
        for d in self.devices:
            extra[f"{d.device_id}.messages"] = float(d.messages)
            extra[f"{d.device_id}.errors"] = float(d.errors)
            extra[f"{d.device_id}.reconnects"] = float(d.reconnects)
            extra[f"{d.device_id}.rate_hz"] = round(d.rate_hz, 2)
        return extra
