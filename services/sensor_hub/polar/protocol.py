"""Polar Measurement Data (PMD) protocol constants shared by the decoder, the encoder and the client."""

from __future__ import annotations

from enum import IntEnum, StrEnum

# GATT layout (REFERENCE.md §Polar): the PMD UUIDs share the suffix -02E7-F387-1CAD-8ACD2D8DF0C8.
PMD_SERVICE_UUID = "fb005c80-02e7-f387-1cad-8acd2d8df0c8"
PMD_CONTROL_POINT_UUID = "fb005c81-02e7-f387-1cad-8acd2d8df0c8"
PMD_DATA_UUID = "fb005c82-02e7-f387-1cad-8acd2d8df0c8"
HEART_RATE_SERVICE_UUID = "0000180d-0000-1000-8000-00805f9b34fb"
HEART_RATE_MEASUREMENT_UUID = "00002a37-0000-1000-8000-00805f9b34fb"
BATTERY_LEVEL_UUID = "00002a19-0000-1000-8000-00805f9b34fb"

# A Verity PPG frame is ~229 bytes; ATT adds 3 bytes of header, so the MTU must be >= 232.
MIN_PPG_MTU = 232

FRAME_HEADER_LEN = 10
MEASUREMENT_TYPE_MASK = 0x3F
DELTA_FRAME_BIT = 0x80
FRAME_TYPE_MASK = 0x7F


class PmdDecodeError(ValueError):
    """Bytes from a Polar device that do not form a valid PMD message; the message names the problem."""


class MeasurementType(IntEnum):
    """PMD measurement type ids (type = byte & 0x3F)."""

    ECG = 0
    PPG = 1
    ACC = 2
    PPI = 3
    GYRO = 5
    MAG = 6
    SKIN_TEMP = 7
    SDK_MODE = 9


class StreamKind(StrEnum):
    """The four Verity streams ASA records, by the name used on the bus."""

    PPG = "ppg"
    ACC = "acc"
    GYRO = "gyro"
    MAG = "mag"

    @property
    def measurement_type(self) -> MeasurementType:
        return MeasurementType[self.name]

    @property
    def unit(self) -> str:
        return STREAM_UNITS[self]


KIND_BY_MEASUREMENT = {kind.measurement_type: kind for kind in StreamKind}

# Units of the decoded samples, as the SDK delivers them (MAG type 1 adds a calibration-status channel 0-3).
STREAM_UNITS = {StreamKind.PPG: "counts", StreamKind.ACC: "mG", StreamKind.GYRO: "deg/s", StreamKind.MAG: "G"}


def measurement_name(measurement_type: int) -> str:
    """'ACC' for 2, 'type 4' for an id the protocol does not name."""
    try:
        return MeasurementType(measurement_type).name
    except ValueError:
        return f"type {measurement_type}"
