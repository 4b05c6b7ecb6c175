"""Assist episodes for the views: the operator's banner per pair, the experimenter's episode list, notices.

The paper's participants, watching the task camera, missed the assistance pop-ups (§Result Analysis), so an
episode's start and end each raise a banner over the camera: which pair, why, what it will do. The start
text comes from the coordinator's "assist" display message, the end text from its info/warning one; either
may arrive before or after the AssistEvent it belongs to (different keys), so both are kept per episode.
"""

from __future__ import annotations

from collections import OrderedDict, deque
from dataclasses import dataclass

from common.messages import AssistEvent, DisplayMessage
from services.dashboard.view import Banner, BannerPhase, Episode, Notice

START_STATES = ("triggered", "requested", "accepted")
END_STATES = ("refused", "completed", "aborted")


def phase_of(state: str) -> BannerPhase:
    if state in END_STATES:
        return "ended"
    return "active" if state == "running" else "starting"


@dataclass(slots=True)
class _Record:
    episode_id: str
    pair: str = ""
    policy: str = ""
    object_name: str = ""
    why: str = ""
    state: str = ""
    detail: str = ""
    progress: float = 0.0
    p_adverse: float | None = None
    t_start_ms: float = 0.0
    t_end_ms: float | None = None
    start_text: str = ""
    end_text: str = ""
    level: str = "assist"
    cue: str = "none"

    def episode(self) -> Episode:
        return Episode(
            episode_id=self.episode_id,
            pair=self.pair,
            policy=self.policy,
            object_name=self.object_name,
            why=self.why,
            state=self.state,
            end_reason=self.detail if self.t_end_ms is not None else "",
            p_adverse=self.p_adverse,
            t_start_ms=self.t_start_ms,
            t_end_ms=self.t_end_ms,
        )


def _what(rec: _Record, phase: BannerPhase) -> str:
    if phase == "ended":
        if rec.end_text:
            return rec.end_text
        if rec.state == "refused":
            return f"Nothing moved: the {rec.pair} arm stays under your control."
        return f"You have control of the {rec.pair} arm again."
    if rec.start_text:
        return rec.start_text
    target = f"above {rec.object_name}" if rec.object_name else "to the task object"
    return f"The {rec.pair} arm will move its gripper {target}; the master arm moves with it."


class EpisodeBoard:
    """Follows AssistEvents and DisplayMessages; answers the banners, episodes and notices to show."""

    def __init__(self, linger_s: float, max_episodes: int, max_notices: int):
        self.linger_ms = linger_s * 1e3
        self._max_episodes = max_episodes
        self._records: OrderedDict[str, _Record] = OrderedDict()
        self._banners: dict[str, Banner] = {}  # pair → its banner
        self._notices: deque[Notice] = deque(maxlen=max_notices)

    def _record(self, episode_id: str) -> _Record:
        rec = self._records.get(episode_id)
        if rec is None:
            rec = self._records[episode_id] = _Record(episode_id)
            while len(self._records) > self._max_episodes:
                self._records.popitem(last=False)
        return rec

    def on_assist(self, ev: AssistEvent) -> bool:
        """Applies one transition; True when a banner changed (the page is told at once)."""
        rec = self._record(ev.episode_id)
        if rec.t_end_ms is not None:
            return False  # the first end wins: a second service's report of the same end adds nothing
        t_ms = ev.t_ns / 1e6
        if not rec.state:
            rec.t_start_ms = (ev.trigger_t_ns or ev.t_ns) / 1e6
        if not rec.state or ev.state == "triggered":
            rec.why = ev.reason  # the trigger's reason; for an episode joined midway, the first one seen
        rec.pair = ev.pair or rec.pair
        rec.policy = ev.policy or rec.policy
        rec.object_name = ev.object_name or rec.object_name
        rec.p_adverse = ev.p_adverse if ev.p_adverse is not None else rec.p_adverse
        rec.progress = ev.progress
        rec.state, rec.detail = ev.state, ev.reason
        if ev.state in END_STATES:
            rec.t_end_ms = t_ms
        return self._show(rec, t_ms)

    def on_display(self, msg: DisplayMessage) -> bool:
        t_ms = msg.t_ns / 1e6
        self._notices.append(
            Notice(level=msg.level, text=msg.text, pair=msg.pair, episode_id=msg.episode_id, t_ms=t_ms)
        )
        if not msg.episode_id:
            return False
        rec = self._record(msg.episode_id)
        rec.pair = rec.pair or msg.pair
        if msg.level == "assist":
            rec.start_text = msg.text
        else:
            rec.end_text, rec.level = msg.text, msg.level
        rec.cue = msg.cue
        return bool(rec.state) and self._show(rec, self._banner_t(rec, t_ms))

    def _banner_t(self, rec: _Record, t_ms: float) -> float:
        shown = self._banners.get(rec.pair)
        return shown.t_ms if shown is not None and shown.episode_id == rec.episode_id else t_ms

    def _show(self, rec: _Record, t_ms: float) -> bool:
        if not rec.pair:
            return False  # refused before it had a pair: nothing was taken over, nothing to announce
        phase = phase_of(rec.state)
        shown = self._banners.get(rec.pair)
        if shown is not None and shown.episode_id != rec.episode_id and phase == "ended" and shown.phase != "ended":
            return False  # an older episode's late end must not hide the running one
        if shown is not None and shown.episode_id == rec.episode_id and shown.phase == phase:
            t_ms = shown.t_ms  # same phase: keep when it began
        level = "assist" if phase != "ended" else (rec.level if rec.end_text else _end_level(rec.state))
        banner = Banner(
            pair=rec.pair,
            phase=phase,
            episode_id=rec.episode_id,
            state=rec.state,
            why=rec.why,
            what=_what(rec, phase),
            detail=rec.detail,
            level=level,
            cue=rec.cue,
            progress=rec.progress,
            t_ms=t_ms,
            until_ms=t_ms + self.linger_ms if phase == "ended" else None,
        )
        if banner == shown:
            return False
        self._banners[rec.pair] = banner
        return shown is None or (shown.phase, shown.episode_id, shown.what) != (phase, rec.episode_id, banner.what)

    def expire(self, now_ms: float) -> bool:
        """Drops ended banners whose linger is over; True when one went."""
        gone = [p for p, b in self._banners.items() if b.until_ms is not None and b.until_ms <= now_ms]
        for pair in gone:
            del self._banners[pair]
        return bool(gone)

    def clear(self) -> None:
        self._records.clear()
        self._banners.clear()
        self._notices.clear()

    def banners(self) -> list[Banner]:
        return [self._banners[p] for p in sorted(self._banners)]

    def episodes(self) -> list[Episode]:
        return [rec.episode() for rec in self._records.values()]

    def notices(self) -> list[Notice]:
        return list(self._notices)


def _end_level(state: str) -> str:
    return "info" if state == "completed" else "warning"
