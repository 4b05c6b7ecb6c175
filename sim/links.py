"""The simulator's device links: what each sensor's radio or cable would carry, built with the real codecs.

A `PolarLink` frames a forearm's PPG/ACC/GYRO/MAG samples into PMD data frames (delta-compressed, the
Verity's frame types, SDK-style device timestamps on a device clock with its own offset) and the Heart Rate
service's measurement; a `RadarLink` turns radar reports into LD6002 TinyFrame bytes. The sensor hub's sim
devices decode these with the production decoders.
"""

from __future__ import annotations

import numpy as np

from common.messages import BleNotification, SerialBytes
from common.time import NS_PER_S, POLAR_EPOCH_OFFSET_NS
from services.sensor_hub.devices import SIM_PMD_FACTORS
from services.sensor_hub.polar.encode import encode_delta_frame, encode_heart_rate_measurement
from services.sensor_hub.polar.protocol import HEART_RATE_MEASUREMENT_UUID, PMD_DATA_UUID, MeasurementType
from services.sensor_hub.radar.ld6002 import RadarReading, encode_reading
from sim.signals.radar import RadarReading as SimRadarReading

# The simulated Verity's scale factors, as its start responses would report them; the sensor hub's sim
# devices configure their decoders with the same table.
GYRO_LSB_DPS = SIM_PMD_FACTORS["gyro"]
# (measurement type, frame type, reference bits, samples per frame, scale from physical units to raw LSB)
FRAMING: dict[str, tuple[int, int, int, int, float]] = {
    "ppg": (MeasurementType.PPG, 0, 24, 12, 1.0),  # raw counts, 3 green + ambient
    "acc": (MeasurementType.ACC, 1, 16, 10, 1.0),  # delta type 1: already mG
    "gyro": (MeasurementType.GYRO, 0, 16, 10, 1.0 / GYRO_LSB_DPS),  # deg/s = raw · factor
    "mag": (MeasurementType.MAG, 1, 16, 10, 1000.0),  # delta type 1: mG (+ calibration status)
}


class PolarLink:
    """Buffers one sensor's samples and emits a PMD frame whenever a frame's worth has accumulated."""

    def __init__(self, device_id: str, device_offset_ns: int = -3 * NS_PER_S):
        self.device_id = device_id
        # host time → device time (ns since 2000); a real Verity's clock is off by seconds or more
        self._to_device = -POLAR_EPOCH_OFFSET_NS + device_offset_ns
        self._pending: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {k: ([], []) for k in FRAMING}

    def push(self, kind: str, t_ns: np.ndarray, values: np.ndarray) -> list[BleNotification]:
        """Adds samples (host-time stamps, physical units) and returns the frames that are now complete."""
        if len(t_ns) == 0:
            return []
        mtype, frame_type, ref_bits, per_frame, scale = FRAMING[kind]
        times, rows = self._pending[kind]
        # a real sensor saturates at its ADC range: ±2^(bits−1) − 1 (a jerk of the simulated hand can exceed it)
        limit = 2 ** (ref_bits - 1) - 1
        raw = np.clip(np.rint(np.asarray(values, np.float64) * scale), -limit, limit).astype(np.int64)
        if kind == "mag":  # type 1 carries a 4th channel: calibration status 3 = calibrated
            raw = np.column_stack([raw[:, :3], np.full(len(raw), 3)])
        times.append(np.asarray(t_ns, np.int64))
        rows.append(raw)
        all_t, all_rows = np.concatenate(times), np.concatenate(rows)
        out = []
        while len(all_t) >= per_frame:
            t_frame, r_frame = all_t[:per_frame], all_rows[:per_frame]
            all_t, all_rows = all_t[per_frame:], all_rows[per_frame:]
            data = encode_delta_frame(
                mtype, int(t_frame[-1]) + self._to_device, r_frame, frame_type=frame_type, reference_bits=ref_bits
            )
            out.append(
                BleNotification(
                    t_ns=int(t_frame[-1]), device_id=self.device_id, characteristic=PMD_DATA_UUID, data=data
                )
            )
        self._pending[kind] = ([all_t], [all_rows]) if len(all_t) else ([], [])
        return out

    def disconnect(self) -> None:
        """The BLE link dropped: the samples of frames not yet sent are lost with it."""
        self._pending = {k: ([], []) for k in FRAMING}

    def heart_rate(self, t_ns: int, bpm: float, beat_times_ns: list[int]) -> BleNotification:
        """A Heart Rate Measurement with the RR intervals of the beats since the last one."""
        rr = [float(v) / 1e6 for v in np.diff(beat_times_ns)] if len(beat_times_ns) > 1 else []
        data = encode_heart_rate_measurement(round(bpm), rr_intervals_ms=rr, contact_detected=True)
        return BleNotification(
            t_ns=t_ns, device_id=self.device_id, characteristic=HEART_RATE_MEASUREMENT_UUID, data=data
        )


_WIRE_KIND = {"breath": "breath_rate", "heart": "heart_rate", "distance": "distance", "presence": "presence"}


class RadarLink:
    """LD6002 reports as the UART bytes the radar would send."""

    def __init__(self, device_id: str = "ld6002"):
        self.device_id = device_id
        self._frame_id = 0

    def encode(self, t_ns: int, readings: list[SimRadarReading]) -> SerialBytes | None:
        chunks = []
        for r in readings:
            value: float | None = r.value
            if r.kind == "distance" and not r.valid:
                value = None
            self._frame_id = (self._frame_id + 1) & 0xFFFF
            kind = _WIRE_KIND[r.kind]
            chunks.append(encode_reading(RadarReading(kind, value), frame_id=self._frame_id))  # type: ignore[arg-type]
        if not chunks:
            return None
        return SerialBytes(t_ns=t_ns, device_id=self.device_id, data=b"".join(chunks))
