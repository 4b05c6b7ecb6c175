"""Neutral-state calibration: a participant's resting baseline, and normalising live features against it.

The paper's discussion names the estimator's main weakness: people differ (a resting HR of 90 bpm is not
stress for everybody; some faces look happy at rest). A short baseline at rest records, per participant, the
mean of every feature the estimator computes: resting HR, HRV, perfusion and respiration, the IMU noise floor,
and the resting face (mean pooled embedding and its 16-d emotion profile). The estimator then feeds the fusion
model each feature as if this person had the population's resting values:

  shift features   x' = x − b + r          (levels: HR, respiration rate, the face token)
  scale features   x' = x · r / b          (magnitudes: RMSSD, SDNN, perfusion, pulse amplitude, tremor power)

with b the participant's baseline and r the reference, the mean baseline of the training population
(`NeutralReference`, beside the model). So the base model needs no retraining, and a feature without a
baseline or a reference value passes through unchanged. Quality and shape features are never touched.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Iterable
from pathlib import Path

import msgspec
import numpy as np

from common.messages import OperatorBaseline
from services.estimator.motion import MOTION_FEATURE_NAMES
from services.estimator.physio import PHYSIO_FEATURE_NAMES

FORMAT_VERSION = 1
SHIFT_FEATURES = frozenset({"hr_mean_bpm", "resp_rate_mean_bpm"})
SCALE_FEATURES = frozenset({"rmssd_ms", "sdnn_ms", "ppg_perfusion_pct", "ppg_pulse_amp", "tremor_power_mg2"})
SCALE_LIMITS = (0.25, 4.0)  # r / b beyond this is a bad baseline, not a person
MIN_WINDOWS = 20  # estimates (10 Hz) per modality for a baseline value to count: 2 s of evidence


class BaselineError(ValueError):
    """A baseline or reference file that cannot be used (missing, malformed, non-finite)."""


def baseline_summary(b: OperatorBaseline) -> dict[str, float | None]:
    """The values an experimenter reads: resting HR, HRV, respiration, IMU noise floor, resting happiness."""
    return {
        "resting_hr_bpm": b.physio.get("hr_mean_bpm"),
        "resting_rmssd_ms": b.physio.get("rmssd_ms"),
        "resting_resp_bpm": b.physio.get("resp_rate_mean_bpm"),
        "imu_noise_floor_mg": b.motion.get("acc_mag_std_mg"),
        "resting_face_happiness": b.face[-1] if b.face else None,
    }


def save_baseline(b: OperatorBaseline, path: Path) -> None:
    _save(b, path)


def load_baseline(path: Path) -> OperatorBaseline:
    return _load(OperatorBaseline, path)


def check_baseline(b: OperatorBaseline | NeutralReference, where: str) -> None:
    """Refuses a baseline (or reference) with non-finite values or feature names this estimator does not
    compute."""
    values = [*b.physio.values(), *b.motion.values(), *b.face]
    if not all(math.isfinite(v) for v in values):
        raise BaselineError(f"{where}: baseline holds a non-finite value")
    unknown = (set(b.physio) - set(PHYSIO_FEATURE_NAMES)) | (set(b.motion) - set(MOTION_FEATURE_NAMES))
    if unknown:
        raise BaselineError(f"{where}: baseline has unknown feature names {sorted(unknown)}")


class NeutralReference(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The training population's mean resting baseline: what normalised features are moved towards."""

    created: str
    participants: list[str]
    backbone: str
    physio: dict[str, float]
    motion: dict[str, float]
    face: list[float]
    format_version: int = FORMAT_VERSION

    @classmethod
    def from_baselines(cls, baselines: Iterable[OperatorBaseline]) -> NeutralReference:
        """Per feature, the mean over the participants whose baseline has it."""
        items = list(baselines)
        if not items:
            raise BaselineError("a neutral reference needs at least one baseline")
        backbones = {b.backbone for b in items}
        if len(backbones) > 1:
            raise BaselineError(f"baselines come from different face backbones: {sorted(backbones)}")
        faces = [b.face for b in items if b.face]
        if len({len(f) for f in faces}) > 1:
            raise BaselineError("baselines' face tokens differ in width")
        return cls(
            created=_now(),
            participants=sorted(b.operator for b in items),
            backbone=items[0].backbone,
            physio=_mean_dicts(b.physio for b in items),
            motion=_mean_dicts(b.motion for b in items),
            face=np.mean(faces, axis=0).tolist() if faces else [],
        )

    def save(self, path: Path) -> None:
        _save(self, path)

    @classmethod
    def load(cls, path: Path) -> NeutralReference:
        return _load(cls, path)


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def _save(obj: msgspec.Struct, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(msgspec.json.format(msgspec.json.encode(obj), indent=2) + b"\n")
    tmp.replace(path)  # a reader never sees half a file


def _load(cls: type, path: Path):
    path = Path(path)
    try:
        obj = msgspec.json.decode(path.read_bytes(), type=cls)
    except FileNotFoundError:
        raise BaselineError(f"{path}: no such file") from None
    except msgspec.ValidationError as exc:
        raise BaselineError(f"{path}: not a {cls.__name__}: {exc}") from None
    except msgspec.DecodeError as exc:
        raise BaselineError(f"{path}: not JSON: {exc}") from None
    if isinstance(obj, NeutralReference) and obj.format_version != FORMAT_VERSION:
        raise BaselineError(f"{path}: format_version {obj.format_version}, this code reads {FORMAT_VERSION}")
    check_baseline(obj, str(path))
    return obj


def _mean_dicts(dicts: Iterable[dict[str, float]]) -> dict[str, float]:
    sums: dict[str, list[float]] = {}
    for d in dicts:
        for k, v in d.items():
            sums.setdefault(k, []).append(v)
    return {k: float(np.mean(v)) for k, v in sums.items()}


class BaselineAccumulator:
    """Running means of the estimator's per-window features during the baseline (the live session runner feeds
    it the published feature messages; the batch study feeds it its windows)."""

    def __init__(self, backbone: str = "") -> None:
        self.backbone = backbone
        self._sums = {"physio": np.zeros(len(PHYSIO_FEATURE_NAMES)), "motion": np.zeros(len(MOTION_FEATURE_NAMES))}
        self._counts = {k: np.zeros(len(v), np.int64) for k, v in self._sums.items()}
        self._face_sum: np.ndarray | None = None
        self.windows = {"physio": 0, "motion": 0, "face": 0}

    def _add(self, kind: str, names: tuple[str, ...], values: Iterable[float], mask: Iterable[bool]) -> None:
        x = np.asarray(list(values), np.float64)
        m = np.asarray(list(mask), bool) & np.isfinite(x)
        if x.shape != (len(names),) or m.shape != x.shape:
            raise ValueError(f"{kind} features: expected {len(names)} values and mask entries, got {x.shape}")
        self._sums[kind][m] += x[m]
        self._counts[kind] += m
        self.windows[kind] += 1

    def add_physio(self, values: Iterable[float], mask: Iterable[bool]) -> None:
        self._add("physio", PHYSIO_FEATURE_NAMES, values, mask)

    def add_motion(self, values: Iterable[float], mask: Iterable[bool]) -> None:
        """One forearm's window (left and right pool into one noise floor)."""
        self._add("motion", MOTION_FEATURE_NAMES, values, mask)

    def add_face(self, token: Iterable[float]) -> None:
        v = np.asarray(list(token), np.float64)
        if not np.all(np.isfinite(v)):
            return
        if self._face_sum is None:
            self._face_sum = np.zeros_like(v)
        if v.shape != self._face_sum.shape:
            raise ValueError(f"face token width changed from {self._face_sum.shape[0]} to {v.shape[0]}")
        self._face_sum += v
        self.windows["face"] += 1

    def add_windows(self, physio: np.ndarray, physio_mask: np.ndarray, motion: np.ndarray, motion_mask: np.ndarray,
                    face: np.ndarray, face_available: np.ndarray) -> None:  # fmt: skip
        """Arrays in the windows.npz layout: physio (N, 16), motion (N, 2, N_M), face (N, D_F)."""
        for i in range(len(physio)):
            if physio_mask[i].any():
                self.add_physio(physio[i], physio_mask[i])
            for side in range(motion.shape[1]):
                if motion_mask[i, side].any():
                    self.add_motion(motion[i, side], motion_mask[i, side])
            if face_available[i]:
                self.add_face(face[i])

    def _means(self, kind: str, names: tuple[str, ...]) -> dict[str, float]:
        counts = self._counts[kind]
        return {n: float(self._sums[kind][j] / counts[j]) for j, n in enumerate(names) if counts[j] >= MIN_WINDOWS}

    def result(self, operator: str, duration_s: float, t_ns: int) -> OperatorBaseline:
        face = self._face_sum / self.windows["face"] if self.windows["face"] >= MIN_WINDOWS else None
        return OperatorBaseline(
            t_ns=t_ns,
            operator=operator,
            created=_now(),
            duration_s=float(duration_s),
            backbone=self.backbone,
            physio=self._means("physio", PHYSIO_FEATURE_NAMES),
            motion=self._means("motion", MOTION_FEATURE_NAMES),
            face=face.tolist() if face is not None else [],
            windows=dict(self.windows),
        )


class FeatureNormalizer:
    """Maps raw features onto the population's resting scale (module doc). `applied` says, per modality,
    whether any feature of it is normalised, so each estimate can say so."""

    def __init__(self, baseline: OperatorBaseline, reference: NeutralReference) -> None:
        self.baseline = baseline
        self.reference = reference
        self._physio = _plan(PHYSIO_FEATURE_NAMES, baseline.physio, reference.physio)
        self._motion = _plan(MOTION_FEATURE_NAMES, baseline.motion, reference.motion)
        same_face = baseline.backbone == reference.backbone and len(baseline.face) == len(reference.face) > 0
        self._face_shift = (
            np.asarray(reference.face, np.float32) - np.asarray(baseline.face, np.float32) if same_face else None
        )
        self.applied = {
            "physio": bool(self._physio[1].any() or self._physio[2].any()),
            "motion": bool(self._motion[1].any() or self._motion[2].any()),
            "face": self._face_shift is not None,
        }

    @property
    def operator(self) -> str:
        return self.baseline.operator

    def physio(self, values: np.ndarray) -> np.ndarray:
        return _apply(self._physio, values)

    def motion(self, values: np.ndarray) -> np.ndarray:
        return _apply(self._motion, values)

    def face(self, token: np.ndarray) -> np.ndarray:
        if self._face_shift is None or token.shape[-1] != self._face_shift.shape[0]:
            return token
        return (token + self._face_shift).astype(np.float32)


def _plan(names: tuple[str, ...], base: dict[str, float], ref: dict[str, float]) -> tuple[np.ndarray, ...]:
    """(offset, shift_mask, scale_mask, factor) per feature."""
    n = len(names)
    offset, factor = np.zeros(n), np.ones(n)
    shift, scale = np.zeros(n, bool), np.zeros(n, bool)
    for j, name in enumerate(names):
        if name not in base or name not in ref:
            continue
        if name in SHIFT_FEATURES:
            offset[j], shift[j] = ref[name] - base[name], True
        elif name in SCALE_FEATURES and base[name] > 0 and ref[name] > 0:
            factor[j], scale[j] = float(np.clip(ref[name] / base[name], *SCALE_LIMITS)), True
    return offset, shift, scale, factor


def _apply(plan: tuple[np.ndarray, ...], values: np.ndarray) -> np.ndarray:
    offset, _, _, factor = plan
    x = np.asarray(values, np.float64)
    return (x * factor + offset).astype(np.float32)  # factor 1 / offset 0 wherever nothing applies
