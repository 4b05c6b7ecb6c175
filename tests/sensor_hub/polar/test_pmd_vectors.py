"""Every vector in shared/testdata/polar_pmd_vectors.json, decoded with its context."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from services.sensor_hub.polar import pmd

VECTORS = json.loads((Path("/work/shared/testdata/polar_pmd_vectors.json")).read_text())
DATA = {v["id"]: v for v in VECTORS["data_vectors"]}
CONTROL = {v["id"]: v for v in VECTORS["control_point_vectors"]}


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def decode(vector_id: str) -> pmd.PmdFrame:
    vector = DATA[vector_id]
    context = vector["context"]
    return pmd.decode_data_frame(
        bytes.fromhex(vector["frame_hex"]),
        factor=context["factor"],
        previous_timestamp_ns=context["previous_frame_timestamp_ns"],
        sample_rate_hz=context.get("sample_rate_hz") or None,
    )


@pytest.mark.parametrize("vector_id", sorted(DATA))
def test_header_fields_match_vector(vector_id: str) -> None:
    vector = DATA[vector_id]
    frame = decode(vector_id)
    assert frame.measurement_type == vector["measurement_type"]
    assert frame.frame_type == int(vector["frame_type_byte"], 16) & 0x7F
    assert frame.compressed is vector["compressed"]
    assert frame.timestamp_ns == vector["timestamp_ns"]
    assert frame.timestamps_ns.dtype == np.int64
    assert frame.timestamps_ns[-1] == vector["timestamp_ns"]
    assert len(frame.timestamps_ns) == len(frame.samples)


def test_acc_raw_type1_decodes_all_samples_and_timestamps_from_rate() -> None:
    vector = DATA["acc_raw_type1"]
    frame = decode("acc_raw_type1")
    assert len(frame.samples) == vector["asserted_by_test"]["sample_count"]
    assert frame.samples[:2].tolist() == vector["asserted_by_test"]["samples_mG_first2"]
    assert frame.samples.tolist() == vector["derived_by_sdk_algorithm"]["all_samples_mG"]
    assert frame.timestamps_ns.tolist() == vector["derived_by_sdk_algorithm"]["timestamps_ns"]


def test_acc_delta_type1_rounds_half_timestamp_to_even() -> None:
    vector = DATA["acc_delta_type1_small"]
    frame = decode("acc_delta_type1_small")
    assert frame.samples.tolist() == vector["asserted_by_test"]["samples_mG"]
    assert frame.timestamps_ns.tolist() == vector["asserted_by_test"]["timestamps_ns"]


def test_acc_delta_type0_integrates_raw_and_scales_to_milli_g_in_float32() -> None:
    vector = DATA["acc_delta_type0_verity_style"]
    content = bytes.fromhex(vector["frame_hex"])[10:]
    raw = pmd.decode_delta_samples(content, channels=3, reference_bits=16)
    expected_raw = vector["derived_by_sdk_algorithm"]["all_raw_samples"]
    assert raw.tolist() == expected_raw
    assert raw[0].tolist() == vector["asserted_by_test"]["raw_sample0"]
    assert raw[1].tolist() == vector["asserted_by_test"]["raw_sample1"]

    frame = decode("acc_delta_type0_verity_style")
    milli_factor = f32(f32(vector["context"]["factor"]) * 1000)
    expected_mg = [[int(f32(f32(v) * milli_factor)) for v in row] for row in expected_raw]
    assert frame.samples.tolist() == expected_mg
    assert len(frame.samples) == vector["asserted_by_test"]["sample_count"]
    assert frame.timestamps_ns[0] == vector["derived_by_sdk_algorithm"]["first_sample_timestamp_ns"]
    assert frame.timestamps_ns[0] == round(100 + (2_000_000_000 - 100) / 57)


def test_ppg_raw_type0_keeps_signed_24_bit_counts() -> None:
    vector = DATA["ppg_raw_type0"]
    frame = decode("ppg_raw_type0")
    expected = [s["ppg"] + [s["ambient"]] for s in vector["asserted_by_test"]["samples"]]
    assert frame.samples.tolist() == expected
    assert frame.timestamps_ns.tolist() == vector["derived_by_sdk_algorithm"]["timestamps_ns"]


def test_ppg_delta_type0_unpacks_lsb_first() -> None:
    vector = DATA["ppg_delta_type0_verity"]
    asserted = vector["asserted_by_test"]
    frame = decode("ppg_delta_type0_verity")
    assert len(frame.samples) == asserted["sample_count"]
    assert frame.samples[0].tolist() == asserted["sample0"]
    assert frame.samples[1].tolist() == asserted["sample1"]
    assert (frame.samples[1] - frame.samples[0]).tolist() == asserted["deltas_sample1"]
    assert frame.samples.tolist() == vector["derived_by_sdk_algorithm"]["all_samples"]
    assert frame.timestamps_ns.tolist() == vector["derived_by_sdk_algorithm"]["timestamps_ns"]


def test_ppg_delta_layout_matches_vector_block() -> None:
    vector = DATA["ppg_delta_type0_verity"]
    content = bytes.fromhex(vector["frame_hex"])[10:]
    assert content[:12].hex() == vector["layout"]["reference_sample_hex"]
    block = vector["layout"]["blocks"][0]
    assert (content[12], content[13]) == (block["delta_bits"], block["sample_count"])


def test_gyro_delta_type0_keeps_last_timestamp_at_int64_max() -> None:
    vector = DATA["gyro_delta_type0_small"]
    frame = decode("gyro_delta_type0_small")
    assert frame.samples.tolist() == vector["asserted_by_test"]["samples"]
    assert frame.timestamps_ns[-1] == vector["asserted_by_test"]["last_sample_timestamp_ns"]


def test_mag_delta_type0_is_gauss_with_factor_one() -> None:
    vector = DATA["mag_delta_type0_small"]
    frame = decode("mag_delta_type0_small")
    assert frame.samples.tolist() == vector["asserted_by_test"]["samples"]
    assert frame.timestamps_ns[-1] == vector["asserted_by_test"]["last_sample_timestamp_ns"]


def test_mag_delta_type1_converts_milligauss_and_keeps_calibration_status() -> None:
    vector = DATA["mag_delta_type1_small"]
    frame = decode("mag_delta_type1_small")
    assert frame.samples.shape == (2, 4)
    np.testing.assert_allclose(frame.samples[:, :3], vector["asserted_by_test"]["samples_gauss"], atol=1e-6)
    assert frame.samples[:, 3].tolist() == vector["asserted_by_test"]["calibration_status"]


@pytest.mark.parametrize(
    ("vector_id", "width"), [("acc_delta_type1_small", 6), ("gyro_delta_type0_small", 3), ("mag_delta_type0_small", 6)]
)
def test_small_vectors_layout_and_packed_block(vector_id: str, width: int) -> None:
    vector = DATA[vector_id]
    content = bytes.fromhex(vector["frame_hex"])[10:]
    layout = vector["layout"]
    assert content[:6].hex() == layout["reference_sample_hex"]
    block = layout["blocks"][0]
    assert (content[6], content[7], content[8:].hex()) == (width, block["sample_count"], block["packed_hex"])


def test_truncated_pdf_frame_is_refused_but_its_first_deltas_decode() -> None:
    vector = CONTROL["acc_delta_frame_from_pdf"]
    decoded = vector["decoded"]
    prefix = bytes.fromhex(vector["frame_prefix_hex"])
    header = pmd.parse_frame_header(prefix)
    assert header.timestamp_ns == decoded["timestamp_ns"]
    assert header.compressed and header.frame_type == 0
    with pytest.raises(pmd.PmdDecodeError, match="needs 87 bytes"):
        pmd.decode_data_frame(prefix, previous_timestamp_ns=1)
    content = prefix[10:]
    reference = pmd.decode_delta_samples(content[:6], channels=3, reference_bits=16)[0]
    assert reference.tolist() == decoded["reference"]
    assert (content[6], content[7]) == (decoded["delta_bits"], decoded["sample_count"])
    deltas = pmd.unpack_deltas(content[8:], width_bits=8, count=6).reshape(2, 3)
    samples = reference + np.cumsum(deltas, axis=0)
    assert samples[0].tolist() == decoded["sample1"]
    assert samples[1].tolist() == decoded["sample2"]


def test_feature_read_of_verity() -> None:
    features = pmd.parse_features(bytes.fromhex(CONTROL["cp_feature_read_verity"]["read_value_hex"]))
    expected = {pmd.MeasurementType.PPG, pmd.MeasurementType.ACC, pmd.MeasurementType.PPI}
    assert features == expected | {pmd.MeasurementType.GYRO, pmd.MeasurementType.MAG}


def settings_as_dict(settings: pmd.MeasurementSettings) -> dict[str, list[int]]:
    fields = {
        "SAMPLE_RATE": settings.sample_rates_hz,
        "RESOLUTION": settings.resolutions_bits,
        "RANGE": settings.ranges,
        "CHANNELS": settings.channels,
    }
    return {name: list(values) for name, values in fields.items() if values}


@pytest.mark.parametrize("vector_id", ["cp_get_acc_settings_verity", "cp_get_acc_settings_h10"])
def test_get_settings_request_and_response(vector_id: str) -> None:
    vector = CONTROL[vector_id]
    assert pmd.get_settings_request(pmd.MeasurementType.ACC).hex() == vector["write_hex"]
    response = pmd.parse_control_point_indication(bytes.fromhex(vector["response_hex"]))
    assert isinstance(response, pmd.ControlPointResponse)
    assert (response.op_code, response.measurement_type, response.ok, response.more) == (1, 2, True, False)
    assert settings_as_dict(pmd.parse_settings(response.parameters)) == vector["decoded"]


def test_start_acc_verity_request_and_factor() -> None:
    vector = CONTROL["cp_start_acc_verity"]
    selected = {
        pmd.SettingType.SAMPLE_RATE: 52,
        pmd.SettingType.RESOLUTION: 16,
        pmd.SettingType.RANGE: 8,
        pmd.SettingType.CHANNELS: 3,
    }
    assert pmd.start_request(pmd.MeasurementType.ACC, selected).hex() == vector["write_hex"]
    response = pmd.parse_control_point_indication(bytes.fromhex(vector["response_hex"]))
    assert response.ok and not response.more
    settings = pmd.parse_settings(response.parameters)
    assert response.parameters[0] == vector["decoded"]["FACTOR_setting_type"]
    assert response.parameters[2:].hex() == vector["decoded"]["factor_float32_le_hex"]
    assert settings.factor == pytest.approx(vector["decoded"]["factor"], rel=1e-6)


def test_start_acc_h10_reserved_byte_means_factor_one() -> None:
    vector = CONTROL["cp_start_acc_h10"]
    write = bytes.fromhex(vector["write_hex"])
    # The H10 example lists RANGE first; ASA writes the same TLVs in ascending setting-type order.
    requested = pmd.parse_settings(write[2:])
    selected = {pmd.SettingType.SAMPLE_RATE: 200, pmd.SettingType.RESOLUTION: 16, pmd.SettingType.RANGE: 8}
    ours = pmd.start_request(pmd.MeasurementType.ACC, selected)
    assert ours[:2] == write[:2]
    assert pmd.parse_settings(ours[2:]) == requested
    assert ours[2:].hex() == "0001c8000101100002010800"
    response = pmd.parse_control_point_indication(bytes.fromhex(vector["response_hex"]))
    assert response.ok
    assert pmd.parse_settings(response.parameters).factor == 1.0


def test_stop_and_sdk_mode_requests_and_responses() -> None:
    stop = CONTROL["cp_stop_acc"]
    assert pmd.stop_request(pmd.MeasurementType.ACC).hex() == stop["write_hex"]
    assert pmd.parse_control_point_indication(bytes.fromhex(stop["response_hex"])).ok
    sdk = CONTROL["cp_sdk_mode"]
    assert pmd.sdk_mode_start_request().hex() == sdk["start_write_hex"]
    assert pmd.sdk_mode_stop_request().hex() == sdk["stop_write_hex"]
    for key, op in (("start_response_hex", 2), ("stop_response_hex", 3)):
        response = pmd.parse_control_point_indication(bytes.fromhex(sdk[key]))
        assert (response.op_code, response.measurement_type, response.ok) == (op, 9, True)


def test_response_parse_success_keeps_parameters() -> None:
    vector = CONTROL["cp_response_parse_success"]
    response = pmd.parse_control_point_indication(bytes.fromhex(vector["response_hex"]))
    decoded = vector["decoded"]
    assert (response.op_code, response.measurement_type, response.status) == (1, 2, 0)
    assert response.more is decoded["more"]
    assert response.parameters.hex() == decoded["parameters_hex"]


def test_response_parse_error_names_invalid_resolution() -> None:
    response = pmd.parse_control_point_indication(bytes.fromhex(CONTROL["cp_response_parse_error"]["response_hex"]))
    assert (response.op_code, response.measurement_type, response.status, response.more) == (1, 6, 7, False)
    assert response.parameters == b""
    assert not response.ok
    assert response.status_name == "7 (invalid resolution)"


def test_settings_tlv_with_four_ranges() -> None:
    vector = CONTROL["settings_tlv_parse"]
    settings = pmd.parse_settings(bytes.fromhex(vector["parameters_hex"]))
    assert settings_as_dict(settings) == vector["decoded"]
