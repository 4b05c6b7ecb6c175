"""Sensor checks before the baseline: each Polar streaming at its rate with skin contact, the radar seeing the
participant in range, the face found by the estimator, and every arm pair aligned (master ≈ slave).

`SensorChecks` listens on the bus for a few seconds; `results(t)` gives one `CheckResult` per check, each
with a message that tells the experimenter what to do when it fails.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common import keys
from common.bus import Bus, Mode
from common.messages import ArmState, FaceToken, HeartRate, PpgBatch, RadarVitals

SIDES = ("left", "right")
PAIRS = ("left", "right")
RATE_TOLERANCE = 0.2  # ±20 % of the configured PPG rate
MIN_PERFUSION = 5e-4  # green AC/DC below this: no pulse reaches the sensor (off the skin)
RADAR_RANGE_M = (0.4, 1.5)  # LD6002 specification
ALIGN_RAD = 0.15  # the relay's alignment guard
MIN_FACE_SHARE = 0.5


@dataclass(frozen=True)
class CheckResult:
    name: str
    ok: bool
    message: str


class SensorChecks:
    """Collects what the checks need from `begin` on; `results` judges it."""

    def __init__(self, bus: Bus, site: str, operator: str, ppg_rate_hz: float = 55.0) -> None:
        self.ppg_rate_hz = ppg_rate_hz
        self._ppg: dict[str, list[PpgBatch]] = {s: [] for s in SIDES}
        self._contact: dict[str, list[bool]] = {s: [] for s in SIDES}
        self._radar: list[RadarVitals] = []
        self._face: list[bool] = []
        self._arms: dict[tuple[str, str], ArmState] = {}
        self._begin_ns = 0
        self._subs = [
            bus.subscribe(keys.ppg(site, "*"), PpgBatch, lambda k, m: self._ppg[m.side].append(m), mode=Mode.FIFO,
                          capacity=256),
            bus.subscribe(keys.heart_rate(site, "*"), HeartRate, self._on_hr, mode=Mode.FIFO, capacity=64),
            bus.subscribe(keys.radar(site), RadarVitals, lambda k, m: self._radar.append(m), mode=Mode.FIFO,
                          capacity=64),
            bus.subscribe(keys.face_token(site, operator), FaceToken, lambda k, m: self._face.append(m.available),
                          mode=Mode.FIFO, capacity=256),
            bus.subscribe(keys.arm_state(site, "*", "*"), ArmState,
                          lambda k, m: self._arms.__setitem__((m.pair, m.role), m), capacity=16),
        ]  # fmt: skip

    def _on_hr(self, _k: str, m: HeartRate) -> None:
        if m.contact is not None:
            self._contact[m.side].append(m.contact)

    def begin(self, t_ns: int) -> None:
        self._begin_ns = t_ns
        for v in (*self._ppg.values(), *self._contact.values(), self._radar, self._face):
            v.clear()

    def results(self, t_ns: int) -> list[CheckResult]:
        span_s = max((t_ns - self._begin_ns) / 1e9, 1e-9)
        out = [self._polar(side, span_s) for side in SIDES]
        out += [self._radar_check(), self._face_check()]
        out += [self._arm_check(pair) for pair in PAIRS]
        return out

    def close(self) -> None:
        for sub in self._subs:
            sub.close()
        self._subs = []

    def _polar(self, side: str, span_s: float) -> CheckResult:
        name = f"polar:{side}"
        batches = self._ppg[side]
        if not batches:
            return CheckResult(name, False, f"{name}: no PPG at all — is the band on the {side} forearm, charged and "
                                            "paired? (asa sensor_hub logs the BLE state)")  # fmt: skip
        rate = sum(len(b.samples) for b in batches) / span_s
        lo, hi = (1 - RATE_TOLERANCE) * self.ppg_rate_hz, (1 + RATE_TOLERANCE) * self.ppg_rate_hz
        if not lo <= rate <= hi:
            return CheckResult(name, False, f"{name}: PPG at {rate:.0f} Hz, expected {self.ppg_rate_hz:.0f} Hz — "
                                            "move closer to the hub or reconnect the band")  # fmt: skip
        contact = self._contact[side]
        if contact:
            on_skin = float(np.mean(contact)) >= 0.5
        else:  # the Verity's PMD stream has no contact flag: a pulse in the green channel means skin contact
            green = np.concatenate([np.asarray(b.samples, np.float64)[:, 0] for b in batches])
            on_skin = abs(green.mean()) > 0 and green.std() / abs(green.mean()) >= MIN_PERFUSION
        if not on_skin:
            return CheckResult(name, False, f"{name}: streaming but no skin contact — tighten the band on the "
                                            "forearm, sensor towards the skin")  # fmt: skip
        return CheckResult(name, True, f"{name}: PPG at {rate:.0f} Hz with skin contact")

    def _radar_check(self) -> CheckResult:
        if not self._radar:
            return CheckResult("radar", False, "radar: silent — check the LD6002's UART cable and power")
        distances = [m.distance_m for m in self._radar if m.distance_m is not None]
        present = [m.presence for m in self._radar if m.presence is not None]
        if present and not any(present):
            return CheckResult("radar", False, "radar: nobody detected — seat the participant facing the radar")
        if distances:
            d = float(np.median(distances))
            lo, hi = RADAR_RANGE_M
            if not lo <= d <= hi:
                return CheckResult("radar", False, f"radar: participant at {d:.2f} m, the radar reads "
                                                   f"{lo}–{hi} m — move the chair")  # fmt: skip
            return CheckResult("radar", True, f"radar: participant at {d:.2f} m")
        return CheckResult("radar", True, "radar: breathing data, no range reported")

    def _face_check(self) -> CheckResult:
        if not self._face:
            return CheckResult("face", False, "face: no face tokens — is the estimator running and the camera on?")
        share = float(np.mean(self._face))
        if share < MIN_FACE_SHARE:
            return CheckResult("face", False, f"face: found in {share:.0%} of estimates — ask the participant to "
                                              "look at the camera; check lighting and the camera's aim")  # fmt: skip
        return CheckResult("face", True, f"face: found in {share:.0%} of estimates")

    def _arm_check(self, pair: str) -> CheckResult:
        name = f"arms:{pair}"
        master, slave = self._arms.get((pair, "master")), self._arms.get((pair, "slave"))
        if master is None or slave is None:
            missing = [r for r, s in (("master", master), ("slave", slave)) if s is None]
            return CheckResult(name, False, f"{name}: no state from the {' and '.join(missing)} arm — is the "
                                            "arm controller running and the arm enabled?")  # fmt: skip
        gap = float(np.max(np.abs(np.asarray(master.q) - np.asarray(slave.q))))
        if gap > ALIGN_RAD:
            return CheckResult(name, False, f"{name}: master and slave differ by {gap:.2f} rad — move the master "
                                            "to the slave's pose")  # fmt: skip
        return CheckResult(name, True, f"{name}: aligned (largest joint gap {gap:.3f} rad)")
