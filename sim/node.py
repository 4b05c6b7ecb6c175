"""The simulator as a service: the world, the simulated operator and every simulated device on the bus.

Live (`asa sim run`, started by deploy/up.sh) it steps in real time; in batch (`asa sim study`) the same
service runs on the in-process bus under a virtual clock, as fast as the machine allows.
"""

from __future__ import annotations

from typing import Any

import msgspec

from common import keys
from common.bus import Mode
from common.config import ServiceConfig
from common.messages import AssistEvent, ControlMode, DisplayMessage, JointCommand, Message
from common.runtime import Service, ServiceContext
from sim.session import SessionPlan, SimSession


class ScriptedState(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    from_s: float
    to_s: float
    state: str


class Fault(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    from_s: float
    to_s: float
    device: str  # polar-left | polar-right | radar | face
    fault: str  # disconnect | flatline | clipping | dropout (polar), silent (radar), lost (face)


class SimConfig(ServiceConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    participant: str = "p01"
    group: str = "C"
    seed: int = 1
    tasks: list[int] = msgspec.field(default_factory=lambda: [1, 2, 3])
    trials_per_task: int = 3
    rest_s: float = 5.0
    lead_in_s: float = 1.0  # rest before the first trial (the neutral-state baseline)
    traits: dict[str, float] = msgspec.field(default_factory=dict)  # fixed operator traits by name
    physics_hz: float = 100.0
    signal_hz: float = 10.0  # the forearm and radar signals are synthesised in chunks of 1/signal_hz
    camera_hz: float = 15.0
    face_hz: float = 10.0
    arm_state_hz: float = 100.0
    ppg_rate_hz: float = 55.0  # the Verity's PPG: 55 Hz, or 135 Hz (the sensor hub's polar config must agree)
    frames: str = "compressed"  # compressed | raw
    scripted_states: list[ScriptedState] = msgspec.field(default_factory=list)
    faults: list[Fault] = msgspec.field(default_factory=list)
    repeat: bool = False  # start the schedule again when it is done (a demo that runs forever)


def session_plan(cfg: SimConfig, site: str) -> SessionPlan:
    return SessionPlan(
        site=site, participant=cfg.participant, group=cfg.group, seed=cfg.seed, tasks=tuple(cfg.tasks),
        trials_per_task=cfg.trials_per_task, rest_s=cfg.rest_s, signal_hz=cfg.signal_hz, camera_hz=cfg.camera_hz,
        face_hz=cfg.face_hz, arm_state_hz=cfg.arm_state_hz, frames=cfg.frames, lead_in_s=cfg.lead_in_s,
        ppg_rate_hz=cfg.ppg_rate_hz,
        traits=dict(cfg.traits),
        scripted_states=[(s.from_s, s.to_s, s.state) for s in cfg.scripted_states],
        faults=[(f.from_s, f.to_s, f.device, f.fault) for f in cfg.faults],
    )  # fmt: skip


class Simulator(Service):
    """Steps the session at `physics_hz`; publishes what the simulated hardware emits."""

    name = "sim"
    Config = SimConfig

    def start(self, ctx: ServiceContext) -> None:
        cfg: SimConfig = self.config  # type: ignore[assignment]
        self.ctx = ctx
        self.session = SimSession(session_plan(cfg, ctx.site), ctx.now_ns())
        self._pubs: dict[str, Any] = {}
        site = ctx.site
        ctx.subscribe(keys.sim_arm_target(site, "*", "*"), JointCommand, self.on_target, mode=Mode.FIFO, capacity=512)
        inputs = (  # what the session hears from the rest of the system (self.session is replaced on a repeat)
            (keys.assist_episode(site, "*"), AssistEvent, "on_assist_event"),
            (keys.control_mode(site, "*"), ControlMode, "on_control_mode"),
            (keys.operator_display(site), DisplayMessage, "on_display"),
        )
        for key, schema, method in inputs:
            handler = lambda _k, m, method=method: getattr(self.session, method)(m)  # noqa: E731
            ctx.subscribe(key, schema, handler, mode=Mode.FIFO, capacity=64)
        ctx.every(1.0 / cfg.physics_hz, self.tick)

    def on_target(self, key: str, cmd: JointCommand) -> None:
        self.session.on_joint_command(key.rsplit("/", 2)[-2], cmd)

    def tick(self, now_ns: int) -> None:
        for key, msg in self.session.step(now_ns):
            self._publish(key, msg)
        if self.session.done and self.config.repeat:  # type: ignore[attr-defined]
            self.session = SimSession(self.session.plan, now_ns)

    def _publish(self, key: str, msg: Message) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._pubs[key] = self.ctx.publisher(key, type(msg))
        pub.put(msg)

    @property
    def done(self) -> bool:
        return self.session.done

    def health_extra(self) -> dict[str, float]:
        s = self.session
        return {"trials_done": float(s.trials_run), "trials_total": float(len(s.schedule)), "done": float(s.done)}
