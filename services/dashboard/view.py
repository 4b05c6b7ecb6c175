"""The view model: what the page renders, as typed structs (JSON-encoded by the server).

Times are event time in milliseconds since the UTC epoch (`*_ms`), so the page can lay them on the same
axis as the timeline points whether the bus is live or a replay.
"""

from __future__ import annotations

from typing import Literal

import msgspec

BannerPhase = Literal["starting", "active", "ended"]


class Banner(msgspec.Struct, frozen=True, kw_only=True):
    """The operator's assist banner of one pair: which pair, why, what it will do, where it stands."""

    pair: str
    phase: BannerPhase
    episode_id: str
    state: str  # the latest AssistEvent state
    why: str  # the trigger's reason
    what: str  # what the assist does (the display message, else from the target object)
    detail: str = ""  # the latest transition's reason (e.g. why it ended)
    level: str = "assist"  # the display level: assist | info | warning
    cue: str = "none"
    progress: float = 0.0
    t_ms: float = 0.0  # when this phase began
    until_ms: float | None = None  # an ended banner is dropped after this


class Notice(msgspec.Struct, frozen=True, kw_only=True):
    level: str
    text: str
    pair: str = ""
    episode_id: str = ""
    t_ms: float = 0.0


class Episode(msgspec.Struct, frozen=True, kw_only=True):
    """One assist episode on the experimenter's timeline."""

    episode_id: str
    pair: str
    policy: str
    object_name: str
    why: str
    state: str
    end_reason: str = ""
    p_adverse: float | None = None
    t_start_ms: float = 0.0
    t_end_ms: float | None = None


class PairMode(msgspec.Struct, frozen=True, kw_only=True):
    pair: str
    mode: str
    reason: str = ""
    episode_id: str = ""
    t_ms: float = 0.0


class Trial(msgspec.Struct, frozen=True, kw_only=True):
    """The current trial and its task progress; `shares` are the category shares of its estimates."""

    participant: str = ""
    group: str = ""
    task: int = 0
    trial: int = 0
    running: bool = False
    progress: float = 0.0
    subgoal: str = ""
    errors: int = 0
    elapsed_s: float = 0.0
    last_kind: str = ""
    last_detail: str = ""
    success: bool | None = None
    estimates: int = 0
    shares: dict[str, float] = msgspec.field(default_factory=dict)


class Affect(msgspec.Struct, frozen=True, kw_only=True):
    """The newest estimate and its modality availability."""

    operator: str = ""
    state: str = ""
    category: str = ""
    p_adverse: float = 0.0
    available: bool = False
    model_id: str = ""
    modalities: dict[str, bool] = msgspec.field(default_factory=dict)
    reasons: dict[str, str] = msgspec.field(default_factory=dict)
    t_ms: float = 0.0


class ServiceRow(msgspec.Struct, frozen=True, kw_only=True):
    """One service: liveliness and its newest Health report."""

    name: str
    alive: bool | None = None  # None: no liveliness seen either way
    reported: bool = False
    stale: bool = False
    status: str = ""
    host: str = ""
    uptime_s: float = 0.0
    rss_mb: float = 0.0
    cpu_percent: float = 0.0
    loop_lag_p99_ms: float = 0.0
    rx_hz: float = 0.0
    tx_hz: float = 0.0
    drops: int = 0
    decode_errors: int = 0


class Device(msgspec.Struct, frozen=True, kw_only=True):
    device_id: str
    kind: str
    side: str | None = None
    available: bool = False
    reason: str = ""
    rate_hz: float = 0.0


class Stop(msgspec.Struct, frozen=True, kw_only=True):
    """Active operator/safety stops by source, with their reasons."""

    active: bool = False
    sources: dict[str, str] = msgspec.field(default_factory=dict)


class Camera(msgspec.Struct, frozen=True, kw_only=True):
    camera_id: str = ""
    seq: int = 0  # the served JPEG's number: the page fetches /camera.jpg when it changes
    width: int = 0
    height: int = 0
    t_ms: float = 0.0
    decode_errors: int = 0
    last_error: str = ""


class DashboardView(msgspec.Struct, frozen=True, kw_only=True):
    """Everything but the timeline points, which travel as deltas (services/dashboard/hub.py)."""

    site: str
    theta: float
    theta_source: str
    window_s: float
    clock_ms: float  # the newest event time seen
    states: list[str]
    categories: list[str]
    banners: list[Banner]
    notices: list[Notice]
    episodes: list[Episode]
    modes: list[PairMode]
    trial: Trial
    affect: Affect
    services: list[ServiceRow]
    devices: list[Device]
    stop: Stop
    camera: Camera
    sound: bool
