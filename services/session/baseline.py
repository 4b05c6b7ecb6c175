"""The neutral-state baseline step on the bus: the estimator's feature messages during a rest period, averaged
into an OperatorBaseline (services.estimator.baseline), which is then sent to the estimator.

The first `settle_s` of the rest are skipped: the physiology window (10 s) still holds whatever came before.
"""

from __future__ import annotations

from common import keys
from common.bus import Bus, Mode
from common.messages import FaceToken, MotionFeatureVector, OperatorBaseline, PhysioFeatureVector
from services.estimator.baseline import BaselineAccumulator

SETTLE_S = 10.0


class BaselineRecording:
    """Listens to one operator's features; `begin(t)` starts the rest period, `result(t)` ends it."""

    def __init__(self, bus: Bus, site: str, operator: str, settle_s: float = SETTLE_S) -> None:
        self.site, self.operator, self.settle_ns = site, operator, round(settle_s * 1e9)
        self.acc = BaselineAccumulator()
        self._from_ns: int | None = None
        self._subs = [
            bus.subscribe(keys.physio_features(site, operator), PhysioFeatureVector, self._physio, mode=Mode.FIFO,
                          capacity=256),
            bus.subscribe(keys.motion_features(site, operator, "*"), MotionFeatureVector, self._motion,
                          mode=Mode.FIFO, capacity=512),
            bus.subscribe(keys.face_token(site, operator), FaceToken, self._face, mode=Mode.FIFO, capacity=256),
        ]  # fmt: skip
        self._bus = bus
        self._begin_ns = 0

    def begin(self, t_ns: int) -> None:
        self._begin_ns = t_ns
        self._from_ns = t_ns + self.settle_ns

    def _counts(self, t_ns: int) -> bool:
        return self._from_ns is not None and t_ns >= self._from_ns

    def _physio(self, _k: str, m: PhysioFeatureVector) -> None:
        if self._counts(m.t_ns):
            self.acc.add_physio(m.values, m.mask)

    def _motion(self, _k: str, m: MotionFeatureVector) -> None:
        if self._counts(m.t_ns):
            self.acc.add_motion(m.values, m.mask)

    def _face(self, _k: str, m: FaceToken) -> None:
        if self._counts(m.t_ns):
            self.acc.backbone = m.backbone
            if m.available:
                self.acc.add_face(m.embedding + m.context)

    def result(self, t_ns: int) -> OperatorBaseline:
        """The baseline over [begin + settle, t]; stops listening."""
        if self._from_ns is None:
            raise RuntimeError("the baseline was never begun")
        self.close()
        return self.acc.result(self.operator, (t_ns - self._begin_ns) / 1e9, t_ns)

    def close(self) -> None:
        for sub in self._subs:
            sub.close()
        self._subs = []


def send_baseline(bus: Bus, site: str, baseline: OperatorBaseline) -> None:
    """Hands the baseline to the operator's estimator (it normalises from its next estimate on)."""
    bus.publish(keys.operator_baseline(site, baseline.operator), baseline)
