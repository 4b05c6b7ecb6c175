"""Control-point builders, indication parsing, settings choice and the Heart Rate Measurement."""

from __future__ import annotations

import pytest

from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.config import StreamConfig
from services.sensor_hub.polar.encode import (
    encode_control_point_response,
    encode_features,
    encode_heart_rate_measurement,
    encode_measurement_stopped,
)
from services.sensor_hub.polar.session import SettingsError, select_settings

VERITY_ACC = pmd.MeasurementSettings(sample_rates_hz=(52,), resolutions_bits=(16,), ranges=(8,), channels=(3,))


@pytest.mark.parametrize(
    ("status", "name"),
    [
        (0, "0 (success)"),
        (1, "1 (invalid op code)"),
        (2, "2 (invalid measurement type)"),
        (3, "3 (not supported)"),
        (4, "4 (invalid length)"),
        (5, "5 (invalid parameter)"),
        (6, "6 (already in state)"),
        (7, "7 (invalid resolution)"),
        (8, "8 (invalid sample rate)"),
        (9, "9 (invalid range)"),
        (10, "10 (invalid mtu)"),
        (11, "11 (invalid number of channels)"),
        (12, "12 (invalid state)"),
        (13, "13 (device in charger)"),
        (14, "14 (disk full)"),
        (99, "99 (unknown status)"),
    ],
)
def test_every_status_code_has_a_name(status: int, name: str) -> None:
    assert pmd.status_name(status) == name


def test_unsolicited_stop_indication_lists_stopped_measurements() -> None:
    indication = pmd.parse_control_point_indication(encode_measurement_stopped([1, 2]))
    assert indication == pmd.MeasurementStopped((1, 2))


def test_more_continuation_appends_parameters_from_byte_five() -> None:
    first = pmd.parse_control_point_indication(encode_control_point_response(1, 1, 0, b"\x00\x01\x37", more=True))
    last = pmd.parse_control_point_indication(encode_control_point_response(1, 1, 0, b"\x00\x04\x01\x04"))
    assert first.more and not last.more
    whole = first.continued_by(last)
    assert not whole.more
    assert pmd.parse_settings(whole.parameters) == pmd.MeasurementSettings(sample_rates_hz=(55,), channels=(4,))


def test_error_response_drops_parameters_and_more_flag() -> None:
    response = pmd.parse_control_point_indication(encode_control_point_response(2, 6, 8, b"\x05", more=True))
    assert (response.ok, response.more, response.parameters) == (False, False, b"")
    assert response.status_name == "8 (invalid sample rate)"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"", "empty"),
        (b"\xf0\x01\x02", "too short: 3 bytes"),
        (b"\x42\x00", "0x42"),
    ],
)
def test_bad_indications_name_the_problem(data: bytes, message: str) -> None:
    with pytest.raises(pmd.PmdDecodeError, match=message):
        pmd.parse_control_point_indication(data)


@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        (b"\x09\x01\x00", "unknown PMD setting type 9 at byte 0"),
        (b"\x00\x02\x34\x00", "SAMPLE_RATE needs 2 × 2 bytes"),
        (b"\x00\x01\x34\x00\x01", "lacks its count"),
    ],
)
def test_bad_settings_name_the_problem(parameters: bytes, message: str) -> None:
    with pytest.raises(pmd.PmdDecodeError, match=message):
        pmd.parse_settings(parameters)


def test_settings_round_trip_with_factor_and_security() -> None:
    offered = {
        pmd.SettingType.SAMPLE_RATE: (26, 52, 104),
        pmd.SettingType.RANGE_MILLIUNIT: (250000,),
        pmd.SettingType.FACTOR: (0.5,),
        pmd.SettingType.SECURITY: (bytes(range(16)),),
    }
    settings = pmd.parse_settings(pmd.encode_settings(offered))
    assert settings.sample_rates_hz == (26, 52, 104)
    assert settings.range_milliunits == (250000,)
    assert settings.factor == 0.5
    assert settings.security == bytes(range(16))


def test_start_request_refuses_factor_and_out_of_range_values() -> None:
    with pytest.raises(ValueError, match="FACTOR"):
        pmd.start_request(2, {pmd.SettingType.FACTOR: 1})
    with pytest.raises(ValueError, match="CHANNELS must be an integer in 0..255"):
        pmd.start_request(2, {pmd.SettingType.CHANNELS: 256})
    with pytest.raises(ValueError, match="measurement type"):
        pmd.get_settings_request(64)


def test_feature_encoding_round_trips_including_sdk_mode() -> None:
    kinds = {pmd.MeasurementType.PPG, pmd.MeasurementType.MAG, pmd.MeasurementType.SDK_MODE}
    assert pmd.parse_features(encode_features(kinds)) == kinds
    with pytest.raises(pmd.PmdDecodeError, match="0x0F"):
        pmd.parse_features(b"\xf0\x6e")


def test_select_settings_reproduces_the_verity_acc_start() -> None:
    selected = select_settings(pmd.StreamKind.ACC, VERITY_ACC, StreamConfig(sample_rate_hz=52, range=8))
    assert pmd.start_request(2, selected).hex() == "0202000134000101100002010800040103"


def test_select_settings_takes_largest_range_when_none_configured() -> None:
    offered = pmd.MeasurementSettings(sample_rates_hz=(52,), ranges=(250, 500, 2000))
    selected = select_settings(pmd.StreamKind.GYRO, offered, StreamConfig(sample_rate_hz=52))
    assert selected[pmd.SettingType.RANGE] == 2000


def test_select_settings_refuses_unoffered_rate_and_range() -> None:
    with pytest.raises(SettingsError, match=r"ACC 104 Hz is not offered \(device offers \[52\] Hz\)"):
        select_settings(pmd.StreamKind.ACC, VERITY_ACC, StreamConfig(sample_rate_hz=104))
    with pytest.raises(SettingsError, match="range 16 is not offered"):
        select_settings(pmd.StreamKind.ACC, VERITY_ACC, StreamConfig(sample_rate_hz=52, range=16))
    with pytest.raises(SettingsError, match="offers no range"):
        select_settings(
            pmd.StreamKind.PPG, pmd.MeasurementSettings(sample_rates_hz=(55,)), StreamConfig(sample_rate_hz=55, range=2)
        )


def test_heart_rate_uint8_with_contact_and_rr() -> None:
    measurement = pmd.parse_heart_rate_measurement(bytes.fromhex("16 48 00 04 00 02".replace(" ", "")))
    assert measurement.bpm == 0x48
    assert measurement.contact_supported and measurement.contact_detected
    assert measurement.energy_expended_kj is None
    assert measurement.rr_intervals_ms == (1000.0, 500.0)


def test_heart_rate_uint16_with_energy_and_no_contact_support() -> None:
    measurement = pmd.parse_heart_rate_measurement(bytes([0x09, 0x2C, 0x01, 0x10, 0x00]))
    assert (measurement.bpm, measurement.energy_expended_kj) == (300, 16)
    assert measurement.contact_detected is None and not measurement.contact_supported


def test_heart_rate_encoder_round_trips() -> None:
    data = encode_heart_rate_measurement(61, rr_intervals_ms=(984.375,), contact_detected=False)
    measurement = pmd.parse_heart_rate_measurement(data)
    assert (measurement.bpm, measurement.contact_detected, measurement.rr_intervals_ms) == (61, False, (984.375,))


@pytest.mark.parametrize(
    ("data", "message"),
    [(b"\x00", "too short: 1 bytes"), (b"\x01\x48", "need >= 3"), (b"\x10\x48\x00", "odd length 1")],
)
def test_bad_heart_rate_values_name_the_problem(data: bytes, message: str) -> None:
    with pytest.raises(pmd.HeartRateDecodeError, match=message):
        pmd.parse_heart_rate_measurement(data)
