"""The arm controller in batch next to simulated arms on the in-process bus, with everything it publishes recorded.

`ArmRig` starts the real service from `deploy/config/arm_controller.toml` (plus `--set`-style overrides), four
`ServoArm`s behind a `SimArmPeer` (masters move with `hand_dq`, the operator's hand), and a probe session that
records every JointCommand, ControlMode, AssistEvent and ArmState.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from common import keys
from common.bus import InProcNetwork
from common.config import load_config
from common.messages import (
    ArmState,
    AssistEvent,
    AssistRequest,
    ControlMode,
    DisplayMessage,
    JointCommand,
    OperatorStop,
    TaskEvent,
)
from common.runtime import BatchContext, start_batch
from services.arm_controller.config import ArmControllerConfig
from services.arm_controller.drivers.sim import ServoArm, SimArmPeer
from services.arm_controller.node import ArmController

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "deploy/config/arm_controller.toml"
SITE = "sim"
PAIRS = ("left", "right")
ROLES = ("master", "slave")
DT = 0.005
# Gripper down with the TCP at (0.30, 0, 0.05) m: a pose the top-down approaches start from.
Q_HOME = np.array([0.0, 1.72, -1.04, 0.0, 0.98, 0.0])
OBJECT = [0.28, 0.05, 0.0]
OFFSET = [0.0, 0.0, 0.06]


class ArmRig:
    def __init__(
        self,
        overrides: Sequence[str] = (),
        *,
        q0: dict[tuple[str, str], np.ndarray] | None = None,
        coordinator: bool = True,
    ) -> None:
        self.net = InProcNetwork(SITE)
        self.arms = {
            (p, r): ServoArm(q=np.array((q0 or {}).get((p, r), Q_HOME), dtype=float), hand=r == "master")
            for p in PAIRS
            for r in ROLES
        }
        self.peer = SimArmPeer(BatchContext(self.net.session(), "sim_arms"), self.arms, DT)
        self.probe = self.net.session()
        self.commands: list[JointCommand] = []
        self.modes: list[ControlMode] = []
        self.events: list[AssistEvent] = []
        self.states: list[ArmState] = []
        self.probe.subscribe(keys.joint_command(SITE, "*", "*"), JointCommand, lambda k, m: self.commands.append(m))
        self.probe.subscribe(keys.control_mode(SITE, "*"), ControlMode, lambda k, m: self.modes.append(m))
        self.probe.subscribe(keys.assist_episode(SITE, "*"), AssistEvent, self._on_event)
        self.probe.subscribe(keys.arm_state(SITE, "*", "*"), ArmState, lambda k, m: self.states.append(m))
        self.token = self.probe.liveliness_token(keys.liveliness(SITE, "coordinator")) if coordinator else None
        self.cfg = load_config(CONFIG, ArmControllerConfig, list(overrides))
        self.svc = start_batch(ArmController, self.cfg, self.net)
        self.node: ArmController = self.svc.service  # type: ignore[assignment]

    def _on_event(self, _key: str, msg: AssistEvent) -> None:
        if msg.source == "arm_controller":
            self.events.append(msg)

    @property
    def now_ns(self) -> int:
        return self.net.clock.now_ns()

    def run(self, seconds: float) -> None:
        self.net.run_for(seconds)

    def mode(self, pair: str) -> ControlMode | None:
        return next((m for m in reversed(self.modes) if m.pair == pair), None)

    def run_until_mode(self, pair: str, mode: str, timeout_s: float = 5.0) -> ControlMode:
        for _ in range(round(timeout_s / DT)):
            m = self.mode(pair)
            if m is not None and m.mode == mode:
                return m
            self.run(DT)
        raise AssertionError(f"pair {pair} never reached {mode}; modes: {[(m.mode, m.reason) for m in self.modes]}")

    def start_manual(self) -> None:
        for pair in PAIRS:
            self.run_until_mode(pair, "manual")

    def request(self, pair: str, episode_id: str, *, p_object=OBJECT, offset=OFFSET, age_s=0.0, key_pair=None):
        req = AssistRequest(
            t_ns=self.now_ns,
            episode_id=episode_id,
            pair=pair,
            object_name="red_block",
            p_object=list(p_object),
            target_t_ns=self.now_ns - round(age_s * 1e9),
            approach_offset=list(offset),
            policy="test",
        )
        self.probe.publish(keys.assist_request(SITE, key_pair or pair), req)

    def stop(self, active: bool = True, source: str = "pedal", reason: str = "test") -> int:
        t = self.now_ns
        self.probe.publish(keys.operator_stop(SITE), OperatorStop(t_ns=t, source=source, active=active, reason=reason))
        return t

    def task_event(self, kind: str) -> None:
        msg = TaskEvent(t_ns=self.now_ns, participant="P01", group="C", task=1, trial=1, kind=kind)
        self.probe.publish(keys.task_events(SITE), msg)

    def display_cue(self, pair: str) -> None:
        msg = DisplayMessage(t_ns=self.now_ns, level="assist", text="assist", pair=pair, cue="vibrate")
        self.probe.publish(keys.operator_display(SITE), msg)

    def episode(self, episode_id: str) -> list[AssistEvent]:
        return [e for e in self.events if e.episode_id == episode_id]

    def run_until_event(self, episode_id: str, state: str, timeout_s: float = 5.0) -> AssistEvent:
        for _ in range(round(timeout_s / DT)):
            hit = [e for e in self.episode(episode_id) if e.state == state]
            if hit:
                return hit[0]
            self.run(DT)
        raise AssertionError(
            f"episode {episode_id} never {state}: {[(e.state, e.reason) for e in self.episode(episode_id)]}"
        )

    def sent(self, pair: str, role: str, source: str | None = None, after_ns: int = 0) -> list[JointCommand]:
        return [
            c
            for c in self.commands
            if c.pair == pair and c.role == role and c.t_ns > after_ns and (source is None or c.source == source)
        ]


def q_of(commands: Sequence[JointCommand]) -> np.ndarray:
    return np.array([c.q for c in commands])


def max_step(commands: Sequence[JointCommand]) -> float:
    """The largest per-joint change between consecutive commands (rad)."""
    q = q_of(commands)
    return float(np.abs(np.diff(q, axis=0)).max()) if len(q) > 1 else 0.0
