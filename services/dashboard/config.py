"""The dashboard's typed configuration (`deploy/config/dashboard.toml`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import msgspec

from common.config import ConfigError, ServiceConfig, load_config

REPO_ROOT = Path(__file__).resolve().parents[2]
Probability = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Hz = Annotated[float, msgspec.Meta(gt=0.0, le=60.0)]
Seconds = Annotated[float, msgspec.Meta(gt=0.0, le=3600.0)]


class HttpConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Where the page is served. Loopback by default: the stop button must not be reachable from the network."""

    host: str = "127.0.0.1"
    port: Annotated[int, msgspec.Meta(ge=0, le=65535)] = 8470  # 0 = any free port (tests)
    push_hz: Annotated[float, msgspec.Meta(ge=10.0, le=60.0)] = 10.0  # view updates per client per second
    max_clients: Annotated[int, msgspec.Meta(ge=1, le=64)] = 8  # live streams (SSE) at once; more get 503
    keepalive_s: Seconds = 10.0  # an SSE comment when nothing changed, so proxies and browsers keep the stream


class CameraConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The task camera shown large in the operator view: the colour of an RgbdFrame, downscaled to JPEG."""

    camera_id: str = "overhead"
    source: Literal["any", "raw", "sim"] = "any"  # raw: keys.rgbd; sim: keys.sim_rgbd_camera; any: both
    fps: Hz = 5.0  # re-encodes per second; the newest frame wins, the others are dropped
    max_width: Annotated[int, msgspec.Meta(ge=64, le=4096)] = 640
    jpeg_quality: Annotated[int, msgspec.Meta(ge=10, le=100)] = 70


class ViewConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """What the views show and for how long."""

    operator: str = "*"  # the estimator's operator key segment; '*' follows whoever is estimated
    timeline_s: Seconds = 60.0  # length of the experimenter's timelines
    banner_linger_s: Seconds = 6.0  # how long the "assist ended" banner stays up (event time)
    notices: Annotated[int, msgspec.Meta(ge=1, le=100)] = 5  # display messages kept for the operator
    episodes: Annotated[int, msgspec.Meta(ge=1, le=1000)] = 50  # episodes kept in the experimenter's list
    rewind_s: Seconds = 2.0  # an event this far before the newest one starts a new session (a replay restarted)
    health_stale_s: Seconds = 3.0  # a service whose report lags the newest report by this much is stale
    sound: bool = False  # the page's beep toggle starts in this position


class DashboardConfig(ServiceConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """`deploy/config/dashboard.toml`. θ comes from here when set, else from the coordinator's file."""

    http: HttpConfig = msgspec.field(default_factory=HttpConfig)
    camera: CameraConfig = msgspec.field(default_factory=CameraConfig)
    view: ViewConfig = msgspec.field(default_factory=ViewConfig)
    theta: Probability | None = None
    coordinator_config: str = "deploy/config/coordinator.toml"


def resolve_theta(cfg: DashboardConfig) -> tuple[float, str]:
    """(θ, where it came from): the dashboard's own value, else the coordinator's config file."""
    if cfg.theta is not None:
        return cfg.theta, "dashboard config"
    from services.coordinator.config import CoordinatorConfig  # the coordinator's schema validates its file

    path = Path(cfg.coordinator_config)
    if not path.is_absolute() and not path.exists():
        path = REPO_ROOT / path
    if not path.exists():
        raise ConfigError(
            f"coordinator_config {cfg.coordinator_config!r} does not exist; set it to the coordinator's TOML "
            "or give theta in the dashboard config"
        )
    return load_config(path, CoordinatorConfig).affect.theta, str(cfg.coordinator_config)
