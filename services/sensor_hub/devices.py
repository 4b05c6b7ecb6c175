"""The hub's devices: each real device runs on its own thread; each sim device reads the simulator's link.

Real and simulated devices feed the same decoders (PMD frames, LD6002 bytes) and the same SampleSink, so the
messages on the bus are the same either way. Device threads never publish: they hand results to the service
thread with `ctx.call_soon`.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Literal

import msgspec

from common import keys
from common.messages import BleNotification, SensorStatus, SerialBytes
from common.runtime import ServiceContext
from common.time import NS_PER_S, OffsetEstimator, s_to_ns, wall_ns
from services.sensor_hub.polar.client import PolarClient
from services.sensor_hub.polar.config import PolarDeviceConfig
from services.sensor_hub.polar.heart_rate import HeartRateDecodeError, parse_heart_rate_measurement
from services.sensor_hub.polar.protocol import (
    HEART_RATE_MEASUREMENT_UUID,
    PMD_DATA_UUID,
    PmdDecodeError,
    StreamKind,
)
from services.sensor_hub.polar.streams import PmdStreamDecoder
from services.sensor_hub.polar.transport import BleTransport
from services.sensor_hub.radar.ld6002 import Ld6002Parser
from services.sensor_hub.radar.serial_reader import Ld6002Reader, RadarSerialConfig, StampedRadarReading
from services.sensor_hub.sink import SampleSink
from services.sensor_hub.threads import DeviceThread

log = logging.getLogger("asa.sensor_hub")

# Scale factors of the simulated Verity's streams (sim/links.py frames them): GYRO in 0.01 deg/s steps.
SIM_PMD_FACTORS = {"ppg": 1.0, "acc": 1.0, "gyro": 0.01, "mag": 1.0}


class HubDevice(ABC):
    """One device of the hub, with its availability (published as SensorStatus)."""

    kind: Literal["polar", "radar", "face_camera"]

    def __init__(self, device_id: str, side: str | None, stale_after_s: float):
        self.device_id = device_id
        self.side = side
        self.stale_after_ns = s_to_ns(stale_after_s)
        self.last_data_ns = 0
        self.linked = True  # a device-level "connected" (BLE link, open port); data freshness comes on top
        self.reason = "waiting for first data"
        self.messages = 0
        self.errors = 0
        self.reconnects = 0
        self._window_start_ns = 0
        self._window_count = 0
        self.rate_hz = 0.0

    @abstractmethod
    def start(self, ctx: ServiceContext, sink: SampleSink) -> None: ...

    def stop(self) -> None:  # noqa: B027 - bus-fed devices hold nothing
        """Stops the device thread, if any."""

    def saw_data(self, t_ns: int) -> None:
        self.last_data_ns = t_ns
        self.messages += 1
        self._window_count += 1

    def status(self, now_ns: int) -> SensorStatus:
        if self._window_start_ns == 0:
            self._window_start_ns = now_ns
        elif now_ns - self._window_start_ns >= NS_PER_S:
            self.rate_hz = self._window_count * NS_PER_S / (now_ns - self._window_start_ns)
            self._window_start_ns, self._window_count = now_ns, 0
        fresh = self.last_data_ns > 0 and now_ns - self.last_data_ns <= self.stale_after_ns
        available = self.linked and fresh
        reason = "" if available else self.reason
        if self.linked and self.last_data_ns > 0 and not fresh:
            reason = f"no data for {(now_ns - self.last_data_ns) / NS_PER_S:.1f} s"
        return SensorStatus(
            t_ns=now_ns,
            device_id=self.device_id,
            kind=self.kind,
            side=self.side,
            available=available,
            reason=reason,
            rate_hz=round(self.rate_hz, 2),
            reconnects=self.reconnects,
        )


def _rate(config: PolarDeviceConfig, kind: StreamKind) -> float:
    return float(config.stream(kind).sample_rate_hz)


class PolarBleDevice(HubDevice):
    """A Verity Sense over BLE (bleak), on its own thread with its own event loop."""

    kind = "polar"

    def __init__(
        self,
        config: PolarDeviceConfig,
        stale_after_s: float,
        transport: BleTransport | None = None,
        clock: Callable[[], int] = wall_ns,
    ):
        super().__init__(config.address or config.name or config.side, config.side, stale_after_s)
        self.config = config
        self.linked = False
        self.reason = "connecting"
        self._transport = transport  # None: bleak, found by address or name
        self._clock = clock
        self._thread: DeviceThread | None = None

    def start(self, ctx: ServiceContext, sink: SampleSink) -> None:
        from services.sensor_hub.polar.transport import BleakTransport

        cfg = self.config
        transport = self._transport or BleakTransport(
            address=cfg.address, name=cfg.name, scan_timeout_s=cfg.scan_timeout_s
        )

        def on_samples(kind, side, host_ns, samples, unit) -> None:
            rate = _rate(cfg, StreamKind(kind))

            def publish() -> None:
                self.saw_data(ctx.now_ns())
                sink.polar_samples(self.device_id, kind, side, host_ns, samples, unit, rate)

            ctx.call_soon(publish)

        def on_heart_rate(side, host_ns, m) -> None:
            ctx.call_soon(lambda: sink.heart_rate(self.device_id, side, host_ns, m))

        def on_availability(side, available, reason) -> None:
            def update() -> None:
                if available and not self.linked and self.messages:
                    self.reconnects += 1
                self.linked, self.reason = available, reason
                log.info("%s %s: %s", cfg.label, "available" if available else "unavailable", reason)

            ctx.call_soon(update)

        client = PolarClient(
            cfg,
            transport,
            on_samples=on_samples,
            on_heart_rate=on_heart_rate,
            on_availability=on_availability,
            clock=self._clock,
        )
        self._thread = DeviceThread(f"polar-{cfg.side}", client.run_forever, client.request_stop)
        self._thread.start()

    def stop(self) -> None:
        if self._thread is not None:
            self._thread.stop(timeout_s=1.5)


class SimPolarDevice(HubDevice):
    """The simulator's Verity Sense: its PMD and Heart Rate notifications arrive over the bus and go through
    the production stream decoder (frame decoding, SDK timestamps, device → host offset)."""

    kind = "polar"

    def __init__(self, config: PolarDeviceConfig, stale_after_s: float):
        super().__init__(config.address or config.name or config.side, config.side, stale_after_s)
        self.config = config
        self.decoder = PmdStreamDecoder(
            OffsetEstimator(window=config.offset_window, jump_threshold_ns=int(config.clock_jump_ms * 1e6))
        )
        self._configure()

    def _configure(self) -> None:
        for kind in self.config.enabled_streams:
            # what the simulated Verity's start responses report (1.0 where it gives no factor)
            factor, rate = SIM_PMD_FACTORS[kind.value], _rate(self.config, kind)
            self.decoder.configure(kind, factor=factor, sample_rate_hz=rate)

    def _reconnected(self) -> None:
        """Data after the link was down longer than the stale limit: on a real Verity the client reconnected and
        started the streams again, so their frame timing starts afresh (P = 0, REFERENCE §Polar)."""
        self.decoder.reset()
        self._configure()
        self.reconnects += 1

    def start(self, ctx: ServiceContext, sink: SampleSink) -> None:
        def on_notify(_key: str, note: BleNotification) -> None:
            now = ctx.now_ns()
            if note.characteristic == PMD_DATA_UUID:
                if self.last_data_ns and now - self.last_data_ns > self.stale_after_ns:
                    self._reconnected()
                try:
                    batch = self.decoder.decode(note.data, now)
                except PmdDecodeError as exc:
                    self.errors += 1
                    log.warning("%s: PMD frame dropped: %s", self.config.label, exc)
                    return
                self.saw_data(now)
                kind = batch.kind
                sink.polar_samples(
                    self.device_id, kind.value, self.config.side, batch.host_timestamps_ns, batch.samples,
                    batch.unit, _rate(self.config, kind),
                )  # fmt: skip
            elif note.characteristic == HEART_RATE_MEASUREMENT_UUID and self.config.heart_rate:
                try:
                    sink.heart_rate(self.device_id, self.config.side, now, parse_heart_rate_measurement(note.data))
                except HeartRateDecodeError as exc:
                    self.errors += 1
                    log.warning("%s: heart-rate value dropped: %s", self.config.label, exc)

        # every notification counts (a dropped PMD frame is a gap in the timestamps): FIFO
        from common.bus import Mode

        ctx.subscribe(
            keys.sim_ble(ctx.site, self.device_id, "notify"), BleNotification, on_notify, mode=Mode.FIFO, capacity=256
        )


class RadarSerialDevice(HubDevice):
    """The HLK-LD6002 on a UART (pyserial), read on its own thread."""

    kind = "radar"

    def __init__(self, device_id: str, config: RadarSerialConfig, stale_after_s: float):
        super().__init__(device_id, None, stale_after_s)
        self.config = config
        self._thread: DeviceThread | None = None

    def start(self, ctx: ServiceContext, sink: SampleSink) -> None:
        def on_availability(available: bool, reason: str) -> None:
            ctx.call_soon(lambda: self._set_link(available, reason))

        reader = Ld6002Reader(self.config, on_availability=on_availability)

        def on_reading(r: StampedRadarReading) -> None:
            def publish() -> None:
                self.saw_data(r.t_ns)
                sink.radar(self.device_id, r.t_ns, r.reading)

            ctx.call_soon(publish)

        self._thread = DeviceThread("radar", lambda: reader.run(on_reading), reader.request_stop)
        self._thread.start()

    def _set_link(self, available: bool, reason: str) -> None:
        if available and not self.linked:
            self.reconnects += 1
        self.linked, self.reason = available, reason

    def stop(self) -> None:
        if self._thread is not None:
            self._thread.stop(timeout_s=1.5)


class SimRadarDevice(HubDevice):
    """The simulator's LD6002: its UART bytes arrive over the bus and go through the production parser."""

    kind = "radar"

    def __init__(self, device_id: str, stale_after_s: float):
        super().__init__(device_id, None, stale_after_s)
        self.parser = Ld6002Parser()

    def start(self, ctx: ServiceContext, sink: SampleSink) -> None:
        def on_bytes(_key: str, chunk: SerialBytes) -> None:
            now = ctx.now_ns()
            for reading in self.parser.feed(chunk.data):
                self.saw_data(now)
                sink.radar(self.device_id, now, reading)

        from common.bus import Mode

        ctx.subscribe(keys.sim_serial(ctx.site, self.device_id), SerialBytes, on_bytes, mode=Mode.FIFO, capacity=256)


class PolarEntry(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    transport: Literal["ble", "sim"] = "sim"
    device: PolarDeviceConfig


class RadarEntry(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    transport: Literal["serial", "sim"] = "sim"
    device_id: str = "ld6002"
    serial: RadarSerialConfig = msgspec.field(default_factory=RadarSerialConfig)
