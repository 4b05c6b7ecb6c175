"""The estimator's core: raw samples in, features, face token and the fused affect estimate out (10 Hz).

Pure: event time comes with every call; the node binds it to the bus. Availability is data (DESIGN.md §3.6):
a modality whose sensor is unavailable or whose features are not computable is masked with a reason, and an
estimate goes out with whatever modalities remain — all missing gives an estimate flagged unavailable.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES
from common.messages import (
    AffectEstimate,
    FaceToken,
    ImuBatch,
    ModalityAvailability,
    MotionFeatureVector,
    PhysioFeatureVector,
    PpgBatch,
    RadarVitals,
    SensorStatus,
)
from services.coordinator.trigger import p_adverse
from services.estimator.baseline import FeatureNormalizer
from services.estimator.face import FaceObservation, FaceWindow
from services.estimator.motion import MotionExtractor, MotionFeatures
from services.estimator.physio import PhysioExtractor, PhysioFeatures

SIDES = ("left", "right")
MIN_COVERAGE = 0.5  # below this share of expected samples a token is not evidence


@dataclass(frozen=True)
class FusionResult:
    p_states: np.ndarray  # (7,) in AFFECT_STATES order
    r_categories: np.ndarray  # (3,) in AFFECT_CATEGORIES order
    available: bool


class Fusion(Protocol):
    """What the core needs from the fusion model (services.estimator.fusion.runtime.FusionModel)."""

    model_id: str

    def predict(
        self,
        face: np.ndarray | None,
        physio: tuple[np.ndarray, np.ndarray] | None,
        motion_left: tuple[np.ndarray, np.ndarray] | None,
        motion_right: tuple[np.ndarray, np.ndarray] | None,
    ) -> FusionResult: ...


@dataclass
class EstimatorOutputs:
    estimate: AffectEstimate
    physio: PhysioFeatureVector | None
    motion: list[MotionFeatureVector]
    face: FaceToken


@dataclass
class _SensorState:
    available: dict[str, bool] = field(default_factory=dict)
    reasons: dict[str, str] = field(default_factory=dict)


class EstimatorCore:
    """Holds the causal windows of every modality and produces one estimate per call of `estimate`."""

    def __init__(
        self,
        operator: str,
        fusion: Fusion,
        face_window: FaceWindow,
        ppg_rate_hz: float = 55.0,
        physio_window_s: float = 10.0,
        motion_window_s: float = 2.0,
        backbone_id: str = "",
    ):
        self.operator = operator
        self.fusion = fusion
        self.face_window = face_window
        self.backbone_id = backbone_id
        self.physio = {side: PhysioExtractor(ppg_rate_hz, physio_window_s) for side in SIDES}
        self.motion = {side: MotionExtractor(motion_window_s) for side in SIDES}
        self.sensors = _SensorState()
        self.newest_sample_ns = 0
        self.last_face_box: list[int] | None = None
        self.normalizer: FeatureNormalizer | None = None  # the operator's neutral baseline, once calibrated

    # inputs
    def _saw(self, t_ns: int) -> None:
        self.newest_sample_ns = max(self.newest_sample_ns, t_ns)

    def on_ppg(self, msg: PpgBatch) -> None:
        self.physio[msg.side].push_ppg(np.asarray(msg.sample_t_ns, np.int64), np.asarray(msg.samples, np.float64))
        self._saw(msg.t_ns)

    def on_imu(self, msg: ImuBatch) -> None:
        samples = np.asarray(msg.samples, np.float64)
        if samples.size:
            samples = samples[:, :3]  # MAG type 1 carries a calibration status 4th
        self.motion[msg.side].push(msg.sensor, np.asarray(msg.sample_t_ns, np.int64), samples, msg.rate_hz)
        self._saw(msg.t_ns)

    def on_radar(self, msg: RadarVitals) -> None:
        if msg.breath_bpm is not None:
            for extractor in self.physio.values():
                extractor.push_resp(msg.t_ns, msg.breath_bpm)
            self._saw(msg.t_ns)

    def on_face(self, t_ns: int, observation: FaceObservation | None) -> None:
        if observation is not None:
            self.face_window.push(t_ns, observation)
            self.last_face_box = [int(v) for v in observation.box]
        self._saw(t_ns)

    def on_sensor_status(self, msg: SensorStatus) -> None:
        name = f"{msg.kind}:{msg.side}" if msg.side else msg.kind
        self.sensors.available[name] = msg.available
        self.sensors.reasons[name] = msg.reason

    # the 10 Hz estimate
    def _sensor_down(self, name: str) -> str | None:
        if self.sensors.available.get(name, True):
            return None
        return self.sensors.reasons.get(name) or f"{name} unavailable"

    def _physio_token(self, t_ns: int, reasons: dict[str, str]) -> tuple[str | None, PhysioFeatures | None]:
        """The side with the better PPG (coverage, then computable features) gives the physiology token."""
        best: tuple[float, str, PhysioFeatures] | None = None
        for side in SIDES:
            down = self._sensor_down(f"polar:{side}")
            feats = self.physio[side].features(t_ns)
            coverage = (
                float(feats.values[feats.names.index("coverage")]) if feats.mask[feats.names.index("coverage")] else 0.0
            )
            if down or coverage < MIN_COVERAGE or not feats.mask[feats.names.index("hr_mean_bpm")]:
                continue
            score = coverage + 0.01 * float(feats.mask.sum())
            if best is None or score > best[0]:
                best = (score, side, feats)
        if best is None:
            reasons["physio"] = (
                self._sensor_down("polar:left") or self._sensor_down("polar:right") or "no usable PPG window"
            )
            return None, None
        return best[1], best[2]

    def _motion_token(self, side: str, t_ns: int, reasons: dict[str, str]) -> MotionFeatures | None:
        feats = self.motion[side].features(t_ns)
        down = self._sensor_down(f"polar:{side}")
        acc_coverage = float(feats.values[feats.names.index("acc_coverage")])
        if down or acc_coverage < MIN_COVERAGE:
            reasons[f"motion_{side}"] = down or f"ACC coverage {acc_coverage:.0%} of the window"
            return None
        return feats

    def _fusion_inputs(
        self, face: np.ndarray | None, physio: PhysioFeatures | None, motion: dict[str, MotionFeatures | None]
    ) -> tuple:
        """The fusion's four inputs, normalised against the operator's baseline when there is one; the published
        feature messages stay raw, so a recording can be renormalised against another baseline later."""
        n = self.normalizer
        sides = [motion["left"], motion["right"]]
        return (
            (n.face(face) if n else face) if face is not None else None,
            (n.physio(physio.values) if n else physio.values, physio.mask) if physio is not None else None,
            *((n.motion(m.values) if n else m.values, m.mask) if m is not None else None for m in sides),
        )

    def estimate(self, t_ns: int) -> EstimatorOutputs:
        reasons: dict[str, str] = {}
        physio_side, physio = self._physio_token(t_ns, reasons)
        motion = {side: self._motion_token(side, t_ns, reasons) for side in SIDES}
        token = self.face_window.token(t_ns)
        face_down = self._sensor_down("face_camera")
        face_ok = token.available and face_down is None
        if not face_ok:
            reasons["face"] = face_down or "no face in the window"
        result = self.fusion.predict(*self._fusion_inputs(token.vector if face_ok else None, physio, motion))
        p = np.asarray(result.p_states, np.float64)
        r = np.asarray(result.r_categories, np.float64)
        availability = ModalityAvailability(
            face=face_ok,
            physio=physio is not None,
            motion_left=motion["left"] is not None,
            motion_right=motion["right"] is not None,
            reasons=reasons,
        )
        estimate = AffectEstimate(
            t_ns=t_ns,
            operator=self.operator,
            p_states=[float(v) for v in p],
            r_categories=[float(v) for v in r],
            p_adverse=p_adverse(np.clip(p, 0.0, 1.0)),  # eq. affect-adverse
            state=AFFECT_STATES[int(np.argmax(p))],
            category=AFFECT_CATEGORIES[int(np.argmax(r))],
            availability=availability,
            available=result.available,
            model_id=self.fusion.model_id,
            normalized=self.normalizer is not None,
            source_t_ns=self.newest_sample_ns,
        )
        physio_msg = None
        if physio is not None:
            physio_msg = PhysioFeatureVector(
                t_ns=t_ns, side=physio_side or "", names=list(physio.names),
                values=[float(v) for v in physio.values], mask=[bool(m) for m in physio.mask],
            )  # fmt: skip
        motion_msgs = [
            MotionFeatureVector(
                t_ns=t_ns,
                side=side,
                names=list(f.names),
                values=[float(v) for v in f.values],
                mask=[bool(m) for m in f.mask],
            )
            for side, f in motion.items()
            if f is not None
        ]
        face_msg = FaceToken(
            t_ns=t_ns,
            backbone=self.backbone_id,
            available=face_ok,
            embedding=[float(v) for v in token.vector[: len(token.vector) - len(token.context)]] if face_ok else [],
            context=[float(v) for v in token.context] if face_ok else [],
            face_box=self.last_face_box if face_ok else None,
            frames_in_window=token.frames,
        )
        return EstimatorOutputs(estimate, physio_msg, motion_msgs, face_msg)
