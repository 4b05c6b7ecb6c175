"""Service health: published periodically by every service's runtime."""

from __future__ import annotations

import msgspec

from common.messages.base import Message


class Health(Message, frozen=True, kw_only=True):
    """Rates, drops, decode errors, loop lag and resources of one service process."""

    service: str
    host: str
    pid: int
    uptime_s: float
    rss_bytes: int
    cpu_percent: float
    loop_lag_p99_ms: float
    loop_lag_max_ms: float
    rx_rate_hz: dict[str, float] = msgspec.field(default_factory=dict)
    tx_rate_hz: dict[str, float] = msgspec.field(default_factory=dict)
    drops: dict[str, int] = msgspec.field(default_factory=dict)
    decode_errors: dict[str, int] = msgspec.field(default_factory=dict)
    extra: dict[str, float] = msgspec.field(default_factory=dict)
    status: str = "ok"
    config_sha256: str = ""  # of the service's effective config (file + overrides), so a recording names it
    info: dict[str, str] = msgspec.field(default_factory=dict)  # e.g. the estimator's model_id
