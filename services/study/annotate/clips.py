"""What the participant is shown around each flag: the face video as an image sequence, the signals (p_adverse,
heart rate, forearm activity), what the estimator said at the moment, and the reasons in plain words.

Times in a clip are seconds from the flag (negative before it). Frames are thinned to `fps` and held once each
(a frame in two flags' windows is one JPEG), so memory grows with the number of flags, not the session's length.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from common.labels import AFFECT_STATES
from common.messages import FaceFrame, Message, MotionFeatureVector, PhysioFeatureVector
from services.study.annotate.flags import NS, Flag, Reason, category_of_estimate, estimates_of, feature_series

ESTIMATE_MAX_AGE_S = 2.0  # an estimate older than this at the flag is not "what the system said then"

_SAYS = {
    "error": "Something went wrong in the task",
    "assist_start": "The robot started helping you",
    "assist_end": "The robot's help ended",
    "category_change": "The system's guess of how you felt changed",
    "hr_change": "Your heart rate changed quickly",
    "motion_change": "Your arm movements changed suddenly",
}


def plain_words(reason: Reason, flag_t_ns: int | None = None) -> str:
    """The reason as a participant reads it: what happened, its detail, and when if not at the moment itself."""
    text = _SAYS.get(reason.kind, reason.kind) + (f" ({reason.detail})" if reason.detail else "")
    offset_s = 0.0 if flag_t_ns is None else (reason.t_ns - flag_t_ns) / NS
    return text + (f", {offset_s:.1f} s after the moment" if offset_s >= 0.5 else "")


@dataclass(frozen=True)
class ClipWindow:
    before_s: float = 8.0
    after_s: float = 4.0
    fps: float = 5.0

    def __post_init__(self) -> None:
        if not (self.before_s >= 0 and self.after_s >= 0 and self.before_s + self.after_s > 0 and self.fps > 0):
            raise ValueError(f"clip window needs before, after ≥ 0 (not both 0) and fps > 0, got {self}")

    def bounds_ns(self, flag: Flag) -> tuple[int, int]:
        """The window around the flag, inside its trial."""
        lo = max(flag.trial.t0_ns, flag.t_ns - int(self.before_s * NS))
        return lo, min(flag.trial.t1_ns, flag.t_ns + int(self.after_s * NS))


@dataclass
class Clips:
    clips: list[dict[str, Any]]  # per flag, JSON-ready
    frames: list[bytes] = field(default_factory=list)  # JPEG by frame id


def build_clips(flags: list[Flag], messages: list[Message], frames: Iterable[FaceFrame], window: ClipWindow) -> Clips:
    """The clip of every flag; `messages` in time order, `frames` the face frames of the flags' windows."""
    bounds = [window.bounds_ns(f) for f in flags]
    jpegs: list[bytes] = []
    shown: list[list[tuple[int, int]]] = [[] for _ in flags]  # per flag: (t_ns, frame id)
    last_ns = [-(1 << 62)] * len(flags)
    step_ns = int(NS / window.fps)
    for frame in sorted(frames, key=lambda fr: fr.t_ns):
        wanted = [
            i for i, (lo, hi) in enumerate(bounds) if lo <= frame.t_ns <= hi and frame.t_ns - last_ns[i] >= step_ns
        ]
        if not wanted:
            continue
        jpegs.append(frame.jpeg)
        for i in wanted:
            shown[i].append((frame.t_ns, len(jpegs) - 1))
            last_ns[i] = frame.t_ns
    times = [m.t_ns for m in messages]  # sorted
    near = [messages[bisect_left(times, lo) : bisect_right(times, hi)] for lo, hi in bounds]
    clips = [_clip(i, f, bounds[i], near[i], shown[i]) for i, f in enumerate(flags)]
    return Clips(clips, jpegs)


def _clip(index: int, flag: Flag, bounds: tuple[int, int], near: list[Message], frames: list) -> dict[str, Any]:
    lo, hi = bounds
    rel = lambda t: round((t - flag.t_ns) / NS, 3)  # noqa: E731
    estimates = estimates_of(flag.trial, near)
    hr = feature_series(m for m in near if isinstance(m, PhysioFeatureVector)).get("hr_mean_bpm", [])
    moves = [m for m in near if isinstance(m, MotionFeatureVector)]
    motion = {
        side: feature_series(m for m in moves if m.side == side).get("activity", []) for side in ("left", "right")
    }
    trial = flag.trial
    return {
        "index": index,
        "participant": trial.participant, "group": trial.group, "task": trial.task, "trial": trial.trial,
        "t_s": flag.t_s, "trial_finished": trial.finished,
        "window": [rel(lo), rel(hi)],
        "reasons": [{"kind": r.kind, "detail": r.detail, "text": plain_words(r, flag.t_ns)} for r in flag.reasons],
        "estimate": _said(flag, estimates),
        "p_adverse": [[rel(e.t_ns), round(e.p_adverse, 4)] for e in estimates],
        "hr_bpm": [[rel(t), round(v, 1)] for t, v in hr],
        "activity": {side: [[rel(t), round(v, 3)] for t, v in s] for side, s in motion.items()},
        "frames": [[rel(t), fid] for t, fid in frames],
    }  # fmt: skip


def _said(flag: Flag, estimates: list) -> dict[str, Any] | None:
    before = [e for e in estimates if flag.t_ns - ESTIMATE_MAX_AGE_S * NS <= e.t_ns <= flag.t_ns]
    if not before:
        return None
    e = before[-1]
    top = sorted(zip(AFFECT_STATES, e.p_states, strict=True), key=lambda sp: -sp[1])[:3]
    return {
        "state": AFFECT_STATES[max(range(len(e.p_states)), key=e.p_states.__getitem__)],
        "category": category_of_estimate(e),
        "p_adverse": round(e.p_adverse, 3),
        "top": [[s, round(p, 3)] for s, p in top],
    }
