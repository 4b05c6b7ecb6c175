"""LD6002 frame parsing: the REFERENCE's example frames, splits, resync after garbage, lengths, fuzzing."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.sensor_hub.radar.ld6002 import (
    TYPE_BREATH_RATE,
    TYPE_DISTANCE,
    TYPE_HEART_RATE,
    TYPE_PHASES,
    Ld6002Parser,
    RadarReading,
    encode_frame,
    encode_reading,
)

BREATH = bytes.fromhex("01 00 00 00 04 0A 14 E4 66 66 A2 41 1C")
HEART = bytes.fromhex("01 00 00 00 04 0A 15 E5 00 00 90 42 2D")
DISTANCE = bytes.fromhex("01 00 00 00 08 0A 16 EA 01 00 00 00 00 00 36 42 8A")
PHASES = encode_frame(TYPE_PHASES, struct.pack("<3f", 0.5, -0.25, 0.125), frame_id=7)


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_reference_example_frames_decode() -> None:
    readings = Ld6002Parser().feed(BREATH + HEART + DISTANCE)
    assert readings == [
        RadarReading("breath_rate", f32(20.3)),
        RadarReading("heart_rate", 72.0),
        RadarReading("distance", 45.5),
    ]


def test_encoder_reproduces_reference_frames_byte_exact() -> None:
    assert encode_reading(RadarReading("breath_rate", 20.3)) == BREATH
    assert encode_reading(RadarReading("heart_rate", 72.0)) == HEART
    assert encode_reading(RadarReading("distance", 45.5)) == DISTANCE


def test_phases_and_presence_and_invalid_distance() -> None:
    invalid = encode_frame(TYPE_DISTANCE, struct.pack("<If", 0, 45.5))
    presence = encode_reading(RadarReading("presence", 1.0))
    readings = Ld6002Parser().feed(PHASES + invalid + presence)
    assert readings == [
        RadarReading("phases", (0.5, -0.25, 0.125)),
        RadarReading("distance", None),
        RadarReading("presence", 1.0),
    ]
    assert not readings[1].has_reading and readings[0].has_reading


def test_zero_rate_means_no_reading() -> None:
    (reading,) = Ld6002Parser().feed(encode_reading(RadarReading("breath_rate", 0.0)))
    assert reading.value == 0.0 and not reading.has_reading


def test_a_nan_or_infinite_value_with_good_checksums_is_no_reading_and_counted() -> None:
    nan, inf = float("nan"), float("inf")
    frames = (
        encode_frame(TYPE_BREATH_RATE, struct.pack("<f", nan))
        + encode_frame(TYPE_HEART_RATE, struct.pack("<f", inf))
        + encode_frame(TYPE_DISTANCE, struct.pack("<If", 1, nan))
        + encode_frame(TYPE_PHASES, struct.pack("<3f", 0.5, nan, 0.1))
        + HEART
    )
    parser = Ld6002Parser()
    readings = parser.feed(frames)
    assert readings == [
        RadarReading("breath_rate", 0.0),
        RadarReading("heart_rate", 0.0),
        RadarReading("distance", None),
        RadarReading("heart_rate", 72.0),
    ]  # the phases frame has no "no reading" value: dropped
    assert [r.has_reading for r in readings] == [False, False, False, True]
    assert parser.counters.nonfinite_values == 4 and parser.counters.frames == 5


@pytest.mark.parametrize("chunk", [1, 2, 3, 5, 7, 13])
def test_frames_split_across_reads_decode_once(chunk: int) -> None:
    stream = BREATH + PHASES + HEART + DISTANCE
    parser = Ld6002Parser()
    readings = []
    for i in range(0, len(stream), chunk):
        readings += parser.feed(stream[i : i + chunk])
    assert [r.kind for r in readings] == ["breath_rate", "phases", "heart_rate", "distance"]
    assert parser.discarded_bytes == 0 and parser.checksum_failures == 0


def test_resynchronizes_after_garbage_and_counts_discarded_bytes() -> None:
    parser = Ld6002Parser()
    garbage = b"\xff\x00\x13\x37"
    readings = parser.feed(garbage + BREATH + b"\x55\xaa" + HEART)
    assert [r.kind for r in readings] == ["breath_rate", "heart_rate"]
    assert parser.discarded_bytes == len(garbage) + 2


def test_bad_data_checksum_drops_the_frame_and_the_next_one_decodes() -> None:
    corrupted = bytearray(BREATH)
    corrupted[-1] ^= 0xFF
    parser = Ld6002Parser()
    assert parser.feed(bytes(corrupted) + HEART) == [RadarReading("heart_rate", 72.0)]
    assert parser.counters.data_checksum_failures == 1


def test_bad_header_checksum_is_counted() -> None:
    corrupted = bytearray(HEART)
    corrupted[7] ^= 0x01
    parser = Ld6002Parser()
    assert parser.feed(bytes(corrupted) + BREATH) == [RadarReading("breath_rate", f32(20.3))]
    assert parser.counters.header_checksum_failures == 1


@pytest.mark.parametrize(("frame_type", "length"), [(TYPE_BREATH_RATE, 8), (TYPE_HEART_RATE, 3), (TYPE_PHASES, 4)])
def test_wrong_length_for_a_type_is_refused(frame_type: int, length: int) -> None:
    parser = Ld6002Parser()
    assert parser.feed(encode_frame(frame_type, bytes(length)) + HEART) == [RadarReading("heart_rate", 72.0)]
    assert parser.counters.length_errors == 1


def test_unknown_type_is_skipped_and_huge_length_is_treated_as_garbage() -> None:
    parser = Ld6002Parser()
    huge = bytearray(encode_frame(0x0101, b""))
    huge[3:5] = (60000).to_bytes(2, "big")
    huge[7] = ~(huge[0] ^ huge[1] ^ huge[2] ^ huge[3] ^ huge[4] ^ huge[5] ^ huge[6]) & 0xFF
    readings = parser.feed(encode_frame(0x0F0A, b"\x01\x02") + bytes(huge) + BREATH)
    assert readings == [RadarReading("breath_rate", f32(20.3))]
    assert parser.counters.other_types == 1 and parser.counters.length_errors == 1


def test_zero_length_frame_has_no_data_checksum() -> None:
    parser = Ld6002Parser()
    assert parser.feed(encode_frame(0x0200, b"") + HEART) == [RadarReading("heart_rate", 72.0)]
    assert parser.counters.frames == 2


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=200), st.integers(1, 32))
def test_random_bytes_never_raise_and_the_next_good_frame_decodes(garbage: bytes, chunk: int) -> None:
    parser = Ld6002Parser()
    stream = garbage + BREATH + HEART
    readings = []
    for i in range(0, len(stream), chunk):
        readings += parser.feed(stream[i : i + chunk])
    assert readings[-1] == RadarReading("heart_rate", 72.0)
    assert parser.buffered_bytes == 0


@settings(max_examples=400, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(BREATH + HEART) - 1), st.integers(0, 255)), min_size=1, max_size=4))
def test_mutated_frames_never_raise_and_a_following_frame_decodes(mutations: list[tuple[int, int]]) -> None:
    data = bytearray(BREATH + HEART)
    for pos, value in mutations:
        data[pos] = value
    parser = Ld6002Parser()
    readings = parser.feed(bytes(data)) + parser.feed(DISTANCE)
    assert readings[-1] == RadarReading("distance", 45.5)


def test_encoder_refuses_bad_readings() -> None:
    with pytest.raises(ValueError, match="finite"):
        encode_reading(RadarReading("heart_rate", float("nan")))
    with pytest.raises(ValueError, match="unknown LD6002 reading kind"):
        encode_reading(RadarReading("temperature", 1.0))  # type: ignore[arg-type]
