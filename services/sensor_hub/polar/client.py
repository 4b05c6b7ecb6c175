"""A Polar Verity Sense client: connects, starts the PMD streams, delivers host-timestamped samples, and
reconnects with backoff while reporting the side as unavailable."""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Awaitable, Callable

import numpy as np

from common.time import NS_PER_MS, OffsetEstimator, wall_ns
from services.sensor_hub.backoff import Backoff
from services.sensor_hub.polar.config import PolarDeviceConfig
from services.sensor_hub.polar.control import (
    ControlPointResponse,
    ControlPointStatus,
    MeasurementStopped,
    get_settings_request,
    parse_features,
    parse_settings,
    sdk_mode_start_request,
    sdk_mode_stop_request,
    start_request,
    stop_request,
)
from services.sensor_hub.polar.health import DeviceHealth, StreamHealth
from services.sensor_hub.polar.heart_rate import (
    HeartRateDecodeError,
    HeartRateMeasurement,
    parse_heart_rate_measurement,
)
from services.sensor_hub.polar.protocol import (
    HEART_RATE_MEASUREMENT_UUID,
    KIND_BY_MEASUREMENT,
    MEASUREMENT_TYPE_MASK,
    PMD_CONTROL_POINT_UUID,
    PMD_DATA_UUID,
    MeasurementType,
    PmdDecodeError,
    StreamKind,
    measurement_name,
)
from services.sensor_hub.polar.session import (
    ControlPointChannel,
    PmdCommandError,
    PolarSetupError,
    SettingsError,
    select_settings,
)
from services.sensor_hub.polar.streams import PmdStreamDecoder
from services.sensor_hub.polar.transport import BleTransport

log = logging.getLogger(__name__)

SamplesCallback = Callable[[str, str, np.ndarray, np.ndarray, str], None]  # kind, side, host ns, samples, unit
HeartRateCallback = Callable[[str, int, HeartRateMeasurement], None]  # side, host ns, measurement
AvailabilityCallback = Callable[[str, bool, str], None]  # side, available, reason

_STOP = "stop"
_LINK_LOST = "link lost"
# Frames that arrive between a start indication and the client handling it wait for the stream's factor.
_MAX_PENDING_FRAMES = 16


class PolarClient:
    """Runs one Verity Sense for as long as `run()` runs; `request_stop()` (any thread) ends it."""

    def __init__(
        self,
        config: PolarDeviceConfig,
        transport: BleTransport,
        *,
        on_samples: SamplesCallback,
        on_heart_rate: HeartRateCallback | None = None,
        on_availability: AvailabilityCallback | None = None,
        clock: Callable[[], int] = wall_ns,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
    ):
        self._config = config
        self._transport = transport
        self._on_samples = on_samples
        self._on_heart_rate = on_heart_rate
        self._on_availability = on_availability
        self._clock = clock
        self._sleep = sleep
        self.health = DeviceHealth(side=config.side, streams={k.value: StreamHealth() for k in config.enabled_streams})
        estimator = OffsetEstimator(
            window=config.offset_window, jump_threshold_ns=round(config.clock_jump_ms * NS_PER_MS)
        )
        self._decoder = PmdStreamDecoder(estimator)
        self._backoff = Backoff(config.reconnect)
        self._stop_requested = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop_event: asyncio.Event | None = None
        self._events: asyncio.Queue[object] | None = None
        self._notifying: list[str] = []
        self._started: list[StreamKind] = []
        self._pending: dict[int, list[tuple[bytes, int]]] = {}
        self._sdk_mode_on = False
        self._session_streamed = False
        self._session_decode_errors = 0

    def request_stop(self) -> None:
        """Asks `run()` to stop the streams, disconnect and return. Safe from any thread."""
        self._stop_requested.set()
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(self._wake_for_stop)
            except RuntimeError:  # the loop closed between the check and the call
                pass

    def run_forever(self) -> None:
        """Blocking `run()` on a fresh event loop, for a device thread."""
        asyncio.run(self.run())

    async def run(self) -> None:
        """Connect, stream, and after any loss or failure wait out the backoff and connect again."""
        self._stop_event = asyncio.Event()
        self._loop = asyncio.get_running_loop()
        self._report(False, "connecting")
        attempt = 0
        while not self._stop_requested.is_set():
            if attempt:
                self.health.reconnects += 1
            attempt += 1
            try:
                reason = await self._session()
            except Exception as exc:  # bleak/D-Bus raise many types; a failing device must retry, never crash the hub
                reason = f"{type(exc).__name__}: {exc}"
                log.warning("%s: connection failed: %s", self._config.label, reason)
            finally:
                await self._teardown()
            self._report(False, reason)
            if self._stop_requested.is_set():
                break
            if self._session_streamed:
                self._backoff.reset()
            delay = self._backoff.next_delay()
            log.info("%s: reconnecting in %.1f s", self._config.label, delay)
            await self._sleep_unless_stopped(delay)
        self._report(False, "stopped")

    async def _session(self) -> str:
        """One connection, from connect to link loss or stop; returns why it ended."""
        self._session_streamed = False
        self._session_decode_errors = 0
        self._events = events = asyncio.Queue(maxsize=32)
        channel = ControlPointChannel(
            self._transport,
            timeout_s=self._config.control_timeout_s,
            on_stopped=lambda types: _offer(events, MeasurementStopped(types)),
            on_error=self._on_control_point_error,
        )

        def link_lost() -> None:
            channel.link_lost()
            _offer(events, _LINK_LOST)

        loop = asyncio.get_running_loop()
        self._transport.set_disconnect_callback(lambda: loop.call_soon_threadsafe(link_lost))
        self.health.connect_attempts += 1
        await self._transport.connect()
        await self._check_mtu()
        # Indications and notifications must be on before any control-point write (REFERENCE.md §Polar).
        await self._notify(PMD_CONTROL_POINT_UUID, channel.on_indication)
        await self._notify(PMD_DATA_UUID, self._on_data)
        await self._enable_heart_rate()
        features = parse_features(await self._transport.read(PMD_CONTROL_POINT_UUID))
        await self._enter_sdk_mode(channel, features)
        for kind in self._offered_streams(features):
            await self._start_stream(channel, kind)
        if not self._started:
            raise PolarSetupError(f"no PMD stream started (configured: {list(self._config.enabled_streams)})")
        self._session_streamed = True
        self.health.sessions += 1
        self._report(True, "streaming " + ", ".join(kind.value for kind in self._started))
        return await self._serve(channel, events)

    async def _serve(self, channel: ControlPointChannel, events: asyncio.Queue[object]) -> str:
        while True:
            event = await events.get()
            if event == _STOP or self._stop_requested.is_set():
                await self._stop_streams(channel)
                return "stopped"
            if event == _LINK_LOST:
                log.warning("%s: link lost", self._config.label)
                return _LINK_LOST
            if isinstance(event, MeasurementStopped):
                await self._restart_stopped(channel, event.measurement_types)

    async def _check_mtu(self) -> None:
        mtu = await self._transport.mtu()
        if mtu < self._config.min_mtu:
            raise PolarSetupError(
                f"ATT MTU {mtu} B is below the {self._config.min_mtu} B a ~229 B PPG frame needs "
                "(the device would answer status 10, invalid MTU); check the adapter's MTU negotiation"
            )

    async def _notify(self, uuid: str, callback: Callable[[bytes], None]) -> None:
        await self._transport.start_notify(uuid, callback)
        self._notifying.append(uuid)

    async def _enable_heart_rate(self) -> None:
        if not self._config.heart_rate:
            return
        if self._transport.has_characteristic(HEART_RATE_MEASUREMENT_UUID):
            await self._notify(HEART_RATE_MEASUREMENT_UUID, self._on_heart_rate_value)
        else:
            log.info("%s: no Heart Rate service; HR/RR not streamed", self._config.label)

    def _offered_streams(self, features: frozenset[MeasurementType]) -> list[StreamKind]:
        offered = [kind for kind in self._config.enabled_streams if kind.measurement_type in features]
        for kind in set(self._config.enabled_streams) - set(offered):
            log.warning("%s: device does not offer %s; stream skipped", self._config.label, kind.name)
        return offered

    async def _enter_sdk_mode(self, channel: ControlPointChannel, features: frozenset[MeasurementType]) -> None:
        if not self._config.sdk_mode:
            return
        if MeasurementType.SDK_MODE not in features:
            raise PolarSetupError("sdk_mode is configured but the device does not offer SDK mode")
        await self._request_allowing_already(channel, sdk_mode_start_request())
        self._sdk_mode_on = True

    async def _start_stream(self, channel: ControlPointChannel, kind: StreamKind) -> bool:
        """Get settings, choose, start; a refused stream is logged with its status and skipped."""
        measurement_type = kind.measurement_type
        stream = self._config.stream(kind)
        try:
            offered = parse_settings((await channel.request(get_settings_request(measurement_type))).parameters)
            selected = select_settings(kind, offered, stream)
            self._pending[measurement_type] = []
            response = await self._start_with_retry(channel, start_request(measurement_type, selected))
            factor = parse_settings(response.parameters).factor
        except (PmdCommandError, PmdDecodeError, SettingsError) as exc:
            self._pending.pop(measurement_type, None)
            self.health.control_point_errors += 1
            log.error("%s: %s stream not started: %s", self._config.label, kind.name, exc)
            return False
        self._decoder.configure(kind, factor=factor, sample_rate_hz=stream.sample_rate_hz)
        self.health.streams[kind.value].active = True
        if kind not in self._started:
            self._started.append(kind)
        log.info("%s: %s started at %d Hz (factor %g)", self._config.label, kind.name, stream.sample_rate_hz, factor)
        for data, host_ns in self._pending.pop(measurement_type, []):
            self._decode_and_deliver(data, host_ns)
        return True

    async def _start_with_retry(self, channel: ControlPointChannel, request: bytes) -> ControlPointResponse:
        """A stream still running from an earlier connection answers 'already in state': stop it, start again."""
        try:
            return await channel.request(request)
        except PmdCommandError as exc:
            if exc.status != ControlPointStatus.ALREADY_IN_STATE:
                raise
        await channel.request(stop_request(request[1]))
        return await channel.request(request)

    async def _request_allowing_already(self, channel: ControlPointChannel, request: bytes) -> None:
        try:
            await channel.request(request)
        except PmdCommandError as exc:
            if exc.status != ControlPointStatus.ALREADY_IN_STATE:
                raise

    async def _restart_stopped(self, channel: ControlPointChannel, measurement_types: tuple[int, ...]) -> None:
        self.health.device_stops += 1
        names = ", ".join(measurement_name(t) for t in measurement_types) or "nothing"
        log.warning("%s: device stopped %s by itself; restarting", self._config.label, names)
        failed = []
        for kind in [KIND_BY_MEASUREMENT[t] for t in measurement_types if KIND_BY_MEASUREMENT.get(t) in self._started]:
            self._decoder.stop(kind)
            self.health.streams[kind.value].active = False
            if not await self._start_stream(channel, kind):
                failed.append(kind.name)
        if failed:
            raise PolarSetupError(f"device stopped {', '.join(failed)} and restarting it failed")

    async def _stop_streams(self, channel: ControlPointChannel) -> None:
        """Polite shutdown: stop each started stream (and SDK mode); errors only get logged."""
        requests = [stop_request(kind.measurement_type) for kind in self._started]
        if self._sdk_mode_on:
            requests.append(sdk_mode_stop_request())
        for request in requests:
            try:
                await channel.request(request)
            except (PmdCommandError, PolarSetupError) as exc:
                log.info("%s: %s", self._config.label, exc)

    async def _teardown(self) -> None:
        for uuid in reversed(self._notifying):
            await self._quietly(self._transport.stop_notify(uuid))
        await self._quietly(self._transport.disconnect())
        self._notifying.clear()
        self._started.clear()
        self._pending.clear()
        self._sdk_mode_on = False
        self._events = None
        self._decoder.reset()
        for stream in self.health.streams.values():
            stream.active = False

    async def _quietly(self, operation: Awaitable[None]) -> None:
        try:
            await asyncio.wait_for(operation, self._config.control_timeout_s)
        except Exception as exc:  # the link is usually gone already; teardown must not fail
            log.debug("%s: teardown step failed: %s", self._config.label, exc)

    def _on_data(self, data: bytes) -> None:
        host_ns = self._clock()
        pending = self._pending.get(data[0] & MEASUREMENT_TYPE_MASK) if data else None
        if pending is not None:
            if len(pending) == _MAX_PENDING_FRAMES:
                pending.pop(0)
            pending.append((data, host_ns))
            return
        self._decode_and_deliver(data, host_ns)

    def _decode_and_deliver(self, data: bytes, host_ns: int) -> None:
        try:
            batch = self._decoder.decode(data, host_ns)
        except PmdDecodeError as exc:
            self.health.decode_errors += 1
            self._session_decode_errors += 1
            level = logging.WARNING if self._session_decode_errors == 1 else logging.DEBUG
            log.log(
                level,
                "%s: PMD frame dropped (%d this connection): %s",
                self._config.label,
                self._session_decode_errors,
                exc,
            )
            return
        stream = self.health.streams[batch.kind.value]
        stream.observe(len(batch.samples), batch.frame_ns, batch.previous_frame_ns, self._config.gap_ratio)
        self.health.offset_ns = self._decoder.offset_ns
        self.health.clock_jumps = self._decoder.clock_jumps
        _deliver(
            self._on_samples, batch.kind.value, self._config.side, batch.host_timestamps_ns, batch.samples, batch.unit
        )

    def _on_heart_rate_value(self, data: bytes) -> None:
        host_ns = self._clock()
        try:
            measurement = parse_heart_rate_measurement(data)
        except HeartRateDecodeError as exc:
            self.health.decode_errors += 1
            log.warning("%s: heart rate value dropped: %s", self._config.label, exc)
            return
        self.health.heart_rate_measurements += 1
        if self._on_heart_rate is not None:
            _deliver(self._on_heart_rate, self._config.side, host_ns, measurement)

    def _on_control_point_error(self, message: str) -> None:
        self.health.control_point_errors += 1
        log.warning("%s: %s", self._config.label, message)

    def _report(self, available: bool, reason: str) -> None:
        if (self.health.available, self.health.reason) == (available, reason):
            return
        self.health.available, self.health.reason = available, reason
        log.info("%s: %s (%s)", self._config.label, "available" if available else "unavailable", reason)
        if self._on_availability is not None:
            _deliver(self._on_availability, self._config.side, available, reason)

    def _wake_for_stop(self) -> None:
        if self._stop_event is not None:
            self._stop_event.set()
        if self._events is not None:
            _offer(self._events, _STOP)

    async def _sleep_unless_stopped(self, delay_s: float) -> None:
        assert self._stop_event is not None
        sleeper = asyncio.ensure_future(self._sleep(delay_s))
        stopper = asyncio.ensure_future(self._stop_event.wait())
        await asyncio.wait({sleeper, stopper}, return_when=asyncio.FIRST_COMPLETED)
        sleeper.cancel()
        stopper.cancel()


def _offer(queue: asyncio.Queue[object], event: object) -> None:
    try:
        queue.put_nowait(event)
    except asyncio.QueueFull:
        log.warning("Polar session event queue full; %r dropped", event)


def _deliver(callback: Callable[..., None], *args: object) -> None:
    try:
        callback(*args)
    except Exception:  # a consumer's bug must not break the BLE notification path
        log.exception("Polar consumer callback %r failed", callback)
