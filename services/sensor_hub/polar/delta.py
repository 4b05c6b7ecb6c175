"""PMD sample content: delta-compressed blocks (LSB-first bit packing) and raw little-endian values."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from services.sensor_hub.polar.protocol import PmdDecodeError

MAX_DELTA_BITS = 32  # the SDK unpacks deltas into 32-bit ints; wider blocks are not PMD


def unpack_deltas(packed: bytes, width_bits: int, count: int) -> np.ndarray:
    """`count` signed deltas of `width_bits` bits each from a packed block.

    LSB-first: with v = the block as a little-endian integer, delta j is (v >> j·W) & (2^W − 1),
    sign-extended from bit W−1 (REFERENCE.md §Polar, delta decoding).
    """
    if not 1 <= width_bits <= MAX_DELTA_BITS:
        raise PmdDecodeError(f"PMD delta width {width_bits} bits is outside 1..{MAX_DELTA_BITS}")
    if count < 0:
        raise PmdDecodeError(f"PMD delta count must be >= 0, got {count}")
    nbytes = (width_bits * count + 7) // 8
    if len(packed) < nbytes:
        raise PmdDecodeError(
            f"PMD delta block too short: {len(packed)} bytes, need {nbytes} for {count} × {width_bits} bits"
        )
    index, shift, word = _bit_layout(width_bits, count)
    buffer = np.zeros(nbytes + word.itemsize, dtype=np.uint8)
    buffer[:nbytes] = np.frombuffer(packed, dtype=np.uint8, count=nbytes)
    words = buffer[index].view(word).reshape(count)
    mask = word.type((1 << width_bits) - 1)
    values = ((words >> shift) & mask).astype(np.int64)
    sign = np.int64(1 << (width_bits - 1))
    return (values ^ sign) - sign


@lru_cache(maxsize=64)
def _bit_layout(width_bits: int, count: int) -> tuple[np.ndarray, np.ndarray, np.dtype]:
    """Byte indices and bit shifts that gather each delta into one machine word (cached per block shape)."""
    # A delta starts at bit offset 0..7 of its first byte, so it spans width + 7 bits at most.
    word = np.dtype("<u4") if width_bits + 7 <= 32 else np.dtype("<u8")
    bit = np.arange(count, dtype=np.int64) * width_bits
    index = ((bit >> 3)[:, None] + np.arange(word.itemsize)).astype(np.intp)
    shift = (bit & 7).astype(word)
    return index, shift, word


def decode_reference(content: bytes, channels: int, value_bits: int) -> np.ndarray:
    """The reference sample: `channels` signed little-endian values of ⌈bits/8⌉ bytes each."""
    width = (value_bits + 7) // 8
    need = channels * width
    if len(content) < need:
        raise PmdDecodeError(
            f"PMD delta frame too short for its reference sample: {len(content)} content bytes, need >= {need}"
        )
    return np.array(
        [int.from_bytes(content[c * width : (c + 1) * width], "little", signed=True) for c in range(channels)],
        dtype=np.int64,
    )


def decode_delta_samples(content: bytes, channels: int, reference_bits: int) -> np.ndarray:
    """Integrated samples (n, channels) int64 of a delta frame's content (the bytes after the 10-byte header).

    Reference sample, then blocks until the content ends: W (delta bits), N (samples), ⌈W·N·C/8⌉ bytes.
    """
    reference = decode_reference(content, channels, reference_bits)
    offset = channels * ((reference_bits + 7) // 8)
    blocks = []
    while offset < len(content):
        if len(content) - offset < 2:
            raise PmdDecodeError(f"PMD delta block header truncated at content byte {offset}")
        width_bits, count = content[offset], content[offset + 1]
        offset += 2
        nbytes = (width_bits * count * channels + 7) // 8
        if len(content) - offset < nbytes:
            raise PmdDecodeError(
                f"PMD delta block {len(blocks) + 1} ({count} samples × {width_bits} bits) needs {nbytes} bytes, "
                f"only {len(content) - offset} remain"
            )
        blocks.append(unpack_deltas(content[offset : offset + nbytes], width_bits, count * channels))
        offset += nbytes
    total = sum(block.size for block in blocks) // channels
    samples = np.empty((1 + total, channels), dtype=np.int64)
    samples[0] = reference
    if total:
        deltas = blocks[0] if len(blocks) == 1 else np.concatenate(blocks)
        samples[1:] = deltas.reshape(total, channels)
        samples.cumsum(axis=0, out=samples)
    return samples


def decode_raw_samples(content: bytes, channels: int, value_bits: int) -> np.ndarray:
    """Samples (n, channels) int64 of a raw frame: back-to-back signed little-endian values."""
    width = (value_bits + 7) // 8
    sample_size = channels * width
    if not content or len(content) % sample_size:
        raise PmdDecodeError(
            f"PMD raw frame content is {len(content)} bytes, not a positive multiple of the "
            f"{sample_size}-byte sample ({channels} channels × {width} bytes)"
        )
    raw = np.frombuffer(content, dtype=np.uint8).reshape(-1, channels, width).astype(np.int64)
    values = np.zeros(raw.shape[:2], dtype=np.int64)
    for byte in range(width):
        values |= raw[:, :, byte] << (8 * byte)
    sign = np.int64(1 << (8 * width - 1))
    return (values ^ sign) - sign
