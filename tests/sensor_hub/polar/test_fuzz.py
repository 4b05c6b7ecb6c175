"""Random and mutated bytes: the PMD parsers raise only their own decode errors, and always return."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.encode import encode_delta_frame

VECTORS = json.loads(Path("/work/shared/testdata/polar_pmd_vectors.json").read_text())
SEED_FRAMES = [bytes.fromhex(v["frame_hex"]) for v in VECTORS["data_vectors"]]
SEED_CP = [bytes.fromhex(v[key]) for v in VECTORS["control_point_vectors"] for key in v if key.endswith("response_hex")]
FUZZ = settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def mutated(draw: st.DrawFn, seeds: list[bytes]) -> bytes:
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "cut", "insert", "byte"]))
        pos = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "flip" and data:
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "cut":
            del data[pos:]
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=8))
        elif data:
            data[pos] = draw(st.integers(0, 255))
    return bytes(data)


def decode_or_refuse(data: bytes, **context: object) -> None:
    try:
        frame = pmd.decode_data_frame(data, **context)
    except pmd.PmdDecodeError as exc:
        assert str(exc)
        return
    assert len(frame.timestamps_ns) == len(frame.samples) >= 1
    assert frame.timestamps_ns.dtype == np.int64


CONTEXTS = st.fixed_dictionaries(
    {
        "factor": st.sampled_from([1.0, 0.000244, 0.5, 1000.0]),
        "previous_timestamp_ns": st.sampled_from([0, 100, 2**62, 2**63 - 2]),
        "sample_rate_hz": st.sampled_from([None, 52, 0.001]),
    }
)


@FUZZ
@given(st.binary(max_size=300), CONTEXTS)
def test_random_bytes_only_raise_pmd_decode_error(data: bytes, context: dict) -> None:
    decode_or_refuse(data, **context)


@FUZZ
@given(mutated(SEED_FRAMES), CONTEXTS)
def test_mutated_real_frames_only_raise_pmd_decode_error(data: bytes, context: dict) -> None:
    decode_or_refuse(data, **context)


@FUZZ
@given(st.sampled_from([1, 2, 5, 6]), st.sampled_from([0x00, 0x80, 0x81]), st.binary(max_size=400))
def test_random_content_behind_valid_headers_only_raises_pmd_decode_error(
    measurement: int, frame_type: int, content: bytes
) -> None:
    header = bytes([measurement]) + (10**18).to_bytes(8, "little") + bytes([frame_type])
    decode_or_refuse(header + content, previous_timestamp_ns=10**18 - 10**9)


@FUZZ
@given(st.one_of(st.binary(max_size=64), mutated(SEED_CP)))
def test_control_point_parsers_only_raise_pmd_decode_error(data: bytes) -> None:
    try:
        indication = pmd.parse_control_point_indication(data)
        if isinstance(indication, pmd.ControlPointResponse):
            pmd.parse_settings(indication.parameters)
    except pmd.PmdDecodeError:
        pass
    try:
        pmd.parse_features(data)
    except pmd.PmdDecodeError:
        pass


@FUZZ
@given(st.binary(max_size=32))
def test_heart_rate_parser_only_raises_its_decode_error(data: bytes) -> None:
    try:
        measurement = pmd.parse_heart_rate_measurement(data)
    except pmd.HeartRateDecodeError:
        return
    assert measurement.bpm >= 0


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"\x01" * 9, "too short: 9 bytes, need >= 10"),
        (b"\x04" + bytes(8) + b"\x80" + bytes(8), "unsupported PMD frame: type 4 delta frame type 0"),
        (b"\x01" + bytes(8) + b"\x85" + bytes(16), "PPG delta frame type 5"),
        (b"\x02" + bytes(8) + b"\x81" + bytes(5), "reference sample: 5 content bytes, need >= 6"),
        (b"\x02" + bytes(8) + b"\x81" + bytes(6) + b"\x08", "block header truncated"),
        (b"\x02" + bytes(8) + b"\x81" + bytes(6) + b"\x00\x01", "width 0 bits"),
        (b"\x02" + bytes(8) + b"\x81" + bytes(6) + b"\x21\x01" + bytes(20), "width 33 bits"),
        (b"\x02" + bytes(8) + b"\x01" + bytes(7), "not a positive multiple of the 6-byte sample"),
        (b"\x02" + b"\xff" * 8 + b"\x01" + bytes(6), "does not fit int64"),
    ],
)
def test_malformed_frames_name_the_problem(data: bytes, message: str) -> None:
    with pytest.raises(pmd.PmdDecodeError, match=message):
        pmd.decode_data_frame(data, previous_timestamp_ns=1)


@pytest.mark.parametrize("factor", [0.0, -1.0, float("nan"), float("inf"), 1e9])
def test_implausible_factor_is_refused(factor: float) -> None:
    frame = encode_delta_frame(2, 10**18, np.zeros((2, 3), dtype=np.int64), frame_type=1, reference_bits=16)
    with pytest.raises(pmd.PmdDecodeError, match="factor"):
        pmd.decode_data_frame(frame, factor=factor, previous_timestamp_ns=1)


def test_non_bytes_input_is_refused() -> None:
    with pytest.raises(pmd.PmdDecodeError, match="must be bytes"):
        pmd.decode_data_frame("02ff")  # type: ignore[arg-type]
