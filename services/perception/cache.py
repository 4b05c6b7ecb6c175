"""The target cache (paper §Object Detection and 3D Target Localization): the latest valid position of each
object, in the camera frame and in every pair's base frame, with its timestamp and confidence. A cached
target is handed out only while it is fresh; otherwise the request gets a refusal with the reason.

An object the camera loses because something nearer covers its place (the slave's gripper hovering over the
block it is about to grasp, exactly when an operator struggles) stays valid: each frame that shows its place
covered confirms it, for up to `covered_hold_s` after it was last seen. One frame that does not (its place
shows the table, or it went unconfirmed for longer than the freshness limit) ends that, and it ages."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.messages import ObjectTarget, TargetReply
from common.time import NS_PER_S


@dataclass(frozen=True, slots=True)
class CachedTarget:
    object_name: str
    t_ns: int
    p_camera: np.ndarray
    p_base: dict[str, np.ndarray]  # pair → position in that pair's base frame
    confidence: float


class TargetCache:
    """Holds targets by object name; `known` is every class the detector can report (others are unknown)."""

    def __init__(
        self,
        known: set[str],
        pairs: tuple[str, ...],
        freshness_s: float = 0.5,
        min_change_m: float = 0.002,
        covered_hold_s: float = 0.0,
    ):
        if not (math.isfinite(freshness_s) and freshness_s > 0):
            raise ValueError(f"freshness limit must be > 0 s, got {freshness_s}")
        if not (math.isfinite(covered_hold_s) and covered_hold_s >= 0):
            raise ValueError(f"covered hold must be >= 0 s, got {covered_hold_s}")
        self.covered_hold_s = covered_hold_s
        self._covered: dict[str, int] = {}  # object → the latest frame that showed its place covered
        self.known = set(known)
        self.pairs = tuple(pairs)
        self.freshness_s = freshness_s
        self.min_change_m = min_change_m
        self._targets: dict[str, CachedTarget] = {}
        self._published: dict[tuple[str, str], np.ndarray] = {}

    def update(self, target: CachedTarget) -> list[ObjectTarget]:
        """Stores a valid localization; returns the ObjectTarget messages to publish (only where it moved)."""
        if not all(np.all(np.isfinite(p)) for p in (target.p_camera, *target.p_base.values())):
            raise ValueError(f"target {target.object_name!r} has a non-finite position")
        self._targets[target.object_name] = target
        self._covered.pop(target.object_name, None)
        out = []
        for pair, p in target.p_base.items():
            last = self._published.get((target.object_name, pair))
            if last is not None and float(np.linalg.norm(p - last)) < self.min_change_m:
                continue
            self._published[(target.object_name, pair)] = p
            out.append(
                ObjectTarget(
                    t_ns=target.t_ns,
                    object_name=target.object_name,
                    pair=pair,
                    p_base=[float(v) for v in p],
                    p_camera=[float(v) for v in target.p_camera],
                    confidence=target.confidence,
                    camera_id="",
                )
            )
        return out

    def get(self, object_name: str) -> CachedTarget | None:
        return self._targets.get(object_name)

    def confirmed_ns(self, target: CachedTarget) -> int:
        """When the target was last seen, or its place last seen covered (within the hold)."""
        covered = self._covered.get(target.object_name)
        if covered is not None and (covered - target.t_ns) / NS_PER_S <= self.covered_hold_s:
            return covered
        return target.t_ns

    def unseen(self, seen: set[str], now_ns: int) -> list[CachedTarget]:
        """Targets not in this frame (`seen`) but confirmed within the freshness limit: whose place to check."""
        if self.covered_hold_s <= 0:
            return []
        return [
            t
            for name, t in self._targets.items()
            if name not in seen and (now_ns - self.confirmed_ns(t)) / NS_PER_S <= self.freshness_s
        ]

    def cover(self, object_name: str, t_ns: int) -> None:
        """This frame shows the place of `object_name` covered by something nearer the camera."""
        if object_name in self._targets:
            self._covered[object_name] = t_ns

    def lookup(self, object_name: str, pair: str, now_ns: int, max_age_s: float | None = None) -> TargetReply:
        """The latest target of `object_name` in `pair`'s frame, or a refusal saying why not.

        A class name stands for every instance of the class (a class seen several times at once is cached as
        `test_tube_0`, `test_tube_1`, … left to right in the image): the answer is the fresh one nearest to
        the pair's base, and names it. A task's sub-goal names the class of its object, not which one.
        """
        limit = self.freshness_s if max_age_s is None else min(max_age_s, self.freshness_s)

        def refuse(reason: str) -> TargetReply:
            return TargetReply(t_ns=now_ns, object_name=object_name, pair=pair, ok=False, reason=reason)

        if pair not in self.pairs:
            return refuse(f"unknown pair {pair!r}; calibrated pairs: {', '.join(self.pairs)}")
        if object_name not in self.known and _class_of(object_name) not in self.known:
            return refuse(f"unknown object {object_name!r}; the detector knows {', '.join(sorted(self.known))}")
        if object_name in self.known:
            seen = [t for name, t in self._targets.items() if name == object_name or _class_of(name) == object_name]
        else:
            seen = [t] if (t := self._targets.get(object_name)) is not None else []
        if not seen:
            return refuse(f"object {object_name!r} has not been seen")
        fresh = [t for t in seen if (now_ns - self.confirmed_ns(t)) / NS_PER_S <= limit]
        if not fresh:
            age_s = (now_ns - max(self.confirmed_ns(t) for t in seen)) / NS_PER_S
            return refuse(f"target {object_name!r} is {age_s:.2f} s old (limit {limit:.2f} s)")
        target = min(fresh, key=lambda t: float(np.linalg.norm(t.p_base[pair])))
        confirmed = self.confirmed_ns(target)
        return TargetReply(
            t_ns=now_ns,
            object_name=target.object_name,
            pair=pair,
            ok=True,
            p_base=[float(v) for v in target.p_base[pair]],
            target_t_ns=confirmed,
            age_s=(now_ns - confirmed) / NS_PER_S,
            confidence=target.confidence,
            covered_s=(confirmed - target.t_ns) / NS_PER_S,
        )

    def __len__(self) -> int:
        return len(self._targets)


def _class_of(name: str) -> str:
    """The class of an instance name (`test_tube_2` → `test_tube`); a name without an index is its own."""
    stem, sep, index = name.rpartition("_")
    return stem if sep and index.isdigit() else name
