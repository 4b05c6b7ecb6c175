"""The dashboard service: binds DashboardCore to the bus and serves the views over HTTP (127.0.0.1 by default).

Reads, never commands, except the operator's stop: estimates, assist events, display messages, control modes,
task events, stops, health reports, sensor status, liveliness and the task camera; publishes OperatorStop
(source "dashboard") when the page's stop or release button is pressed. Works the same on a replay's bus.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from common import keys
from common.bus import Mode
from common.images import ImageDecodeError
from common.messages import (
    AffectEstimate,
    AssistEvent,
    ControlMode,
    DisplayMessage,
    Health,
    Message,
    OperatorStop,
    RgbdFrame,
    SensorStatus,
    TaskEvent,
)
from common.runtime import Service, ServiceContext
from services.dashboard.camera import view_jpeg
from services.dashboard.config import DashboardConfig, resolve_theta
from services.dashboard.core import DashboardCore
from services.dashboard.hub import ViewHub
from services.dashboard.server import DashboardHttpServer

WILD = keys.WILD
STOP_SOURCE = "dashboard"


class Dashboard(Service):
    """The live dashboard: operator view (camera, assist banner, stop) and experimenter view (timelines, health)."""

    name = "dashboard"
    Config = DashboardConfig

    def __init__(self, config: DashboardConfig):
        super().__init__(config)
        self.config: DashboardConfig = config
        self.server: DashboardHttpServer | None = None
        self._frame: RgbdFrame | None = None
        self._camera_seq = 0

    def start(self, ctx: ServiceContext) -> None:
        self.ctx = ctx
        cfg, site = self.config, ctx.site
        theta, theta_source = resolve_theta(cfg)
        self.core = core = DashboardCore(cfg, site, theta, theta_source)
        self.hub = ViewHub(cfg.http.max_clients)

        def events(key: str, schema: type[Message], handler: Callable[[Any], bool | None]) -> None:
            # every transition matters for the banner and the episode list: FIFO, and push at once when urgent
            ctx.subscribe(key, schema, lambda _k, m: self._urgent(handler(m)), mode=Mode.FIFO, capacity=64)

        events(keys.assist_episode(site, WILD), AssistEvent, core.on_assist)
        events(keys.operator_display(site), DisplayMessage, core.on_display)
        events(keys.control_mode(site, WILD), ControlMode, core.on_mode)
        events(keys.operator_stop(site), OperatorStop, core.on_stop)
        events(keys.task_events(site), TaskEvent, core.on_task)
        # streams: under load the oldest samples go
        affect = keys.affect(site, cfg.view.operator)
        ctx.subscribe(affect, AffectEstimate, lambda _k, m: self._urgent(core.on_affect(m)), capacity=32)
        ctx.subscribe(keys.health(site, WILD), Health, lambda _k, m: core.on_health(m), capacity=64)
        ctx.subscribe(keys.sensor_status(site, WILD), SensorStatus, lambda _k, m: core.on_sensor(m), capacity=32)
        ctx.watch_liveliness(keys.liveliness(site, WILD), lambda k, alive: core.on_liveliness(k, alive))
        for key in self._camera_keys(site):
            ctx.subscribe(key, RgbdFrame, self._on_frame, capacity=1)
        ctx.every(1.0 / cfg.http.push_hz, self._on_push)
        ctx.every(1.0 / cfg.camera.fps, self._on_camera_tick)
        http = cfg.http
        self.server = DashboardHttpServer(http.host, http.port, self.hub, self._request_stop, http.keepalive_s)
        self.server.start()
        self._push()
        ctx.log.info("dashboard on %s (experimenter view: %sexperimenter), θ = %g from %s",
                     self.server.url, self.server.url, theta, theta_source)  # fmt: skip

    def _camera_keys(self, site: str) -> list[str]:
        cam = self.config.camera
        raw, sim = keys.rgbd(site, cam.camera_id), keys.sim_rgbd_camera(site, cam.camera_id)
        return {"raw": [raw], "sim": [sim], "any": [raw, sim]}[cam.source]

    def _urgent(self, urgent: bool | None) -> None:
        if urgent:
            self._push()

    def _push(self) -> None:
        core = self.core
        self.hub.publish(core.view(), core.points(), core.timeline.epoch)

    def _on_push(self, _now_ns: int) -> None:
        self.core.on_tick()
        if self.core.dirty:
            self._push()

    def _on_frame(self, _key: str, frame: RgbdFrame) -> None:
        self._frame = frame  # encoded at the camera rate: the newest frame wins

    def _on_camera_tick(self, _now_ns: int) -> None:
        frame, self._frame = self._frame, None
        if frame is None:
            return
        cam = self.config.camera
        try:
            jpeg, w, h = view_jpeg(frame, cam.max_width, cam.jpeg_quality)
        except ImageDecodeError as exc:
            self.core.on_camera_error(f"{frame.camera_id} frame {frame.seq}: {exc}")
            return
        self._camera_seq += 1
        self.hub.set_camera(self._camera_seq, jpeg)
        self.core.on_camera(self._camera_seq, w, h, frame.t_ns)

    def _request_stop(self, active: bool, reason: str) -> None:
        """From an HTTP thread: published on the service thread."""
        ctx = self.ctx
        default = "operator pressed stop on the dashboard" if active else "operator released the stop on the dashboard"

        def publish() -> None:
            stop = OperatorStop(t_ns=ctx.now_ns(), source=STOP_SOURCE, active=active, reason=reason or default)
            ctx.log.warning("operator stop %s: %s", "ACTIVE" if active else "released", stop.reason)
            ctx.publish(keys.operator_stop(ctx.site), stop)

        ctx.call_soon(publish)

    def stop(self) -> None:
        if self.server is not None:
            self.server.close()

    def health_extra(self) -> dict[str, float]:
        hub = self.hub
        return {
            "clients": float(hub.clients),
            "frames_sent": float(hub.frames_sent),
            "versions_skipped": float(hub.versions_skipped),
            "timeline_points": float(len(self.core.timeline)),
            "camera_frames": float(self._camera_seq),
            "camera_decode_errors": float(self.core.camera_decode_errors),
        }
