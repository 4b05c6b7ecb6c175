"""The perception box: RGB-D frames → object targets in every pair's base frame, a cache, a queryable."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from common import keys
from common.config import ServiceConfig
from common.labels import PAIRS
from common.messages import ObjectTarget, TargetQuery, TargetReply
from common.runtime import Service, ServiceContext
from services.perception.cache import TargetCache
from services.perception.calibration import calibration_path, load_calibration
from services.perception.detectors import make_detector
from services.perception.geometry import Intrinsics, depth_at, project
from services.perception.localizer import Localizer
from services.perception.sources import CameraSourceConfig, RgbdSource, make_source

REPO_ROOT = Path(__file__).resolve().parents[2]


class DetectorConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    name: str = "color"
    options: dict[str, Any] = msgspec.field(default_factory=dict)


class PerceptionConfig(ServiceConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    camera: CameraSourceConfig = msgspec.field(default_factory=CameraSourceConfig)
    detector: DetectorConfig = msgspec.field(default_factory=DetectorConfig)
    calibration_dir: str = "deploy/calibration/sim"
    pairs: list[str] = msgspec.field(default_factory=lambda: list(PAIRS))
    freshness_s: float = 0.5
    # an object whose place something nearer covers (an arm over it, by at least covered_margin_m) stays valid
    # for up to covered_hold_s after it was last seen (services/perception/cache.py); 0 = it ages at once
    covered_hold_s: float = 10.0
    covered_margin_m: float = 0.015
    min_change_m: float = 0.002
    skip_truncated: bool = True


def load_transforms(cfg: PerceptionConfig) -> dict[str, np.ndarray]:
    """camera → base transform of each pair from its calibration file (refuses to start without one)."""
    directory = Path(cfg.calibration_dir)
    if not directory.is_absolute():
        directory = REPO_ROOT / directory
    out = {}
    for pair in cfg.pairs:
        path = calibration_path(directory, cfg.camera.camera_id, pair)
        if not path.exists():
            raise FileNotFoundError(
                f"no calibration for camera {cfg.camera.camera_id!r} and pair {pair!r} at {path}: "
                "run `asa calibrate camera` (or, on the simulator, `asa sim calibration`)"
            )
        out[pair] = load_calibration(path, cfg.camera.camera_id, pair).matrix
    return out


class Perception(Service):
    """Localizes the task objects and answers "latest target of X in pair P's frame" with its age."""

    name = "perception"
    Config = PerceptionConfig

    def start(self, ctx: ServiceContext) -> None:
        cfg: PerceptionConfig = self.config  # type: ignore[assignment]
        if not (math.isfinite(cfg.freshness_s) and cfg.freshness_s > 0):
            raise ValueError(f"perception.freshness_s must be > 0, got {cfg.freshness_s}")
        self.ctx = ctx
        detector = make_detector(cfg.detector.name, cfg.detector.options or None)
        self.localizer = Localizer(detector, load_transforms(cfg), cfg.skip_truncated)
        self.cache = TargetCache(
            set(detector.class_names), tuple(cfg.pairs), cfg.freshness_s, cfg.min_change_m, cfg.covered_hold_s
        )
        self.frames = 0
        self.queries = 0
        self.refusals = 0
        self._pubs: dict[str, Any] = {}
        self.source: RgbdSource = make_source(cfg.camera)
        self.source.start(ctx, self.on_frame)
        ctx.queryable(keys.target_query(ctx.site, "*", "*"), TargetQuery, self.on_query)

    def on_frame(self, t_ns: int, color: np.ndarray, depth: np.ndarray, depth_scale: float, intr: Intrinsics) -> None:
        self.frames += 1
        camera_id = self.config.camera.camera_id
        seen = set()
        for target in self.localizer.localize(t_ns, color, depth, depth_scale, intr):
            seen.add(target.object_name)
            for msg in self.cache.update(target):
                key = keys.object_target(self.ctx.site, msg.object_name, msg.pair)
                pub = self._pubs.get(key) or self._pubs.setdefault(key, self.ctx.publisher(key, ObjectTarget))
                pub.put(msgspec.structs.replace(msg, camera_id=camera_id))
        margin = self.config.covered_margin_m
        for target in self.cache.unseen(seen, t_ns):
            if covered(target.p_camera, depth, depth_scale, intr, margin):
                self.cache.cover(target.object_name, t_ns)

    def on_query(self, key: str, request: TargetQuery | None) -> TargetReply:
        """Runs on the bus thread: it only reads the cache."""
        self.queries += 1
        now = self.ctx.now_ns()
        if request is None:  # a bare query on the key: object and pair come from the key itself
            *_, object_name, pair = key.split("/")
            request = TargetQuery(t_ns=now, object_name=object_name, pair=pair)
        reply = self.cache.lookup(request.object_name, request.pair, now, request.max_age_s)
        if not reply.ok:
            self.refusals += 1
        return reply

    def stop(self) -> None:
        self.source.stop()

    def health_extra(self) -> dict[str, float]:
        extra = {
            "frames": float(self.frames),
            "targets": float(len(self.cache)),
            "queries": float(self.queries),
            "refusals": float(self.refusals),
            "missing_depth": float(self.localizer.missing_depth),
            **self.localizer.times.means(),
        }
        self.localizer.times.reset()
        return extra


def covered(p_camera: np.ndarray, depth: np.ndarray, depth_scale: float, intr: Intrinsics, margin_m: float) -> bool:
    """Whether the depth image shows something at least `margin_m` nearer than the object at its place (the
    median of the valid depth in a 5×5 window about its projection; the lens model moves that by far less)."""
    if p_camera[2] <= 0.0:
        return False
    pinhole = msgspec.structs.replace(intr, model="none") if intr.distorted else intr
    u, v = project(p_camera, pinhole)
    if not (0 <= u < depth.shape[1] and 0 <= v < depth.shape[0]):
        return False
    there = depth_at(depth, depth_scale, box=(u - 2.0, v - 2.0, 5.0, 5.0), core_frac=1.0, min_valid=1)
    return there is not None and there < p_camera[2] - margin_m
