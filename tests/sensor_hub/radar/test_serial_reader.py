"""The LD6002 reader over a pseudo-terminal, read through pyserial: streaming, reopen with backoff, stop."""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator

import pytest
import serial

from services.sensor_hub.radar.ld6002 import RadarReading, encode_reading
from services.sensor_hub.radar.serial_reader import (
    LD6002_BAUD,
    Ld6002Reader,
    RadarSerialConfig,
    StampedRadarReading,
    open_serial_port,
)

BREATH = encode_reading(RadarReading("breath_rate", 16.0))
HEART = encode_reading(RadarReading("heart_rate", 72.0))
DISTANCE = encode_reading(RadarReading("distance", 95.0))


class FakeRadarPort:
    """A pseudo-terminal pair: the test writes radar bytes to the master, the reader opens the slave path."""

    def __init__(self) -> None:
        self.master, self._slave = os.openpty()
        self.path = os.ttyname(self._slave)

    def send(self, data: bytes) -> None:
        os.write(self.master, data)

    def unplug(self) -> None:
        os.close(self.master)

    def close(self) -> None:
        os.close(self._slave)


@pytest.fixture
def ports() -> Iterator[list[FakeRadarPort]]:
    made: list[FakeRadarPort] = []
    yield made
    for port in made:
        port.close()
        try:
            os.close(port.master)
        except OSError:
            pass


class Consumer:
    def __init__(self) -> None:
        self.readings: list[StampedRadarReading] = []
        self.availability: list[tuple[bool, str]] = []
        self.arrived = threading.Condition()

    def on_reading(self, reading: StampedRadarReading) -> None:
        with self.arrived:
            self.readings.append(reading)
            self.arrived.notify_all()

    def wait_for(self, count: int) -> None:
        with self.arrived:
            assert self.arrived.wait_for(lambda: len(self.readings) >= count, timeout=10), "readings not delivered"


def start(reader: Ld6002Reader, consumer: Consumer) -> threading.Thread:
    thread = threading.Thread(target=reader.run, args=(consumer.on_reading,), daemon=True)
    thread.start()
    return thread


def test_default_baud_is_the_ld6002_default() -> None:
    assert RadarSerialConfig().baudrate == LD6002_BAUD == 1_382_400


def test_frames_written_in_pieces_arrive_as_timestamped_readings(ports: list[FakeRadarPort]) -> None:
    port = FakeRadarPort()
    ports.append(port)
    opened = threading.Event()

    def open_and_signal(config: RadarSerialConfig) -> serial.Serial:
        handle = open_serial_port(config)
        opened.set()
        return handle

    clock = iter(range(1_000, 10**9, 1_000))
    consumer = Consumer()
    reader = Ld6002Reader(
        RadarSerialConfig(port=port.path, timeout_s=0.02), open_port=open_and_signal, clock=lambda: next(clock)
    )
    thread = start(reader, consumer)
    assert opened.wait(10)
    stream = b"\xfe\xfe" + BREATH + HEART + DISTANCE
    for i in range(0, len(stream), 5):
        port.send(stream[i : i + 5])
    consumer.wait_for(3)
    reader.request_stop()
    thread.join(10)
    assert not thread.is_alive()
    assert [r.reading for r in consumer.readings] == [
        RadarReading("breath_rate", 16.0),
        RadarReading("heart_rate", 72.0),
        RadarReading("distance", 95.0),
    ]
    stamps = [r.t_ns for r in consumer.readings]
    assert stamps == sorted(stamps) and stamps[0] >= 1_000
    health = reader.health.snapshot()
    assert health.bytes_read == len(stream) and health.parser.discarded_bytes == 2
    assert health.parser is not reader.health.parser
    assert (reader.health.available, reader.health.reason) == (False, "stopped")


def test_lost_port_is_reopened_with_backoff_and_reported_unavailable(ports: list[FakeRadarPort]) -> None:
    first, second = FakeRadarPort(), FakeRadarPort()
    ports.extend([first, second])
    paths = [first.path, "/dev/nonexistent-radar", second.path]
    opened = [threading.Event() for _ in paths]
    sleeps: list[float] = []
    attempts = iter(range(len(paths)))

    def open_next(config: RadarSerialConfig) -> serial.Serial:
        index = next(attempts)
        try:
            # pyserial puts the pty in raw mode on open: bytes may only be sent after that.
            return serial.Serial(paths[index], config.baudrate, timeout=config.timeout_s)
        finally:
            opened[index].set()

    consumer = Consumer()
    states: list[tuple[bool, str]] = []
    reader = Ld6002Reader(
        RadarSerialConfig(port="radar", timeout_s=0.02),
        open_port=open_next,
        sleep=sleeps.append,
        on_availability=lambda available, reason: states.append((available, reason)),
    )
    thread = start(reader, consumer)
    assert opened[0].wait(10)
    first.send(BREATH)
    consumer.wait_for(1)
    first.unplug()
    assert opened[2].wait(10)
    second.send(HEART)
    consumer.wait_for(2)
    reader.request_stop()
    thread.join(10)
    assert [r.reading.kind for r in consumer.readings] == ["breath_rate", "heart_rate"]
    assert sleeps == [1.0, 2.0]  # after the read error, then after the failed open
    assert states[0] == (True, "receiving")
    assert states[1][0] is False and "read from radar failed" in states[1][1]
    assert states[2][0] is False and "cannot open radar" in states[2][1]
    assert states[3:] == [(True, "receiving"), (False, "stopped")]
    assert (reader.health.opens, reader.health.open_failures, reader.health.read_errors) == (2, 1, 1)


def test_stop_while_waiting_for_a_port_returns() -> None:
    attempts: list[str] = []

    def missing(config: RadarSerialConfig) -> serial.Serial:
        attempts.append(config.port)
        raise serial.SerialException(f"could not open port {config.port}")

    reader = Ld6002Reader(RadarSerialConfig(port="/dev/ttyNONE"), open_port=missing)
    thread = threading.Thread(target=reader.run, args=(lambda r: None,), daemon=True)
    thread.start()
    while not attempts:
        threading.Event().wait(0.001)
    reader.request_stop()  # interrupts the 1 s backoff wait
    thread.join(10)
    assert not thread.is_alive()
    assert reader.health.reason == "stopped" and reader.health.open_failures >= 1


def test_config_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match="baudrate must be > 0"):
        RadarSerialConfig(baudrate=0)
    with pytest.raises(ValueError, match="timeout_s must be > 0"):
        RadarSerialConfig(timeout_s=0)
