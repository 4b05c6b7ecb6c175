"""Polar device settings: defaults, validation at the boundary, decoding from plain data."""

from __future__ import annotations

import msgspec
import pytest

from services.sensor_hub.polar.config import PolarDeviceConfig, StreamConfig
from services.sensor_hub.polar.protocol import StreamKind
from services.sensor_hub.polar.transport import BleakTransport


def test_defaults_are_the_verity_non_sdk_rates() -> None:
    config = PolarDeviceConfig(side="right", address="A0:9E:1A:00:00:02")
    rates = {kind: config.stream(kind).sample_rate_hz for kind in StreamKind}
    assert rates == {StreamKind.PPG: 55, StreamKind.ACC: 52, StreamKind.GYRO: 52, StreamKind.MAG: 50}
    assert (config.acc.range, config.gyro.range, config.min_mtu) == (8, 2000, 232)


def test_decodes_from_plain_data_and_disables_streams() -> None:
    config = msgspec.convert(
        {"side": "left", "name": "Polar Sense B5", "mag": {"sample_rate_hz": 50, "enabled": False}}, PolarDeviceConfig
    )
    assert config.enabled_streams == (StreamKind.PPG, StreamKind.ACC, StreamKind.GYRO)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"side": "left"}, "needs an address or a name"),
        ({"side": "middle", "name": "x"}, r"Invalid enum value 'middle' - at `\$.side`"),
        ({"side": "left", "name": "x", "ppg": {"sample_rate_hz": 0}}, "sample_rate_hz must be > 0"),
        ({"side": "left", "name": "x", "min_mtu": 10}, "min_mtu must be >= 23"),
        ({"side": "left", "name": "x", "gap_ratio": 1.0}, "gap_ratio must be > 1"),
    ],
)
def test_bad_settings_are_refused_with_the_field_named(data: dict, message: str) -> None:
    with pytest.raises(msgspec.ValidationError, match=message):
        msgspec.convert(data, PolarDeviceConfig)


def test_stream_config_refuses_non_positive_range() -> None:
    with pytest.raises(ValueError, match="range must be > 0"):
        StreamConfig(sample_rate_hz=52, range=0)


def test_bleak_transport_needs_an_address_or_name_and_refuses_io_before_connect() -> None:
    with pytest.raises(ValueError, match="address or an advertised name"):
        BleakTransport()
    with pytest.raises(ConnectionError, match="not connected"):
        BleakTransport(name="Polar Sense B5").has_characteristic("2a37")
