"""PMD control point: request builders, indication parsing, measurement settings and the feature read."""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum

from services.sensor_hub.polar.protocol import (
    MEASUREMENT_TYPE_MASK,
    MeasurementType,
    PmdDecodeError,
    measurement_name,
)

RESPONSE_CODE = 0xF0
STOPPED_INDICATION_CODE = 0x01  # an indication listing measurements the device stopped by itself
FEATURES_CODE = 0x0F


class ControlPointOp(IntEnum):
    GET_SETTINGS = 1
    START = 2
    STOP = 3


class ControlPointStatus(IntEnum):
    """Status byte of a control-point response (REFERENCE.md §Polar; 14 is the SDK's 'disk full')."""

    SUCCESS = 0
    INVALID_OP_CODE = 1
    INVALID_MEASUREMENT_TYPE = 2
    NOT_SUPPORTED = 3
    INVALID_LENGTH = 4
    INVALID_PARAMETER = 5
    ALREADY_IN_STATE = 6
    INVALID_RESOLUTION = 7
    INVALID_SAMPLE_RATE = 8
    INVALID_RANGE = 9
    INVALID_MTU = 10
    INVALID_NUMBER_OF_CHANNELS = 11
    INVALID_STATE = 12
    DEVICE_IN_CHARGER = 13
    DISK_FULL = 14


class SettingType(IntEnum):
    SAMPLE_RATE = 0
    RESOLUTION = 1
    RANGE = 2
    RANGE_MILLIUNIT = 3
    CHANNELS = 4
    FACTOR = 5
    SECURITY = 6


SETTING_FIELD_BYTES = {
    SettingType.SAMPLE_RATE: 2,
    SettingType.RESOLUTION: 2,
    SettingType.RANGE: 2,
    SettingType.RANGE_MILLIUNIT: 4,
    SettingType.CHANNELS: 1,
    SettingType.FACTOR: 4,
    SettingType.SECURITY: 16,
}

SettingValue = int | float | bytes


def status_name(status: int) -> str:
    """'8 (invalid sample rate)', or '42 (unknown status)' for a code the protocol does not define."""
    try:
        return f"{status} ({ControlPointStatus(status).name.lower().replace('_', ' ')})"
    except ValueError:
        return f"{status} (unknown status)"


@dataclass(frozen=True)
class ControlPointResponse:
    """`F0 op type status more params…`; parameters are kept only on success, as the SDK does."""

    op_code: int
    measurement_type: int
    status: int
    more: bool
    parameters: bytes

    @property
    def ok(self) -> bool:
        return self.status == ControlPointStatus.SUCCESS

    @property
    def status_name(self) -> str:
        return status_name(self.status)

    def continued_by(self, continuation: ControlPointResponse) -> ControlPointResponse:
        """This response with a `more` continuation indication's parameters appended."""
        return ControlPointResponse(
            op_code=self.op_code,
            measurement_type=self.measurement_type,
            status=self.status,
            more=continuation.more,
            parameters=self.parameters + continuation.parameters,
        )


@dataclass(frozen=True)
class MeasurementStopped:
    """The unsolicited `01 t…` indication: measurements the device stopped by itself."""

    measurement_types: tuple[int, ...]


@dataclass(frozen=True)
class MeasurementSettings:
    """Settings offered by a get-settings response (or echoed by a start response), in received order."""

    sample_rates_hz: tuple[int, ...] = ()
    resolutions_bits: tuple[int, ...] = ()
    ranges: tuple[int, ...] = ()
    range_milliunits: tuple[int, ...] = ()
    channels: tuple[int, ...] = ()
    factors: tuple[float, ...] = ()
    security: bytes | None = None

    @property
    def factor(self) -> float:
        """The scale factor a start response carries; 1.0 when it has none (newer firmware)."""
        return self.factors[0] if self.factors else 1.0

    def offered(self, setting: SettingType) -> tuple[int, ...]:
        return {
            SettingType.SAMPLE_RATE: self.sample_rates_hz,
            SettingType.RESOLUTION: self.resolutions_bits,
            SettingType.RANGE: self.ranges,
            SettingType.RANGE_MILLIUNIT: self.range_milliunits,
            SettingType.CHANNELS: self.channels,
        }[setting]


def parse_control_point_indication(data: bytes) -> ControlPointResponse | MeasurementStopped:
    """Parses one control-point indication: a response (`F0 …`) or an unsolicited stop (`01 …`)."""
    if not data:
        raise PmdDecodeError("PMD control point indication is empty")
    if data[0] == STOPPED_INDICATION_CODE:
        return MeasurementStopped(tuple(b & MEASUREMENT_TYPE_MASK for b in data[1:]))
    if data[0] != RESPONSE_CODE:
        raise PmdDecodeError(f"PMD control point indication starts with 0x{data[0]:02X}, expected 0xF0 or 0x01")
    if len(data) < 4:
        raise PmdDecodeError(f"PMD control point response too short: {len(data)} bytes, need >= 4")
    status = data[3]
    success = status == ControlPointStatus.SUCCESS
    return ControlPointResponse(
        op_code=data[1],
        measurement_type=data[2] & MEASUREMENT_TYPE_MASK,
        status=status,
        more=success and len(data) > 4 and data[4] != 0,
        parameters=bytes(data[5:]) if success else b"",
    )


def parse_settings(parameters: bytes) -> MeasurementSettings:
    """Parses settings TLVs: `{setting type, count, count × value LE}…` (field widths per type)."""
    # The SDK treats 0–1 parameter bytes as "no settings" (the H10's start response carries one reserved byte).
    if len(parameters) <= 1:
        return MeasurementSettings()
    values: dict[SettingType, list[SettingValue]] = {}
    offset = 0
    while offset < len(parameters):
        if len(parameters) - offset < 2:
            raise PmdDecodeError(f"PMD settings truncated: setting header at byte {offset} lacks its count")
        setting = _setting_type(parameters[offset], offset)
        count, offset = parameters[offset + 1], offset + 2
        width = SETTING_FIELD_BYTES[setting]
        if len(parameters) - offset < count * width:
            raise PmdDecodeError(
                f"PMD settings truncated: {setting.name} needs {count} × {width} bytes at byte {offset}, "
                f"only {len(parameters) - offset} remain"
            )
        for _ in range(count):
            values.setdefault(setting, []).append(_setting_value(setting, parameters[offset : offset + width]))
            offset += width
    return _settings_from(values)


def _setting_type(byte: int, offset: int) -> SettingType:
    try:
        return SettingType(byte)
    except ValueError:
        raise PmdDecodeError(f"unknown PMD setting type {byte} at byte {offset}") from None


def _setting_value(setting: SettingType, field: bytes) -> SettingValue:
    if setting is SettingType.FACTOR:
        return struct.unpack("<f", field)[0]
    if setting is SettingType.SECURITY:
        return bytes(field)
    return int.from_bytes(field, "little")


def _settings_from(values: Mapping[SettingType, list[SettingValue]]) -> MeasurementSettings:
    security = values.get(SettingType.SECURITY)
    return MeasurementSettings(
        sample_rates_hz=tuple(values.get(SettingType.SAMPLE_RATE, ())),
        resolutions_bits=tuple(values.get(SettingType.RESOLUTION, ())),
        ranges=tuple(values.get(SettingType.RANGE, ())),
        range_milliunits=tuple(values.get(SettingType.RANGE_MILLIUNIT, ())),
        channels=tuple(values.get(SettingType.CHANNELS, ())),
        factors=tuple(values.get(SettingType.FACTOR, ())),
        security=security[0] if security else None,
    )


def encode_settings(settings: Mapping[SettingType, Sequence[SettingValue]]) -> bytes:
    """Settings TLVs in ascending setting-type order (the order the SDK and the Verity examples use)."""
    out = bytearray()
    for setting in sorted(settings):
        items = settings[setting]
        if not 1 <= len(items) <= 255:
            raise ValueError(f"PMD setting {setting.name} needs 1..255 values, got {len(items)}")
        out += bytes((setting, len(items)))
        for item in items:
            out += _encode_setting_value(setting, item)
    return bytes(out)


def _encode_setting_value(setting: SettingType, value: SettingValue) -> bytes:
    width = SETTING_FIELD_BYTES[setting]
    if setting is SettingType.FACTOR:
        if not (isinstance(value, int | float) and math.isfinite(value)):
            raise ValueError(f"PMD FACTOR must be a finite number, got {value!r}")
        return struct.pack("<f", value)
    if setting is SettingType.SECURITY:
        if not isinstance(value, bytes) or len(value) != width:
            raise ValueError(f"PMD SECURITY must be {width} bytes, got {value!r}")
        return value
    if not isinstance(value, int) or not 0 <= value < 1 << (8 * width):
        raise ValueError(f"PMD {setting.name} must be an integer in 0..{(1 << (8 * width)) - 1}, got {value!r}")
    return value.to_bytes(width, "little")


def get_settings_request(measurement_type: int) -> bytes:
    """`01 <t>`: ask which settings a measurement offers."""
    return bytes((ControlPointOp.GET_SETTINGS, _type_byte(measurement_type)))


def start_request(measurement_type: int, selected: Mapping[SettingType, int]) -> bytes:
    """`02 <t> {setting type, 1, value LE}…`: start a measurement with one chosen value per setting."""
    refused = {SettingType.FACTOR, SettingType.SECURITY} & set(selected)
    if refused:
        raise ValueError(f"PMD start request cannot select {sorted(s.name for s in refused)}")
    tlv = encode_settings({setting: (value,) for setting, value in selected.items()})
    return bytes((ControlPointOp.START, _type_byte(measurement_type))) + tlv


def stop_request(measurement_type: int) -> bytes:
    """`03 <t>`: stop a measurement."""
    return bytes((ControlPointOp.STOP, _type_byte(measurement_type)))


def sdk_mode_start_request() -> bytes:
    """`02 09`: enter SDK mode, which unlocks the non-default rates and ranges."""
    return bytes((ControlPointOp.START, MeasurementType.SDK_MODE))


def sdk_mode_stop_request() -> bytes:
    """`03 09`: leave SDK mode."""
    return bytes((ControlPointOp.STOP, MeasurementType.SDK_MODE))


def _type_byte(measurement_type: int) -> int:
    if not 0 <= measurement_type <= MEASUREMENT_TYPE_MASK:
        raise ValueError(f"PMD measurement type must be in 0..63, got {measurement_type}")
    return int(measurement_type)


_FEATURE_BITS = (
    (1, 0, MeasurementType.ECG),
    (1, 1, MeasurementType.PPG),
    (1, 2, MeasurementType.ACC),
    (1, 3, MeasurementType.PPI),
    (1, 5, MeasurementType.GYRO),
    (1, 6, MeasurementType.MAG),
    (1, 7, MeasurementType.SKIN_TEMP),
    (2, 1, MeasurementType.SDK_MODE),
)


def parse_features(data: bytes) -> frozenset[MeasurementType]:
    """Reading the control point returns `0F b1 b2 …`: the measurements the device offers."""
    if len(data) < 2:
        raise PmdDecodeError(f"PMD feature read too short: {len(data)} bytes, need >= 2")
    if data[0] != FEATURES_CODE:
        raise PmdDecodeError(f"PMD feature read starts with 0x{data[0]:02X}, expected 0x0F")
    return frozenset(kind for index, bit, kind in _FEATURE_BITS if len(data) > index and data[index] >> bit & 1)


def describe_request(request: bytes) -> str:
    """'START ACC' for a control-point request, for log lines and errors."""
    try:
        op = ControlPointOp(request[0]).name
    except (ValueError, IndexError):
        op = f"op {request[0] if request else '?'}"
    kind = measurement_name(request[1]) if len(request) > 1 else "?"
    return f"{op} {kind}"
