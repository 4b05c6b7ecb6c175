"""A fake Verity Sense that speaks PMD over the BleTransport interface, for running the client without hardware."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import numpy as np

from common.time import NS_PER_S, POLAR_EPOCH_OFFSET_NS
from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.encode import (
    encode_control_point_response,
    encode_delta_frame,
    encode_features,
    encode_heart_rate_measurement,
    encode_measurement_stopped,
)
from services.sensor_hub.polar.transport import BleTransport

S = pmd.SettingType
M = pmd.MeasurementType
T0 = 790 * 10**15  # device clock, ns since 2000
HOST_AHEAD_NS = 5 * NS_PER_S  # host clock − device clock, Unix epoch
LATENCIES_NS = (40_000_000, 12_000_000, 25_000_000)  # BLE delivery delay, cycled per frame
ACC_FACTOR = np.float32(0.000244)
VERITY_FEATURES = frozenset({M.PPG, M.ACC, M.PPI, M.GYRO, M.MAG, M.SDK_MODE})

# Non-SDK-mode offers of the Verity (REFERENCE.md §Polar) and how each stream is framed.
OFFERS = {
    M.PPG: {S.SAMPLE_RATE: (55,), S.RESOLUTION: (22,), S.CHANNELS: (4,)},
    M.ACC: {S.SAMPLE_RATE: (52,), S.RESOLUTION: (16,), S.RANGE: (8,), S.CHANNELS: (3,)},
    M.GYRO: {S.SAMPLE_RATE: (52,), S.RESOLUTION: (16,), S.RANGE: (2000,), S.CHANNELS: (3,)},
    M.MAG: {S.SAMPLE_RATE: (50,), S.RESOLUTION: (16,), S.RANGE: (50,), S.CHANNELS: (3,)},
}
FRAMING = {  # measurement → (frame type, reference bits, channels, samples per frame, rate)
    M.PPG: (0, 24, 4, 12, 55),
    M.ACC: (0, 16, 3, 10, 52),
    M.GYRO: (0, 16, 3, 10, 52),
    M.MAG: (1, 16, 4, 5, 50),
}


def expected_units(measurement: int, raw: np.ndarray) -> np.ndarray:
    """What the SDK makes of the fake's raw samples (PPG counts, ACC mG, GYRO deg/s, MAG Gauss + status)."""
    if measurement == M.PPG:
        return raw
    if measurement == M.ACC:
        return np.trunc(raw.astype(np.float32) * (ACC_FACTOR * np.float32(1000))).astype(np.int64)
    if measurement == M.GYRO:
        return raw.astype(np.float64)
    out = raw.astype(np.float64)
    out[:, :3] = (raw[:, :3].astype(np.float32) / np.float32(1000)).astype(np.float64)
    return out


class FakeVerity(BleTransport):
    """Answers the control point like a Verity and streams frames built with the library's encoder."""

    def __init__(
        self,
        *,
        mtu: int = 247,
        features: frozenset[pmd.MeasurementType] = VERITY_FEATURES,
        start_status: dict[int, list[int]] | None = None,
        split_settings: bool = False,
        heart_rate: bool = True,
        auto_frames: int = 0,
    ):
        self.mtu_value = mtu
        self.features = features
        self.start_status = start_status or {}
        self.split_settings = split_settings
        self.heart_rate = heart_rate
        self.auto_frames = auto_frames
        self.connect_failures = 0
        self.connects = 0
        self.writes: list[bytes] = []
        self.violations: list[str] = []
        self.starts: dict[int, int] = {}
        self.streaming: list[int] = []
        self.sent: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}  # measurement → [(device ts, raw)]
        self.host_time_ns = T0 + POLAR_EPOCH_OFFSET_NS + HOST_AHEAD_NS
        self.connected = False
        self._notify: dict[str, Callable[[bytes], None]] = {}
        self._on_disconnect: Callable[[], None] = lambda: None
        self._device_ns = {m: T0 for m in FRAMING}
        self._frames = 0

    def host_clock(self) -> int:
        return self.host_time_ns

    async def connect(self) -> None:
        self.connects += 1
        if self.connect_failures:
            self.connect_failures -= 1
            raise ConnectionError("fake Verity is not advertising")
        self.connected = True

    async def disconnect(self) -> None:
        self.connected = False
        self._notify.clear()
        self.streaming.clear()

    async def mtu(self) -> int:
        self._require_connection("mtu")
        return self.mtu_value

    def has_characteristic(self, uuid: str) -> bool:
        return self.heart_rate or uuid != pmd.HEART_RATE_MEASUREMENT_UUID

    async def read(self, uuid: str) -> bytes:
        self._require_connection("read")
        assert uuid == pmd.PMD_CONTROL_POINT_UUID
        return encode_features(self.features) + bytes(15)

    async def write(self, uuid: str, data: bytes) -> None:
        self._require_connection("write")
        self.writes.append(bytes(data))
        if not {pmd.PMD_CONTROL_POINT_UUID, pmd.PMD_DATA_UUID} <= set(self._notify):
            self.violations.append(f"CP write {data.hex()} before CP indications and data notifications")
        for indication in self._answer(bytes(data)):
            asyncio.get_running_loop().call_soon(self._indicate, indication)

    async def start_notify(self, uuid: str, callback: Callable[[bytes], None]) -> None:
        self._require_connection("start_notify")
        self._notify[uuid] = callback

    async def stop_notify(self, uuid: str) -> None:
        self._notify.pop(uuid, None)

    def set_disconnect_callback(self, callback: Callable[[], None]) -> None:
        self._on_disconnect = callback

    def _require_connection(self, what: str) -> None:
        if not self.connected:
            raise ConnectionError(f"fake Verity: {what} while not connected")

    def _answer(self, request: bytes) -> list[bytes]:
        op, measurement = request[0], request[1]
        if measurement == M.SDK_MODE:
            return [encode_control_point_response(op, measurement)]
        if op == pmd.ControlPointOp.GET_SETTINGS:
            params = pmd.encode_settings(OFFERS[measurement])
            if self.split_settings:
                return [
                    encode_control_point_response(op, measurement, 0, params[:4], more=True),
                    encode_control_point_response(op, measurement, 0, params[4:]),
                ]
            return [encode_control_point_response(op, measurement, 0, params)]
        if op == pmd.ControlPointOp.START:
            return [self._start(measurement)]
        if measurement in self.streaming:
            self.streaming.remove(measurement)
        return [encode_control_point_response(op, measurement)]

    def _start(self, measurement: int) -> bytes:
        statuses = self.start_status.get(measurement, [])
        status = statuses.pop(0) if statuses else 0
        if status == 0 and measurement in self.streaming:
            status = pmd.ControlPointStatus.ALREADY_IN_STATE
        if status:
            return encode_control_point_response(pmd.ControlPointOp.START, measurement, status)
        self.starts[measurement] = self.starts.get(measurement, 0) + 1
        self.streaming.append(measurement)
        if self.auto_frames:
            asyncio.get_running_loop().call_soon(self.emit_frames, self.auto_frames, [measurement])
        # Older Verity firmware answers the ACC start with FACTOR (delta type 0 arrives in G).
        params = pmd.encode_settings({S.FACTOR: (float(ACC_FACTOR),)}) if measurement == M.ACC else b""
        return encode_control_point_response(pmd.ControlPointOp.START, measurement, 0, params)

    def _indicate(self, data: bytes) -> None:
        callback = self._notify.get(pmd.PMD_CONTROL_POINT_UUID)
        if callback is not None:
            callback(data)

    def emit_frames(self, count: int, measurements: list[int] | None = None) -> None:
        """Sends `count` data frames for each streaming measurement (or the ones listed)."""
        for _ in range(count):
            for measurement in list(measurements or self.streaming):
                if measurement in self.streaming:
                    self.emit_raw(self._next_frame(measurement))

    def _next_frame(self, measurement: int) -> bytes:
        frame_type, bits, channels, n, rate = FRAMING[measurement]
        t = self._device_ns[measurement] + n * NS_PER_S // rate
        self._device_ns[measurement] = t
        k = np.arange(self._frames * n, self._frames * n + n)
        raw = (1000 * np.sin(k[:, None] / 7.0 + np.arange(channels))).astype(np.int64) + 50 * np.arange(channels)
        if measurement == M.MAG:
            raw[:, 3] = k % 4  # calibration status 0–3
        self._frames += 1
        self.sent.setdefault(measurement, []).append((t, raw))
        latency = LATENCIES_NS[self._frames % len(LATENCIES_NS)]
        self.host_time_ns = t + POLAR_EPOCH_OFFSET_NS + HOST_AHEAD_NS + latency
        return encode_delta_frame(measurement, t, raw, frame_type=frame_type, reference_bits=bits)

    def emit_raw(self, data: bytes) -> None:
        callback = self._notify.get(pmd.PMD_DATA_UUID)
        if callback is not None:
            callback(data)

    def emit_heart_rate(self, bpm: int, rr_intervals_ms: tuple[float, ...]) -> None:
        callback = self._notify.get(pmd.HEART_RATE_MEASUREMENT_UUID)
        if callback is not None:
            callback(encode_heart_rate_measurement(bpm, rr_intervals_ms=rr_intervals_ms, contact_detected=True))

    def indicate_stop(self, measurements: list[int]) -> None:
        """The device stops measurements by itself and says so with a `01 …` indication."""
        for measurement in measurements:
            self.streaming.remove(measurement)
        self._indicate(encode_measurement_stopped(measurements))

    def drop_link(self) -> None:
        self.connected = False
        self._notify.clear()
        self.streaming.clear()
        self._on_disconnect()


async def wait_until(predicate: Callable[[], bool], *, max_turns: int = 20_000) -> None:
    """Yields to the event loop until `predicate()` holds; fails after `max_turns` turns (no wall-clock time)."""
    for _ in range(max_turns):
        if predicate():
            return
        await asyncio.sleep(0)
    raise AssertionError(f"condition not reached after {max_turns} event-loop turns")
