"""The dashboard's pure core: bus messages in, the view model out (DESIGN.md §3.1).

Event time comes from the messages: the clock is the newest t_ns of the session's streams (estimates, assist
events, display messages, task events, control modes), so the views read the same live and in a replay. An
event more than `rewind_s` before that clock means a new session (a replay restarted): everything of the old
one is cleared. Each `on_*` returns True when the operator must be told now (a banner, a mode or a stop
changed); the node then pushes at once instead of waiting for the next periodic update.
"""

from __future__ import annotations

import msgspec

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES
from common.messages import (
    AffectEstimate,
    AssistEvent,
    ControlMode,
    DisplayMessage,
    Health,
    OperatorStop,
    SensorStatus,
    TaskEvent,
)
from services.dashboard.config import DashboardConfig
from services.dashboard.episodes import EpisodeBoard
from services.dashboard.health_board import HealthBoard
from services.dashboard.session import TrialTracker
from services.dashboard.timeline import AffectTimeline, Point
from services.dashboard.view import Affect, Camera, DashboardView, PairMode, Stop

MAX_PAIRS = 8  # mode rows: the rig has two pairs; a bound keeps junk names from growing the table
MAX_STOP_SOURCES = 32


class DashboardCore:
    def __init__(self, config: DashboardConfig, site: str, theta: float, theta_source: str):
        self.config = config
        self.site = site
        self.theta, self.theta_source = theta, theta_source
        view = config.view
        self._rewind_ns = round(view.rewind_s * 1e9)
        self.timeline = AffectTimeline(view.timeline_s)
        self.episodes = EpisodeBoard(view.banner_linger_s, view.episodes, view.notices)
        self.trial = TrialTracker()
        self.health = HealthBoard(view.health_stale_s)
        self.clock_ns = 0
        self.sessions = 0  # how many times a rewind started a new session
        self.dirty = True
        self._affect = Affect()
        self._modes: dict[str, PairMode] = {}
        self._stops: dict[str, str] = {}
        self._camera = Camera(camera_id=config.camera.camera_id)

    def _advance(self, t_ns: int) -> bool:
        """Moves the event clock; True when the event rewound it (a new session began)."""
        self.dirty = True
        if self.clock_ns and t_ns < self.clock_ns - self._rewind_ns:
            self._new_session()
            self.clock_ns = t_ns
            return True
        self.clock_ns = max(self.clock_ns, t_ns)
        return False

    def _new_session(self) -> None:
        self.sessions += 1
        self.timeline.clear()
        self.episodes.clear()
        self.trial.clear()
        self.health.clear_reports()
        self._affect = Affect()
        self._modes.clear()
        self._stops.clear()

    def on_affect(self, est: AffectEstimate) -> bool:
        rewound = self._advance(est.t_ns)
        self.timeline.add(est)
        self.trial.on_affect(est)
        a = est.availability
        self._affect = Affect(
            operator=est.operator,
            state=est.state,
            category=est.category,
            p_adverse=round(float(est.p_adverse), 4),
            available=est.available,
            model_id=est.model_id,
            modalities={
                "face": a.face,
                "physio": a.physio,
                "motion_left": a.motion_left,
                "motion_right": a.motion_right,
            },
            reasons=dict(a.reasons),
            t_ms=est.t_ns / 1e6,
        )
        return rewound

    def on_assist(self, ev: AssistEvent) -> bool:
        rewound = self._advance(ev.t_ns)
        return self.episodes.on_assist(ev) or rewound

    def on_display(self, msg: DisplayMessage) -> bool:
        rewound = self._advance(msg.t_ns)
        return self.episodes.on_display(msg) or rewound

    def on_mode(self, msg: ControlMode) -> bool:
        rewound = self._advance(msg.t_ns)
        if msg.pair not in self._modes and len(self._modes) >= MAX_PAIRS:
            return rewound
        old = self._modes.get(msg.pair)
        self._modes[msg.pair] = PairMode(
            pair=msg.pair, mode=msg.mode, reason=msg.reason, episode_id=msg.episode_id, t_ms=msg.t_ns / 1e6
        )
        return rewound or old is None or old.mode != msg.mode

    def on_task(self, ev: TaskEvent) -> bool:
        rewound = self._advance(ev.t_ns)
        self.trial.on_task(ev)
        return rewound

    def on_stop(self, msg: OperatorStop) -> bool:
        """Stops are shown from any source; they do not move the clock (the dashboard's own carry wall time)."""
        self.dirty = True
        before = dict(self._stops)
        if not msg.active:
            self._stops.pop(msg.source, None)
        elif msg.source in self._stops or len(self._stops) < MAX_STOP_SOURCES:
            self._stops[msg.source] = msg.reason or "no reason given"
        return self._stops != before

    def on_health(self, msg: Health) -> None:
        self.dirty = True
        self.health.on_health(msg)

    def on_sensor(self, msg: SensorStatus) -> None:
        self.dirty = True
        self.health.on_sensor(msg)

    def on_liveliness(self, key: str, alive: bool) -> None:
        self.dirty = True
        self.health.on_liveliness(key, alive)

    def on_camera(self, seq: int, width: int, height: int, t_ns: int) -> None:
        self.dirty = True
        self._camera = msgspec.structs.replace(self._camera, seq=seq, width=width, height=height, t_ms=t_ns / 1e6)

    def on_camera_error(self, reason: str) -> None:
        self.dirty = True
        c = self._camera
        self._camera = msgspec.structs.replace(c, decode_errors=c.decode_errors + 1, last_error=reason)

    @property
    def camera_decode_errors(self) -> int:
        return self._camera.decode_errors

    def on_tick(self) -> bool:
        """Ends lingering banners on event time; True when one went."""
        gone = self.episodes.expire(self.clock_ns / 1e6)
        self.dirty = self.dirty or gone
        return gone

    def points(self) -> tuple[Point, ...]:
        return self.timeline.snapshot()

    def view(self) -> DashboardView:
        self.dirty = False
        clock_ms = self.clock_ns / 1e6
        return DashboardView(
            site=self.site,
            theta=self.theta,
            theta_source=self.theta_source,
            window_s=self.config.view.timeline_s,
            clock_ms=clock_ms,
            states=list(AFFECT_STATES),
            categories=list(AFFECT_CATEGORIES),
            banners=self.episodes.banners(),
            notices=self.episodes.notices(),
            episodes=self.episodes.episodes(),
            modes=[self._modes[p] for p in sorted(self._modes)],
            trial=self.trial.view(clock_ms),
            affect=self._affect,
            services=self.health.services(),
            devices=self.health.devices(),
            stop=Stop(active=bool(self._stops), sources=dict(self._stops)),
            camera=self._camera,
            sound=self.config.view.sound,
        )
