"""Encoder ↔ decoder round trips over random channels, widths 1–24 and multi-block frames."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.encode import delta_width, encode_delta_frame, encode_raw_frame, pack_deltas

T0 = 800_000_000_000_000_000  # a realistic device time (2025) in ns since 2000


def reference_unpack(packed: bytes, width: int, count: int) -> list[int]:
    """REFERENCE.md's formula, literally: v = block as LE int; delta j = (v >> jW) & (2^W − 1), sign-extended."""
    v = int.from_bytes(packed, "little")
    out = []
    for j in range(count):
        d = (v >> (j * width)) & ((1 << width) - 1)
        out.append(d - (1 << width) if d >> (width - 1) else d)
    return out


@st.composite
def delta_frames(draw: st.DrawFn) -> tuple[int, int, list[tuple[int, int]], np.ndarray]:
    channels = draw(st.integers(1, 4))
    reference_bits = draw(st.sampled_from([16, 24]))
    ref_limit = 1 << (reference_bits - 1)
    reference = draw(st.lists(st.integers(-ref_limit, ref_limit - 1), min_size=channels, max_size=channels))
    layout, blocks = [], []
    for _ in range(draw(st.integers(0, 4))):
        width = draw(st.integers(1, 24))
        count = draw(st.integers(0, 20))
        limit = 1 << (width - 1)
        values = draw(st.lists(st.integers(-limit, limit - 1), min_size=count * channels, max_size=count * channels))
        layout.append((width, count))
        blocks.append(np.array(values, dtype=np.int64).reshape(count, channels))
    deltas = np.concatenate(blocks) if blocks else np.zeros((0, channels), dtype=np.int64)
    samples = np.vstack([np.array(reference, dtype=np.int64), deltas]).cumsum(axis=0)
    return channels, reference_bits, layout, samples


@settings(max_examples=300, deadline=None)
@given(delta_frames())
def test_delta_frame_round_trip_with_explicit_blocks(case: tuple[int, int, list[tuple[int, int]], np.ndarray]) -> None:
    channels, reference_bits, layout, samples = case
    data = encode_delta_frame(1, T0, samples, frame_type=0, reference_bits=reference_bits, block_layout=layout)
    decoded = pmd.decode_delta_samples(data[10:], channels, reference_bits)
    np.testing.assert_array_equal(decoded, samples)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 24), st.data())
def test_unpack_matches_reference_formula_and_pack_inverts_it(width: int, data: st.DataObject) -> None:
    limit = 1 << (width - 1)
    deltas = data.draw(st.lists(st.integers(-limit, limit - 1), max_size=64))
    packed = pack_deltas(deltas, width)
    assert len(packed) == (width * len(deltas) + 7) // 8
    assert reference_unpack(packed, width, len(deltas)) == deltas
    assert pmd.unpack_deltas(packed, width, len(deltas)).tolist() == deltas


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 120), st.integers(0, 2**31), st.sampled_from([(1, 0, 4, 24), (2, 1, 3, 16), (6, 1, 4, 16)]))
def test_verity_frames_round_trip_through_decode_data_frame(
    n: int, seed: int, stream: tuple[int, int, int, int]
) -> None:
    measurement, frame_type, channels, bits = stream
    rng = np.random.default_rng(seed)
    samples = rng.integers(-2000, 2000, size=(1, channels)) + rng.integers(-300, 300, size=(n, channels)).cumsum(0)
    data = encode_delta_frame(measurement, T0, samples, frame_type=frame_type, reference_bits=bits)
    frame = pmd.decode_data_frame(data, previous_timestamp_ns=T0 - 1_000_000_000)
    expected = samples if measurement != 6 else samples.astype(np.float64)
    if measurement == 6:  # MAG type 1: mG → G, 4th channel unchanged
        expected[:, :3] = (samples[:, :3].astype(np.float32) / np.float32(1000)).astype(np.float64)
    np.testing.assert_array_equal(frame.samples, expected)
    assert frame.timestamps_ns[-1] == T0
    assert np.all(np.diff(frame.timestamps_ns) > 0)


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 40), st.sampled_from([8, 16, 24]), st.integers(0, 2**31))
def test_raw_frame_round_trip(n: int, bits: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    limit = 1 << (bits - 1)
    samples = rng.integers(-limit, limit, size=(n, 3))
    frame_type = {8: 0, 16: 1, 24: 2}[bits]
    data = encode_raw_frame(2, T0, samples, frame_type=frame_type, value_bits=bits)
    frame = pmd.decode_data_frame(data, sample_rate_hz=52)
    np.testing.assert_array_equal(frame.samples, samples)


def test_default_layout_splits_long_frames_into_255_sample_blocks() -> None:
    samples = np.arange(600 * 3, dtype=np.int64).reshape(600, 3)
    data = encode_delta_frame(2, T0, samples, frame_type=1, reference_bits=16)
    content = data[10:]
    assert (content[6], content[7]) == (delta_width(np.diff(samples, axis=0)), 255)
    np.testing.assert_array_equal(pmd.decode_delta_samples(content, 3, 16), samples)


def test_msb_first_reading_would_give_other_deltas() -> None:
    """The bug the REFERENCE warns about: with W = 10, MSB-first and LSB-first disagree."""
    packed = pack_deltas([178, -68, -178, 68], 10)
    msb_first = [int(bin(int.from_bytes(packed, "big"))[2:].zfill(40)[i * 10 : i * 10 + 10], 2) for i in range(4)]
    assert pmd.unpack_deltas(packed, 10, 4).tolist() == [178, -68, -178, 68]
    assert msb_first != [d & 0x3FF for d in [178, -68, -178, 68]]
