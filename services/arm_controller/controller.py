"""The arm controller's core: both pairs, the stop latch and the episode interruptions, on messages and event time.

Inputs are decoded messages, liveliness changes and arm states with the event time they are handled at;
outputs accumulate in an outbox (`take()`): joint commands, driver actions, ControlMode and AssistEvent
messages, in the order they must be carried out. Nothing here reads a clock, sleeps or touches a device.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from common.messages import ArmState, AssistEvent, AssistRequest, DisplayMessage, OperatorStop, TaskEvent
from services.arm_controller.config import ArmControllerConfig
from services.arm_controller.handover import AssistRefusal, PairMode, check_request
from services.arm_controller.pair import SOURCE, ArmAction, ArmSpec, Output, PairControl
from services.arm_controller.planning import ApproachPlanner
from services.arm_controller.relay import ManualRelay, PairCalibration
from services.arm_controller.safety import SafetyMonitor

TRIAL_END_KINDS = frozenset({"end", "exit", "stop"})
ROLES = ("master", "slave")


class ArmControllerCore:
    """Manual relay and assist episodes for every configured pair, with safety stops over all of them."""

    def __init__(
        self,
        config: ArmControllerConfig,
        specs: Mapping[tuple[str, str], ArmSpec],
        planners: Mapping[str, ApproachPlanner],
    ) -> None:
        """`specs` by (pair, role) and one planner per enabled pair (held to that pair's slave limits)."""
        self.cfg = config
        self.safety = SafetyMonitor(config.safety.estop_sources)
        self.coordinator_alive = False
        self._out: list[Output] = []
        self.pairs: dict[str, PairControl] = {}
        for pair, pc in config.pairs.items():
            if not pc.enabled:
                continue
            master, slave = specs[(pair, "master")], specs[(pair, "slave")]
            calibration = PairCalibration(
                signs=_array(pc.signs),
                offsets=_array(pc.offsets_rad),
                gripper_scale=pc.gripper.scale,
                gripper_offset_m=pc.gripper.offset_m,
                gripper_max_m=slave.gripper_max_m,
            )
            relay = ManualRelay(calibration, config.relay.align_threshold_rad, config.relay.ramp_s)
            self.pairs[pair] = PairControl(pair, relay, master, slave, config, planners[pair], self._out)

    def take(self) -> list[Output]:
        """Everything to carry out since the last call, in order."""
        out = list(self._out)
        self._out.clear()
        return out

    def tick(self, now_ns: int, states: Mapping[tuple[str, str], ArmState | None]) -> None:
        """One control cycle over every pair."""
        for pair, control in self.pairs.items():
            control.tick(now_ns, states.get((pair, "master")), states.get((pair, "slave")))

    def on_assist_request(self, key_pair: str, req: AssistRequest, now_ns: int) -> None:
        a = self.cfg.assist
        refusal = check_request(req, key_pair, frozenset(self.pairs), now_ns, a.target_max_age_s, a.target_future_s)
        if refusal is None:  # the pair is one of ours: check_request refuses any other
            self.pairs[req.pair].request(req, now_ns, self.safety.reason() if self.safety.active else None)
        else:
            self._refuse(req, refusal, now_ns, self.pairs.get(req.pair))

    def _refuse(self, req: AssistRequest, refusal: AssistRefusal, now_ns: int, control: PairControl | None) -> None:
        if control is not None:
            control.counts.refuse(refusal.code.value)
        self._out.append(
            AssistEvent(
                t_ns=now_ns,
                episode_id=req.episode_id,
                pair=req.pair,
                state="refused",
                reason=refusal.reason,
                source=SOURCE,
                object_name=req.object_name,
                policy=req.policy,
            )
        )

    def on_operator_stop(self, msg: OperatorStop, now_ns: int) -> None:
        change = self.safety.on_stop(msg)
        if change is None:
            return
        if change.kind == "released":
            if change.estop:
                self._all_arms("resume")
            for control in self.pairs.values():
                control.release(now_ns, change.estop)
            return
        code = "safety_stop" if change.estop else "operator_stop"
        for control in self.pairs.values():
            control.stop(
                now_ns,
                f"{code}: {change.reason}",
                latched=True,
                estop=change.estop,
                phase="estop" if change.estop else "stop",
            )
        if change.estop:
            self._all_arms("estop")

    def _all_arms(self, kind: str) -> None:
        for pair in self.pairs:
            for role in ROLES:
                self._out.append(ArmAction(pair, role, kind))

    def on_task_event(self, ev: TaskEvent, now_ns: int) -> None:
        if ev.kind in TRIAL_END_KINDS:
            for control in self.pairs.values():
                control.abort(now_ns, f"trial_end: task event {ev.kind!r} (task {ev.task}, trial {ev.trial})")

    def on_coordinator(self, alive: bool, now_ns: int) -> None:
        was, self.coordinator_alive = self.coordinator_alive, alive
        if was and not alive:
            name = self.cfg.assist.coordinator_service
            for control in self.pairs.values():
                control.abort(now_ns, f"coordinator_lost: liveliness of {name!r} lost during the episode")

    def on_assist_event(self, ev: AssistEvent, now_ns: int) -> None:
        """The coordinator may end an episode itself: aborted (it ran too long) or completed (its sub-goal was
        achieved or moved on). Either way the episode is over, and the operator has been told so: a trajectory
        still running for it brakes and the pair returns to manual."""
        if ev.source == SOURCE or ev.state not in ("aborted", "completed"):
            return
        control = self.pairs.get(ev.pair)
        if control is not None and control.execution is not None and control.execution.episode_id == ev.episode_id:
            cause = "coordinator_abort" if ev.state == "aborted" else "coordinator_completed"
            control.abort(now_ns, f"{cause}: {ev.reason}" if ev.reason else cause)

    def on_display(self, msg: DisplayMessage, now_ns: int) -> None:
        if msg.cue != "vibrate" or self.safety.active:
            return
        for pair, control in self.pairs.items():
            if msg.pair in ("", pair):
                control.cue(now_ns)

    def on_driver_error(self, pair: str, role: str, text: str, now_ns: int) -> None:
        control = self.pairs.get(pair)
        if control is not None:
            control.fault(now_ns, role, text)

    def accepts_commands(self, pair: str) -> bool:
        """False once a driver of the pair failed: the rest of that cycle's commands are dropped."""
        control = self.pairs.get(pair)
        return control is not None and not control.faulted

    def mode(self, pair: str) -> PairMode:
        return self.pairs[pair].mode


def _array(values: tuple[float, ...] | tuple[int, ...]) -> np.ndarray:
    return np.asarray(values, dtype=float)
