"""One RGB-D frame → the 3-D positions of the task objects (detector → depth → deprojection → base frames)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from services.perception.cache import CachedTarget
from services.perception.detectors import Detection, Detector
from services.perception.geometry import Intrinsics, deproject, depth_at, transform_point


@dataclass
class StageTimes:
    """Mean per-stage milliseconds over the frames since the last `reset()` (reported in health)."""

    totals_ms: dict[str, float] = field(default_factory=dict)
    frames: int = 0

    def add(self, stage: str, ms: float) -> None:
        self.totals_ms[stage] = self.totals_ms.get(stage, 0.0) + ms

    def means(self) -> dict[str, float]:
        n = max(1, self.frames)
        return {f"{stage}_ms": round(total / n, 3) for stage, total in self.totals_ms.items()}

    def reset(self) -> None:
        self.totals_ms.clear()
        self.frames = 0


def instance_names(detections: list[Detection]) -> list[str]:
    """Names for detections: a class with several instances (test tubes) gets `_0`, `_1`, … left to right."""
    by_class: dict[str, list[int]] = {}
    for i, d in enumerate(detections):
        by_class.setdefault(d.class_name, []).append(i)
    names = [d.class_name for d in detections]
    for cls, idx in by_class.items():
        if len(idx) > 1:
            for rank, i in enumerate(sorted(idx, key=lambda i: detections[i].centre[0])):
                names[i] = f"{cls}_{rank}"
    return names


class Localizer:
    """Localizes every detection with valid depth; `T_base_cam` maps camera → each pair's base frame."""

    def __init__(self, detector: Detector, T_base_cam: dict[str, np.ndarray], skip_truncated: bool = True):
        self.detector = detector
        self.T_base_cam = T_base_cam
        self.skip_truncated = skip_truncated
        self.times = StageTimes()
        self.missing_depth = 0

    def localize(
        self, t_ns: int, color_rgb: np.ndarray, depth_u16: np.ndarray, depth_scale: float, intr: Intrinsics
    ) -> list[CachedTarget]:
        t0 = time.perf_counter()
        detections = [d for d in self.detector.detect(color_rgb) if not (self.skip_truncated and d.truncated)]
        t1 = time.perf_counter()
        out = []
        for name, det in zip(instance_names(detections), detections, strict=True):
            z = depth_at(depth_u16, depth_scale, mask=det.mask, box=det.box)
            if z is None:  # holes everywhere under the object: keep the previous target, count it
                self.missing_depth += 1
                continue
            p_cam = deproject(det.centre[0], det.centre[1], z, intr)
            p_base = {pair: transform_point(T, p_cam) for pair, T in self.T_base_cam.items()}
            out.append(CachedTarget(name, t_ns, p_cam, p_base, float(det.score)))
        t2 = time.perf_counter()
        self.times.add("detect", (t1 - t0) * 1e3)
        self.times.add("localize", (t2 - t1) * 1e3)
        self.times.frames += 1
        return out
