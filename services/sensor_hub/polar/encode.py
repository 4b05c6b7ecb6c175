"""PMD encoders: the exact bytes a Polar device sends, for the simulator and the protocol-level fakes.

The inverse of the decoder: data frames (raw or delta-compressed, LSB-first bit packing), control-point
responses and stop indications, the feature read, and the BLE Heart Rate Measurement.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence

import numpy as np

from services.sensor_hub.polar.control import (
    FEATURES_CODE,
    RESPONSE_CODE,
    STOPPED_INDICATION_CODE,
)
from services.sensor_hub.polar.delta import MAX_DELTA_BITS
from services.sensor_hub.polar.heart_rate import RR_UNITS_PER_S
from services.sensor_hub.polar.protocol import DELTA_FRAME_BIT, MeasurementType

_HEADER = struct.Struct("<BQB")
MAX_BLOCK_SAMPLES = 255  # the block's sample count is one byte


def encode_frame_header(measurement_type: int, timestamp_ns: int, frame_type: int, *, compressed: bool) -> bytes:
    """Type byte, uint64 LE time of the last sample (ns since 2000-01-01), frame-type byte."""
    if not 0 <= timestamp_ns < 2**64:
        raise ValueError(f"PMD timestamp must fit uint64, got {timestamp_ns}")
    if not 0 <= frame_type <= 0x7F:
        raise ValueError(f"PMD frame type must be in 0..127, got {frame_type}")
    return _HEADER.pack(measurement_type, timestamp_ns, frame_type | (DELTA_FRAME_BIT if compressed else 0))


def encode_raw_frame(
    measurement_type: int, timestamp_ns: int, samples: np.ndarray, *, frame_type: int, value_bits: int
) -> bytes:
    """A raw frame: each sample's channels as signed little-endian values of ⌈bits/8⌉ bytes."""
    rows = _integer_rows(samples)
    width = (value_bits + 7) // 8
    body = b"".join(_signed_le(int(v), width) for v in rows.ravel())
    return encode_frame_header(measurement_type, timestamp_ns, frame_type, compressed=False) + body


def encode_delta_frame(
    measurement_type: int,
    timestamp_ns: int,
    samples: np.ndarray,
    *,
    frame_type: int,
    reference_bits: int,
    block_layout: Sequence[tuple[int, int]] | None = None,
) -> bytes:
    """A delta-compressed frame: reference sample, then blocks of (W bits, N samples, packed deltas).

    `block_layout` lists (W, N) per block (ΣN = samples − 1); by default the deltas go into blocks of at
    most 255 samples, each with the smallest width that holds its deltas.
    """
    rows = _integer_rows(samples)
    deltas = np.diff(rows, axis=0)
    layout = _default_layout(deltas) if block_layout is None else list(block_layout)
    if sum(count for _, count in layout) != len(deltas):
        raise ValueError(f"block layout covers {sum(c for _, c in layout)} deltas, frame has {len(deltas)}")
    width = (reference_bits + 7) // 8
    out = bytearray(encode_frame_header(measurement_type, timestamp_ns, frame_type, compressed=True))
    out += b"".join(_signed_le(int(v), width) for v in rows[0])
    start = 0
    for bits, count in layout:
        block = deltas[start : start + count]
        out += bytes((bits, count)) + pack_deltas(block.ravel(), bits)
        start += count
    return bytes(out)


def pack_deltas(deltas: Iterable[int], width_bits: int) -> bytes:
    """LSB-first packing: delta j occupies bits j·W … j·W+W−1 of the block read as a little-endian integer."""
    if not 1 <= width_bits <= MAX_DELTA_BITS:
        raise ValueError(f"delta width must be in 1..{MAX_DELTA_BITS} bits, got {width_bits}")
    values = np.asarray(deltas if isinstance(deltas, np.ndarray) else list(deltas), dtype=np.int64).ravel()
    low, high = -(1 << (width_bits - 1)), (1 << (width_bits - 1)) - 1
    outside = (values < low) | (values > high)
    if outside.any():
        raise ValueError(f"delta {int(values[np.argmax(outside)])} does not fit {width_bits} signed bits")
    # each delta's W low bits (two's complement), least significant first, one after another
    bits = (values[:, np.newaxis] >> np.arange(width_bits)) & 1
    return np.packbits(bits.astype(np.uint8).ravel(), bitorder="little").tobytes()


def delta_width(deltas: np.ndarray) -> int:
    """The fewest two's-complement bits that hold every delta (at least 1)."""
    if deltas.size == 0:
        return 1
    return max(_signed_bits(int(deltas.min())), _signed_bits(int(deltas.max())))


def _signed_bits(value: int) -> int:
    return (value if value >= 0 else ~value).bit_length() + 1


def _default_layout(deltas: np.ndarray) -> list[tuple[int, int]]:
    layout = []
    for start in range(0, len(deltas), MAX_BLOCK_SAMPLES):
        block = deltas[start : start + MAX_BLOCK_SAMPLES]
        layout.append((delta_width(block), len(block)))
    return layout


def _integer_rows(samples: np.ndarray) -> np.ndarray:
    rows = np.asarray(samples)
    if rows.ndim != 2 or rows.shape[0] < 1 or rows.shape[1] < 1:
        raise ValueError(f"samples must be a non-empty (n, channels) array, got shape {rows.shape}")
    if not np.issubdtype(rows.dtype, np.integer):
        raise ValueError(f"samples must be integers in the frame's raw units, got dtype {rows.dtype}")
    return rows.astype(np.int64)


def _signed_le(value: int, width: int) -> bytes:
    return value.to_bytes(width, "little", signed=True)


def encode_control_point_response(
    op_code: int, measurement_type: int, status: int = 0, parameters: bytes = b"", *, more: bool = False
) -> bytes:
    """`F0 op type status more params…`."""
    return bytes((RESPONSE_CODE, op_code, measurement_type, status, int(more))) + parameters


def encode_measurement_stopped(measurement_types: Iterable[int]) -> bytes:
    """The unsolicited `01 t…` indication the device sends when it stops measurements by itself."""
    return bytes((STOPPED_INDICATION_CODE, *measurement_types))


_FEATURE_POSITIONS = {
    MeasurementType.ECG: (1, 0),
    MeasurementType.PPG: (1, 1),
    MeasurementType.ACC: (1, 2),
    MeasurementType.PPI: (1, 3),
    MeasurementType.GYRO: (1, 5),
    MeasurementType.MAG: (1, 6),
    MeasurementType.SKIN_TEMP: (1, 7),
    MeasurementType.SDK_MODE: (2, 1),
}


def encode_features(measurement_types: Iterable[MeasurementType]) -> bytes:
    """The control point's read value `0F b1 b2`."""
    out = bytearray((FEATURES_CODE, 0, 0))
    for kind in measurement_types:
        index, bit = _FEATURE_POSITIONS[kind]
        out[index] |= 1 << bit
    return bytes(out)


def encode_heart_rate_measurement(
    bpm: int,
    *,
    rr_intervals_ms: Sequence[float] = (),
    contact_detected: bool | None = None,
    energy_expended_kj: int | None = None,
) -> bytes:
    """A BLE SIG Heart Rate Measurement value (uint16 HR when bpm > 255; RR in 1/1024 s)."""
    flags = 0x01 if bpm > 255 else 0
    if contact_detected is not None:
        flags |= 0x04 | (0x02 if contact_detected else 0)
    if energy_expended_kj is not None:
        flags |= 0x08
    if rr_intervals_ms:
        flags |= 0x10
    out = bytearray((flags,)) + bpm.to_bytes(2 if bpm > 255 else 1, "little")
    if energy_expended_kj is not None:
        out += energy_expended_kj.to_bytes(2, "little")
    for rr in rr_intervals_ms:
        out += round(rr * RR_UNITS_PER_S / 1000.0).to_bytes(2, "little")
    return bytes(out)
