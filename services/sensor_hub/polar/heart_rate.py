"""The standard BLE Heart Rate Measurement characteristic (0x2A37), which the Verity Sense also offers."""

from __future__ import annotations

from dataclasses import dataclass

_HR_UINT16 = 0x01
_CONTACT_DETECTED = 0x02
_CONTACT_SUPPORTED = 0x04
_ENERGY_PRESENT = 0x08
_RR_PRESENT = 0x10
RR_UNITS_PER_S = 1024  # RR intervals are sent in 1/1024 s


class HeartRateDecodeError(ValueError):
    """A Heart Rate Measurement value that does not follow the BLE SIG layout."""


@dataclass(frozen=True)
class HeartRateMeasurement:
    bpm: int
    contact_supported: bool
    contact_detected: bool | None  # None when the sensor does not support contact detection
    energy_expended_kj: int | None
    rr_intervals_ms: tuple[float, ...]


def parse_heart_rate_measurement(data: bytes) -> HeartRateMeasurement:
    """flags = b[0]: bit0 uint16 HR, bit1 contact, bit2 contact supported, bit3 energy, bit4 RR (1/1024 s)."""
    if len(data) < 2:
        raise HeartRateDecodeError(f"heart rate measurement too short: {len(data)} bytes, need >= 2")
    flags = data[0]
    hr_width = 2 if flags & _HR_UINT16 else 1
    offset = 1 + hr_width
    energy_width = 2 if flags & _ENERGY_PRESENT else 0
    if len(data) < offset + energy_width:
        raise HeartRateDecodeError(
            f"heart rate measurement too short: {len(data)} bytes, flags 0x{flags:02X} need >= {offset + energy_width}"
        )
    bpm = int.from_bytes(data[1:offset], "little")
    energy = int.from_bytes(data[offset : offset + energy_width], "little") if energy_width else None
    offset += energy_width
    rr_field = data[offset:] if flags & _RR_PRESENT else b""
    if len(rr_field) % 2:
        raise HeartRateDecodeError(f"heart rate RR field has odd length {len(rr_field)}; RR values are uint16")
    rr = tuple(
        int.from_bytes(rr_field[i : i + 2], "little") * 1000.0 / RR_UNITS_PER_S for i in range(0, len(rr_field), 2)
    )
    supported = bool(flags & _CONTACT_SUPPORTED)
    return HeartRateMeasurement(
        bpm=bpm,
        contact_supported=supported,
        contact_detected=bool(flags & _CONTACT_DETECTED) if supported else None,
        energy_expended_kj=energy,
        rr_intervals_ms=rr,
    )
