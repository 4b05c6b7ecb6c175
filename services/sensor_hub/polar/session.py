"""One connection's control-point exchange: requests, their indications, and the choice of settings."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from services.sensor_hub.polar.config import StreamConfig
from services.sensor_hub.polar.control import (
    ControlPointResponse,
    MeasurementSettings,
    MeasurementStopped,
    SettingType,
    describe_request,
    parse_control_point_indication,
)
from services.sensor_hub.polar.protocol import PMD_CONTROL_POINT_UUID, PmdDecodeError, StreamKind
from services.sensor_hub.polar.transport import BleTransport

log = logging.getLogger(__name__)


class PolarSetupError(RuntimeError):
    """A connection that cannot stream (MTU too small, no stream started, device unresponsive)."""


class ControlPointTimeout(PolarSetupError):
    """The device did not answer a control-point request in time."""


class LinkLostError(PolarSetupError):
    """The link dropped while a control-point request was waiting for its answer."""


class SettingsError(ValueError):
    """The configured stream settings are not among those the device offers."""


class PmdCommandError(RuntimeError):
    """A control-point request answered with a status other than success."""

    def __init__(self, request: bytes, response: ControlPointResponse):
        self.request = request
        self.response = response
        super().__init__(f"PMD {describe_request(request)} failed: status {response.status_name}")

    @property
    def status(self) -> int:
        return self.response.status


def select_settings(kind: StreamKind, offered: MeasurementSettings, config: StreamConfig) -> dict[SettingType, int]:
    """One value per offered setting: the configured rate and range, the largest resolution and channels."""
    rates = offered.sample_rates_hz
    if config.sample_rate_hz not in rates:
        raise SettingsError(
            f"{kind.name} {config.sample_rate_hz} Hz is not offered (device offers {list(rates)} Hz); "
            "other rates need sdk_mode"
        )
    selected = {SettingType.SAMPLE_RATE: config.sample_rate_hz}
    if offered.ranges:
        if config.range is not None and config.range not in offered.ranges:
            raise SettingsError(
                f"{kind.name} range {config.range} is not offered (device offers {list(offered.ranges)})"
            )
        selected[SettingType.RANGE] = config.range if config.range is not None else max(offered.ranges)
    elif config.range is not None:
        raise SettingsError(f"{kind.name} range {config.range} configured, but the device offers no range setting")
    for setting in (SettingType.RESOLUTION, SettingType.RANGE_MILLIUNIT, SettingType.CHANNELS):
        if offered.offered(setting):
            selected[setting] = max(offered.offered(setting))
    return dict(sorted(selected.items()))


class ControlPointChannel:
    """Writes control-point requests and pairs them with their indications, one request at a time.

    Unsolicited stop indications go to `on_stopped`; malformed indications are counted through `on_error`.
    """

    def __init__(
        self,
        transport: BleTransport,
        *,
        timeout_s: float,
        on_stopped: Callable[[tuple[int, ...]], None],
        on_error: Callable[[str], None],
    ):
        self._transport = transport
        self._timeout_s = timeout_s
        self._on_stopped = on_stopped
        self._on_error = on_error
        self._responses: asyncio.Queue[ControlPointResponse | None] = asyncio.Queue(maxsize=64)
        self._lock = asyncio.Lock()
        self._link_lost = False

    def link_lost(self) -> None:
        """Fails the waiting request (and any later one) at once instead of after the timeout."""
        self._link_lost = True
        if self._responses.full():
            self._responses.get_nowait()
        self._responses.put_nowait(None)

    def on_indication(self, data: bytes) -> None:
        """Notify callback for the control point characteristic."""
        try:
            indication = parse_control_point_indication(data)
        except PmdDecodeError as exc:
            self._on_error(str(exc))
            return
        if isinstance(indication, MeasurementStopped):
            self._on_stopped(indication.measurement_types)
        elif self._responses.full():
            self._on_error(f"PMD control point response dropped (no request waiting): {data.hex(' ')}")
        else:
            self._responses.put_nowait(indication)

    async def request(self, payload: bytes) -> ControlPointResponse:
        """Sends one request and returns its (reassembled) response; raises PmdCommandError on a bad status."""
        async with self._lock:
            if self._link_lost:
                raise LinkLostError(f"link lost before PMD {describe_request(payload)}")
            self._drain()
            await self._transport.write(PMD_CONTROL_POINT_UUID, payload)
            response = await self._next_response(payload)
            while response.more:
                response = response.continued_by(await self._next_response(payload))
        if not response.ok:
            raise PmdCommandError(payload, response)
        return response

    async def _next_response(self, payload: bytes) -> ControlPointResponse:
        while True:
            try:
                response = await asyncio.wait_for(self._responses.get(), self._timeout_s)
            except TimeoutError:
                raise ControlPointTimeout(
                    f"no PMD response to {describe_request(payload)} ({payload.hex(' ')}) within {self._timeout_s:g} s"
                ) from None
            if response is None:
                raise LinkLostError(f"link lost while waiting for the answer to PMD {describe_request(payload)}")
            if response.op_code == payload[0] and response.measurement_type == payload[1]:
                return response
            self._on_error(f"PMD response {response} does not answer {describe_request(payload)}; ignored")

    def _drain(self) -> None:
        while not self._responses.empty():
            stale = self._responses.get_nowait()
            if stale is not None:
                self._on_error(f"stale PMD control point response {stale} ignored")
