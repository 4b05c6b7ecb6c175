"""Reads the LD6002 over a serial port with pyserial, reopening with backoff after an error."""

from __future__ import annotations

import copy
import logging
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import msgspec
import serial

from common.time import wall_ns
from services.sensor_hub.backoff import Backoff, BackoffPolicy
from services.sensor_hub.radar.ld6002 import Ld6002Parser, ParserCounters, RadarReading

log = logging.getLogger(__name__)

LD6002_BAUD = 1_382_400  # the LD6002 default; sibling boards (Seeed MR60BHA2) use 115 200
_MAX_READ = 4096


class RadarSerialConfig(msgspec.Struct, frozen=True, kw_only=True):
    port: str = "/dev/ttyUSB0"
    baudrate: int = LD6002_BAUD
    timeout_s: float = 0.1  # read timeout: how often the loop checks for a stop request
    reconnect: BackoffPolicy = msgspec.field(default_factory=BackoffPolicy)

    def __post_init__(self) -> None:
        if self.baudrate <= 0:
            raise ValueError(f"radar baudrate must be > 0, got {self.baudrate}")
        if not self.timeout_s > 0:
            raise ValueError(f"radar read timeout_s must be > 0 s, got {self.timeout_s}")


@dataclass(frozen=True)
class StampedRadarReading:
    """A reading with its host arrival time (the radar has no clock of its own)."""

    t_ns: int
    reading: RadarReading


@dataclass
class RadarHealth:
    available: bool = False
    reason: str = "not started"
    bytes_read: int = 0
    readings: int = 0
    opens: int = 0
    open_failures: int = 0
    read_errors: int = 0
    parser: ParserCounters | None = None

    def snapshot(self) -> RadarHealth:
        """A copy that the reader thread will not mutate."""
        return copy.deepcopy(self)


def open_serial_port(config: RadarSerialConfig) -> serial.Serial:
    """8N1 at the configured baud rate (pyserial's defaults are 8N1)."""
    return serial.Serial(config.port, config.baudrate, timeout=config.timeout_s)


class Ld6002Reader:
    """Yields parsed, host-timestamped readings until `request_stop()`; a lost port is reopened with backoff."""

    def __init__(
        self,
        config: RadarSerialConfig,
        *,
        open_port: Callable[[RadarSerialConfig], serial.Serial] = open_serial_port,
        clock: Callable[[], int] = wall_ns,
        sleep: Callable[[float], None] | None = None,
        on_availability: Callable[[bool, str], None] | None = None,
    ):
        self._config = config
        self._open_port = open_port
        self._clock = clock
        self._stop = threading.Event()
        self._sleep = sleep or self._stop.wait
        self._on_availability = on_availability
        self._backoff = Backoff(config.reconnect)
        self._parser = Ld6002Parser()
        self.health = RadarHealth(parser=self._parser.counters)

    def request_stop(self) -> None:
        """Ends `readings()` / `run()` within one read timeout. Safe from any thread."""
        self._stop.set()

    def run(self, on_reading: Callable[[StampedRadarReading], None]) -> None:
        """Blocking loop for a device thread: every reading goes to `on_reading`."""
        for reading in self.readings():
            try:
                on_reading(reading)
            except Exception:  # a consumer's bug must not stop the radar
                log.exception("radar consumer callback failed")

    def readings(self) -> Iterator[StampedRadarReading]:
        port: serial.Serial | None = None
        try:
            while not self._stop.is_set():
                if port is None:
                    port = self._open()
                    continue
                data = self._read(port)
                if data is None:
                    port = None
                    continue
                yield from self._parse(data)
        finally:
            if port is not None:
                port.close()
            self._report(False, "stopped")

    def _open(self) -> serial.Serial | None:
        try:
            port = self._open_port(self._config)
        except (serial.SerialException, OSError) as exc:
            self.health.open_failures += 1
            self._report(False, f"cannot open {self._config.port}: {exc}")
            self._sleep(self._backoff.next_delay())
            return None
        self.health.opens += 1
        self._parser.reset()
        log.info("radar port %s open at %d baud", self._config.port, self._config.baudrate)
        return port

    def _read(self, port: serial.Serial) -> bytes | None:
        """The bytes waiting (or up to one timeout for the first); None after a read error closed the port."""
        try:
            return port.read(min(port.in_waiting, _MAX_READ) or 1)
        except (serial.SerialException, OSError) as exc:
            self.health.read_errors += 1
            self._report(False, f"read from {self._config.port} failed: {exc}")
            port.close()
            self._sleep(self._backoff.next_delay())
            return None

    def _parse(self, data: bytes) -> Iterator[StampedRadarReading]:
        if not data:
            return
        t_ns = self._clock()
        self.health.bytes_read += len(data)
        readings = self._parser.feed(data)
        if readings:
            self._backoff.reset()
            self._report(True, "receiving")
        for reading in readings:
            self.health.readings += 1
            yield StampedRadarReading(t_ns, reading)

    def _report(self, available: bool, reason: str) -> None:
        if (self.health.available, self.health.reason) == (available, reason):
            return
        self.health.available, self.health.reason = available, reason
        log.log(
            logging.INFO if available else logging.WARNING,
            "radar %s (%s)",
            "available" if available else "unavailable",
            reason,
        )
        if self._on_availability is not None:
            try:
                self._on_availability(available, reason)
            except Exception:
                log.exception("radar availability callback failed")
