"""PolarClient end to end against the fake Verity: setup, streaming, errors, stop indications, reconnects."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Coroutine
from typing import Any

import numpy as np
import pytest

from common.time import POLAR_EPOCH_OFFSET_NS
from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.client import PolarClient
from services.sensor_hub.polar.config import PolarDeviceConfig

from .fake_peripheral import HOST_AHEAD_NS, LATENCIES_NS, FakeVerity, expected_units, wait_until

M = pmd.MeasurementType
KIND_OF = {M.PPG: "ppg", M.ACC: "acc", M.GYRO: "gyro", M.MAG: "mag"}


class Recorder:
    """Collects everything the client delivers, and the backoff delays it asked for."""

    def __init__(self) -> None:
        self.batches: dict[str, list[tuple[np.ndarray, np.ndarray, str]]] = {}
        self.heart_rates: list[tuple[str, int, pmd.HeartRateMeasurement]] = []
        self.availability: list[tuple[str, bool, str]] = []
        self.sleeps: list[float] = []

    def on_samples(self, kind: str, side: str, host_ns: np.ndarray, samples: np.ndarray, unit: str) -> None:
        assert side == "left"
        self.batches.setdefault(kind, []).append((host_ns, samples, unit))

    def on_heart_rate(self, side: str, host_ns: int, measurement: pmd.HeartRateMeasurement) -> None:
        self.heart_rates.append((side, host_ns, measurement))

    def on_availability(self, side: str, available: bool, reason: str) -> None:
        self.availability.append((side, available, reason))

    async def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        await asyncio.sleep(0)


def make_client(fake: FakeVerity, recorder: Recorder, **config: Any) -> PolarClient:
    return PolarClient(
        PolarDeviceConfig(side="left", name="Polar Sense TEST", **config),
        fake,
        on_samples=recorder.on_samples,
        on_heart_rate=recorder.on_heart_rate,
        on_availability=recorder.on_availability,
        clock=fake.host_clock,
        sleep=recorder.sleep,
    )


def run_scenario(client: PolarClient, scenario: Callable[[], Coroutine[Any, Any, None]]) -> None:
    async def main() -> None:
        task = asyncio.create_task(client.run())
        try:
            await scenario()
        finally:
            client.request_stop()
            await asyncio.wait_for(task, timeout=10)  # hang guard only; the scenario never waits on time

    asyncio.run(main())


def streaming(fake: FakeVerity, *measurements: int) -> Callable[[], bool]:
    return lambda: sorted(fake.streaming) == sorted(measurements)


def sessions(recorder: Recorder, count: int) -> Callable[[], bool]:
    """True once the client has reported itself available `count` times (setup finished each time)."""
    return lambda: sum(available for _, available, _ in recorder.availability) == count


ALL = (M.PPG, M.ACC, M.GYRO, M.MAG)


def test_streams_all_four_kinds_in_sdk_units_with_host_time() -> None:
    fake, recorder = FakeVerity(), Recorder()
    client = make_client(fake, recorder)

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))
        fake.emit_frames(3)

    run_scenario(client, scenario)
    assert fake.violations == []
    min_latency = min(LATENCIES_NS)
    for measurement, kind in KIND_OF.items():
        batches = recorder.batches[kind]
        assert len(batches) == 3
        for (host_ns, samples, unit), (device_t, raw) in zip(batches, fake.sent[measurement], strict=True):
            assert unit == pmd.StreamKind(kind).unit
            np.testing.assert_array_equal(samples, expected_units(measurement, raw))
            assert host_ns[-1] - (device_t + POLAR_EPOCH_OFFSET_NS) >= HOST_AHEAD_NS + min_latency
        last_host, _, _ = batches[-1]
        last_device_t = fake.sent[measurement][-1][0]
        # By the third frame every latency has been seen: the offset is the smallest one.
        assert last_host[-1] == last_device_t + POLAR_EPOCH_OFFSET_NS + HOST_AHEAD_NS + min_latency
        all_host = np.concatenate([b[0] for b in batches])
        assert np.all(np.diff(all_host[len(batches[0][0]) :]) > 0)
    assert [(a, r) for _, a, r in recorder.availability] == [
        (False, "connecting"),
        (True, "streaming ppg, acc, gyro, mag"),
        (False, "stopped"),
    ]
    assert client.health.streams["ppg"].frames == 3 and client.health.sessions == 1


def test_setup_writes_the_documented_requests_and_stops_politely() -> None:
    fake, recorder = FakeVerity(), Recorder()

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))

    run_scenario(make_client(fake, recorder), scenario)
    writes = [w.hex() for w in fake.writes]
    assert writes[:2] == ["0101", "02010001370001011600040104"]  # PPG: 55 Hz, 22 bit, 4 channels
    assert "0202000134000101100002010800040103" in writes  # the REFERENCE's Verity ACC start
    assert writes[-4:] == ["0301", "0302", "0305", "0306"]


def test_refused_start_is_logged_with_its_status_and_other_streams_run(caplog: pytest.LogCaptureFixture) -> None:
    fake, recorder = FakeVerity(start_status={M.MAG: [pmd.ControlPointStatus.INVALID_SAMPLE_RATE]}), Recorder()
    client = make_client(fake, recorder)

    async def scenario() -> None:
        await wait_until(streaming(fake, M.PPG, M.ACC, M.GYRO))
        fake.emit_frames(1)

    with caplog.at_level(logging.ERROR):
        run_scenario(client, scenario)
    assert "MAG stream not started: PMD START MAG failed: status 8 (invalid sample rate)" in caplog.text
    assert sorted(recorder.batches) == ["acc", "gyro", "ppg"]
    assert recorder.availability[1][1:] == (True, "streaming ppg, acc, gyro")
    assert client.health.control_point_errors == 1 and not client.health.streams["mag"].active


def test_already_running_stream_is_stopped_and_started_again() -> None:
    fake, recorder = FakeVerity(start_status={M.PPG: [pmd.ControlPointStatus.ALREADY_IN_STATE]}), Recorder()

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))
        fake.emit_frames(1)

    run_scenario(make_client(fake, recorder), scenario)
    ppg_writes = [w.hex() for w in fake.writes if w[1] == M.PPG]
    assert ppg_writes[:4] == ["0101", ppg_writes[1], "0301", ppg_writes[1]]
    assert ppg_writes[1].startswith("0201")
    assert "ppg" in recorder.batches


def test_settings_split_over_more_indications_are_reassembled() -> None:
    fake, recorder = FakeVerity(split_settings=True), Recorder()

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))

    run_scenario(make_client(fake, recorder), scenario)
    assert "0202000134000101100002010800040103" in [w.hex() for w in fake.writes]


def test_too_small_mtu_reports_unavailable_and_retries_with_backoff() -> None:
    fake, recorder = FakeVerity(mtu=23), Recorder()
    client = make_client(fake, recorder)

    async def scenario() -> None:
        await wait_until(lambda: fake.connects == 3)

    run_scenario(client, scenario)
    assert fake.writes == []
    _, available, reason = recorder.availability[1]
    assert not available
    assert "ATT MTU 23 B is below the 232 B" in reason
    assert recorder.sleeps[:2] == [1.0, 2.0]
    assert client.health.reconnects >= 2 and client.health.sessions == 0


def test_unsolicited_stop_is_followed_by_a_restart_of_that_stream() -> None:
    fake, recorder = FakeVerity(), Recorder()
    client = make_client(fake, recorder)

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))
        fake.emit_frames(2)
        fake.indicate_stop([M.ACC])
        await wait_until(lambda: fake.starts.get(M.ACC) == 2)
        fake.emit_frames(2)

    run_scenario(client, scenario)
    assert client.health.device_stops == 1
    assert len(recorder.batches["acc"]) == 4 and len(recorder.batches["ppg"]) == 4
    assert client.health.decode_errors == 0
    assert fake.connects == 1


def test_link_loss_reconnects_with_exponential_backoff_reset_after_streaming() -> None:
    fake, recorder = FakeVerity(), Recorder()
    client = make_client(fake, recorder)

    async def scenario() -> None:
        await wait_until(sessions(recorder, 1))
        fake.emit_frames(1)
        fake.connect_failures = 2
        fake.drop_link()
        await wait_until(sessions(recorder, 2))
        fake.emit_frames(1)
        fake.drop_link()
        await wait_until(sessions(recorder, 3))
        fake.emit_frames(1)

    run_scenario(client, scenario)
    assert recorder.sleeps == [1.0, 2.0, 4.0, 1.0]
    states = [(a, r) for _, a, r in recorder.availability]
    assert states[:3] == [(False, "connecting"), (True, "streaming ppg, acc, gyro, mag"), (False, "link lost")]
    assert (False, "ConnectionError: fake Verity is not advertising") in states
    assert states.count((True, "streaming ppg, acc, gyro, mag")) == 3
    assert (client.health.sessions, client.health.reconnects, client.health.connect_attempts) == (3, 4, 5)
    assert len(recorder.batches["ppg"]) == 3


def test_link_loss_during_setup_fails_the_waiting_request_at_once() -> None:
    fake, recorder = FakeVerity(), Recorder()
    client = make_client(fake, recorder)

    async def scenario() -> None:
        await wait_until(lambda: fake.starts.get(M.ACC) == 1)  # the ACC start answer is still in flight
        fake.drop_link()
        await wait_until(sessions(recorder, 1))

    run_scenario(client, scenario)
    reasons = [r for _, available, r in recorder.availability if not available]
    assert "LinkLostError: link lost while waiting for the answer to PMD START ACC" in reasons
    assert recorder.sleeps == [1.0] and fake.connects == 2


def test_decode_error_is_counted_and_streaming_continues() -> None:
    fake, recorder = FakeVerity(), Recorder()
    client = make_client(fake, recorder)

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))
        fake.emit_raw(b"\x01\x02\x03")
        fake.emit_raw(b"\x07" + bytes(9))
        fake.emit_frames(1)

    run_scenario(client, scenario)
    assert client.health.decode_errors == 2
    assert len(recorder.batches["ppg"]) == 1


def test_heart_rate_and_rr_are_delivered_with_host_time() -> None:
    fake, recorder = FakeVerity(), Recorder()

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))
        fake.emit_heart_rate(64, (937.5,))

    run_scenario(make_client(fake, recorder), scenario)
    (side, host_ns, measurement) = recorder.heart_rates[0]
    assert (side, host_ns) == ("left", fake.host_time_ns)
    assert (measurement.bpm, measurement.rr_intervals_ms, measurement.contact_detected) == (64, (937.5,), True)


def test_stream_missing_from_features_is_skipped(caplog: pytest.LogCaptureFixture) -> None:
    fake, recorder = FakeVerity(features=frozenset({M.PPG, M.ACC, M.GYRO})), Recorder()

    async def scenario() -> None:
        await wait_until(streaming(fake, M.PPG, M.ACC, M.GYRO))

    with caplog.at_level(logging.WARNING):
        run_scenario(make_client(fake, recorder), scenario)
    assert "device does not offer MAG; stream skipped" in caplog.text
    assert all(w[1] != M.MAG for w in fake.writes)


def test_sdk_mode_is_entered_before_streams_and_left_on_stop() -> None:
    fake, recorder = FakeVerity(), Recorder()

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))

    run_scenario(make_client(fake, recorder, sdk_mode=True), scenario)
    writes = [w.hex() for w in fake.writes]
    assert writes[0] == "0209" and writes[-1] == "0309"


def test_stop_during_backoff_ends_run_without_waiting() -> None:
    fake, recorder = FakeVerity(mtu=23), Recorder()

    async def endless_sleep(seconds: float) -> None:
        recorder.sleeps.append(seconds)
        await asyncio.Event().wait()  # never set: only a stop request can end the backoff

    client = PolarClient(
        PolarDeviceConfig(side="left", address="A0:9E:1A:00:00:01"),
        fake,
        on_samples=recorder.on_samples,
        clock=fake.host_clock,
        sleep=endless_sleep,
    )

    async def scenario() -> None:
        await wait_until(lambda: recorder.sleeps == [1.0])

    run_scenario(client, scenario)
    assert fake.connects == 1 and not client.health.available and client.health.reason == "stopped"


def test_consumer_exception_does_not_stop_the_stream(caplog: pytest.LogCaptureFixture) -> None:
    fake = FakeVerity()
    seen: list[str] = []

    def failing(kind: str, side: str, host_ns: np.ndarray, samples: np.ndarray, unit: str) -> None:
        seen.append(kind)
        raise RuntimeError("consumer bug")

    client = PolarClient(PolarDeviceConfig(side="left", name="x"), fake, on_samples=failing, clock=fake.host_clock)

    async def scenario() -> None:
        await wait_until(streaming(fake, *ALL))
        fake.emit_frames(2)

    with caplog.at_level(logging.ERROR):
        run_scenario(client, scenario)
    assert len(seen) == 8 and client.health.streams["ppg"].frames == 2
    assert "consumer callback" in caplog.text
