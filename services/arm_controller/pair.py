"""One master–slave pair: manual relay, assist execution and stops, composed on event time.

`PairControl.tick` runs once per control cycle with the latest master and slave states and appends what to
do to the shared outbox: joint commands (each already through its `CommandLimiter`), mode changes for the
drivers, `ControlMode` and `AssistEvent` messages. Manual and assist commands of a pair are exclusive:
each cycle sends at most one command per arm, from whichever mode the pair is in.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from common.messages import ArmState, AssistEvent, AssistRequest, ControlMode, JointCommand
from common.time import NS_PER_S
from services.arm_controller.config import ArmControllerConfig
from services.arm_controller.execution import AssistExecution, VibrateCue
from services.arm_controller.handover import AssistRefusal, AssistRefusalCode, HandoverState, PairMode
from services.arm_controller.planning import ApproachPlanner, PlanRefusal
from services.arm_controller.relay import ManualRelay
from services.arm_controller.safety import CommandLimiter, StopRamp

SOURCE = "arm_controller"


@dataclass(frozen=True)
class ArmSpec:
    """What the core needs to know about one arm: its command range and whether it can be driven."""

    lower: np.ndarray
    upper: np.ndarray
    gripper_max_m: float = 0.08
    has_gripper: bool = True
    can_drive: bool = True  # a slave always; a master when its backend can drive it


@dataclass(frozen=True)
class ArmAction:
    """A driver action: switch an arm's mode, e-stop it, or resume it (and re-initialise its modes)."""

    pair: str
    role: Literal["master", "slave"]
    kind: Literal["mode", "estop", "resume"]
    mode: str = ""


Output = JointCommand | ControlMode | AssistEvent | ArmAction


@dataclass
class PairCounts:
    relay_commands: int = 0
    accepted: int = 0
    refused: int = 0
    completed: int = 0
    aborted: int = 0
    cues_rendered: int = 0
    cues_skipped: int = 0
    refusals: dict[str, int] = field(default_factory=dict)

    def refuse(self, code: str) -> None:
        self.refused += 1
        self.refusals[code] = self.refusals.get(code, 0) + 1


class PairControl:
    """The control of one pair; its mode is `handover.mode`."""

    def __init__(
        self,
        pair: str,
        relay: ManualRelay,
        master: ArmSpec,
        slave: ArmSpec,
        config: ArmControllerConfig,
        planner: ApproachPlanner,
        out: list[Output],
    ) -> None:
        self.pair = pair
        self.relay = relay
        self.master_spec, self.slave_spec = master, slave
        self.cfg = config
        self.planner = planner
        self.out = out
        self.handover = HandoverState(pair)
        period = config.control.period_s
        r, margin = config.relay, config.safety.limit_margin_rad
        self.limiters = {
            role: CommandLimiter(
                spec.lower,
                spec.upper,
                r.max_step_rad,
                margin_rad=margin,
                gripper_max_m=spec.gripper_max_m,
                gripper_max_step_m=r.gripper_max_step_m,
                period_s=period,
            )
            for role, spec in (("master", master), ("slave", slave))
        }
        self._watchdog_ns = r.watchdog_s * NS_PER_S
        self.execution: AssistExecution | None = None
        self.ramps: dict[str, StopRamp] = {}
        self.latched = False  # stopped until every stop is released
        self.faulted = False  # a driver refused a command: no commands until released
        self.master_driven = False
        self._reseed = False
        self._pending_cue_ns: int | None = None
        self.master: ArmState | None = None
        self.slave: ArmState | None = None
        self.counts = PairCounts()

    @property
    def mode(self) -> PairMode:
        return self.handover.mode

    def _set(self, mode: PairMode, phase: str, reason: str, now_ns: int, episode_id: str = "") -> None:
        msg = self.handover.set(mode, phase, reason, now_ns, episode_id)
        if msg is not None:
            self.out.append(msg)

    def _stale(self, role: str, state: ArmState | None, now_ns: int) -> str | None:
        if state is None:
            return f"no {role} frame yet"
        age_ns = now_ns - state.t_ns
        if age_ns > self._watchdog_ns:
            return f"no {role} frame for {age_ns / NS_PER_S:.3f} s (limit {self.cfg.relay.watchdog_s:.3f} s)"
        return None

    def _command(self, role: str, q: np.ndarray, gripper: float | None, now_ns: int, source: str) -> np.ndarray:
        limiter = self.limiters[role]
        spec = self.slave_spec if role == "slave" else self.master_spec
        q_out, g_out = limiter.limit(q, gripper if spec.has_gripper else None, now_ns)
        episode = self.execution.episode_id if self.execution is not None else ""
        self.out.append(
            JointCommand(
                t_ns=now_ns,
                pair=self.pair,
                role=role,
                q=q_out.tolist(),
                gripper_m=g_out,
                source=source,
                episode_id=episode,
            )
        )
        return q_out

    def _event(self, req: AssistRequest, state: str, reason: str, now_ns: int, progress: float = 0.0) -> None:
        self.out.append(
            AssistEvent(
                t_ns=now_ns,
                episode_id=req.episode_id,
                pair=self.pair,
                state=state,
                reason=reason,
                source=SOURCE,
                object_name=req.object_name,
                policy=req.policy,
                progress=progress,
            )
        )

    def _master_mode(self, mode: str) -> None:
        self.out.append(ArmAction(self.pair, "master", "mode", mode))

    def tick(self, now_ns: int, master: ArmState | None, slave: ArmState | None) -> None:
        """One control cycle."""
        self.master, self.slave = master, slave
        if self.handover.changes == 0:
            self._set(PairMode.ALIGNING, "startup", "start-up: waiting for master and slave frames", now_ns)
        slave_stale = self._stale("slave", slave, now_ns)
        if slave is not None and slave_stale is None and (self._reseed or not self.limiters["slave"].seeded):
            self.limiters["slave"].reseed(np.asarray(slave.q), slave.gripper_m, now_ns)
            self._reseed = False
        if self.faulted:
            return
        mode = self.mode
        if mode is PairMode.STOPPED:
            self._tick_stopped(now_ns)
        elif mode is PairMode.ASSIST:
            self._tick_assist(now_ns)
        elif mode is PairMode.MANUAL:
            self._tick_manual(now_ns)
        else:
            self._tick_aligning(now_ns)

    def _tick_manual(self, now_ns: int) -> None:
        stale = self._stale("master", self.master, now_ns) or self._stale("slave", self.slave, now_ns)
        if stale is not None:
            self._set(PairMode.HOLDING, "watchdog", f"watchdog: {stale}: the slave holds its last command", now_ns)
            return
        q, g = self.relay.target(np.asarray(self.master.q), self.master.gripper_m)
        self._command("slave", q, g, now_ns, "relay")
        self.counts.relay_commands += 1

    def _tick_aligning(self, now_ns: int) -> None:
        stale = self._stale("master", self.master, now_ns) or self._stale("slave", self.slave, now_ns)
        if stale is not None:
            if self.relay.ramping or self.mode is PairMode.HOLDING:
                self.relay.cancel_ramp()
                self._set(PairMode.HOLDING, "watchdog", f"watchdog: {stale}: the slave holds its last command", now_ns)
            else:
                self._set(PairMode.ALIGNING, "waiting", f"waiting for frames: {stale}", now_ns)
            return
        q_master = np.asarray(self.master.q)
        if not self.relay.ramping:
            gap = self.relay.gap(q_master, np.asarray(self.slave.q))
            if not self.relay.aligned(gap):
                reason = (
                    f"master–slave gap {gap.text()} above {self.relay.align_threshold_rad:.3f} rad: "
                    "move the master to the slave"
                )
                self._set(PairMode.ALIGNING, "gap", reason, now_ns)
                return
            slave = self.limiters["slave"]
            self.relay.start_ramp(slave.last_q, slave.last_gripper, now_ns)
            reason = f"aligned ({gap.text()}): ramping into relay over {self.relay.ramp_s:.2f} s"
            self._set(PairMode.ALIGNING, "ramp", reason, now_ns)
        q, g, done = self.relay.ramp_target(q_master, self.master.gripper_m, now_ns)
        self._command("slave", q, g, now_ns, "align")
        if done:
            self._set(PairMode.MANUAL, "relay", "relay engaged: master and slave aligned", now_ns)

    def _tick_assist(self, now_ns: int) -> None:
        ex = self.execution
        stale = self._stale("slave", self.slave, now_ns)
        if stale is None and ex.drive_master:
            stale = self._stale("master", self.master, now_ns)
        error = stale or ex.tracking_error(
            np.asarray(self.slave.q),
            None if self.master is None else np.asarray(self.master.q),
            self.cfg.assist.tracking_error_max_rad,
        )
        if error is not None:
            self.stop(now_ns, f"execution_error: {error}", latched=False, phase="abort")
            return
        sample = ex.sample(now_ns)
        q_slave = self._command("slave", sample.q_slave, None, now_ns, "assist")
        q_master = None
        if sample.q_master is not None:
            q_master = self._command("master", sample.q_master, None, now_ns, "assist")
        first = not ex.started
        ex.sent(q_slave, q_master)
        period_ns = self.cfg.assist.progress_period_s * NS_PER_S
        if sample.done:
            self._end_assist(now_ns)
        elif first or now_ns - ex.last_progress_ns >= period_ns:
            ex.last_progress_ns = now_ns
            self._event(ex.request, "running", "trajectory running", now_ns, sample.progress)

    def _end_assist(self, now_ns: int) -> None:
        ex = self.execution
        self._event(ex.request, "completed", "trajectory completed", now_ns, 1.0)
        self.counts.completed += 1
        self.execution = None
        if self.master_driven:
            self.master_driven = False
            self._master_mode("teach")
        reason = f"assist {ex.episode_id} completed: returning to manual"
        self._set(PairMode.ALIGNING, "after_assist", reason, now_ns)

    def _tick_stopped(self, now_ns: int) -> None:
        for role, ramp in list(self.ramps.items()):
            q, done = ramp.at(now_ns)
            self._command(role, q, None, now_ns, "stop")
            if done:
                del self.ramps[role]
        if self.master_driven and "master" not in self.ramps:
            self.master_driven = False
            self._master_mode("teach")
        if not self.ramps and not self.latched:
            self._set(PairMode.ALIGNING, "after_stop", f"returning to manual after: {self.handover.reason}", now_ns)

    def request(self, req: AssistRequest, now_ns: int, stop_reason: str | None) -> None:
        """An AssistRequest already checked for validity; refused with a reason or accepted (no command yet)."""
        refusal = self._refusal(req, now_ns, stop_reason)
        if isinstance(refusal, AssistRefusal):
            self.counts.refuse(refusal.code.value)
            self._event(req, "refused", refusal.reason, now_ns)
            return
        self.execution = refusal
        self.counts.accepted += 1
        self._event(req, "accepted", f"planned {refusal.trajectory.duration:.2f} s approach", now_ns)
        if refusal.drive_master:
            self.limiters["master"].reseed(np.asarray(self.master.q), None, now_ns)
            self.master_driven = True
            self._master_mode("motion_output")
            if self._pending_cue_ns is not None and now_ns - self._pending_cue_ns <= self.cfg.cue.pending_s * NS_PER_S:
                self._start_cue(now_ns)
        self._pending_cue_ns = None
        x, y, z = refusal.trajectory.tcp_target
        reason = f"assist {req.episode_id}: approach to {req.object_name!r}, TCP target ({x:.3f}, {y:.3f}, {z:.3f}) m"
        self._set(PairMode.ASSIST, "trajectory", reason, now_ns, req.episode_id)

    def _refusal(self, req: AssistRequest, now_ns: int, stop_reason: str | None) -> AssistRefusal | AssistExecution:
        if stop_reason is not None:
            return AssistRefusal(AssistRefusalCode.STOP_ACTIVE, stop_reason)
        if self.faulted or self.mode is not PairMode.MANUAL:
            busy = f"pair {self.pair} is {self.mode.value}" + (
                f" ({self.handover.reason})" if self.handover.reason else ""
            )
            return AssistRefusal(AssistRefusalCode.PAIR_BUSY, busy)
        if self.slave.mode != "position":
            return AssistRefusal(
                AssistRefusalCode.TRAJECTORY_MODE, f"slave reports mode {self.slave.mode!r}, not position (trajectory)"
            )
        limiter = self.limiters["slave"]
        v_max = np.asarray(self.planner.limits.v_max)
        dq0 = np.clip(limiter.velocity(), -v_max, v_max)
        plan = self.planner.plan(limiter.last_q, np.asarray(req.p_object), np.asarray(req.approach_offset), dq=dq0)
        if isinstance(plan, PlanRefusal):
            return AssistRefusal.from_plan(plan)
        ex = AssistExecution(req, plan, limiter.last_t_ns, self.relay.calibration, self.master_spec.can_drive)
        violation = ex.master_limit_violation(self.limiters["master"].lower, self.limiters["master"].upper)
        if violation is not None:
            return AssistRefusal(AssistRefusalCode.JOINT_LIMITS, violation)
        return ex

    def stop(self, now_ns: int, reason: str, *, latched: bool, estop: bool = False, phase: str = "stop") -> None:
        """Brake every arm this pair drives (no ramp for an e-stop: the backend stops) and end any episode."""
        self.relay.cancel_ramp()
        self.latched = self.latched or latched
        ex, self.execution = self.execution, None
        self.ramps = {} if estop else self._stop_ramps(ex)
        if estop:
            self._reseed = True  # an e-stopped arm halts wherever it is: clamp from the measured pose again
            self.master_driven = False  # an e-stopped master takes no mode change; resume puts it in teach
        if ex is not None:
            self.counts.aborted += 1
            self._event(ex.request, "aborted", reason, now_ns, ex.progress_at(now_ns))
        self._set(PairMode.STOPPED, phase, reason, now_ns)

    def _stop_ramps(self, ex: AssistExecution | None) -> dict[str, StopRamp]:
        ramps: dict[str, StopRamp] = {}
        for role in ("slave", "master"):
            limiter = self.limiters[role]
            if not limiter.seeded or (role == "master" and not self.master_driven):
                continue
            t0 = limiter.last_t_ns
            if ex is not None and ex.started:
                q, dq, ddq = ex.state_at(t0) if role == "slave" else ex.master_state_at(t0)
                q = limiter.last_q  # where the arm was actually sent (a cue may ride on the master)
            else:
                q, dq, ddq = limiter.last_q, limiter.velocity(), None
            if np.any(np.abs(dq) > 1e-9):
                ramps[role] = StopRamp.plan(self.planner, q, dq, ddq, t0)
        return ramps

    def abort(self, now_ns: int, reason: str) -> None:
        """End a running episode (trial end, coordinator lost or abort): brake, then return to manual."""
        if self.mode is PairMode.ASSIST:
            self.stop(now_ns, reason, latched=False, phase="abort")

    def release(self, now_ns: int, estop_was: bool) -> None:
        """Every stop released: stopped pairs go on to aligning once their ramps are done."""
        self.latched = False
        if estop_was:
            self._reseed = True
            self.master_driven = False  # resume re-initialises the master in teach
        if self.faulted:
            self.faulted = False
            self._reseed = True
            self._set(PairMode.STOPPED, "released", "driver fault released: waiting to realign", now_ns)

    def fault(self, now_ns: int, role: str, text: str) -> None:
        """A driver refused a command or mode change: stop commanding this pair until a release."""
        if self.faulted:
            return
        reason = f"driver_error: {role} arm: {text}"
        ex, self.execution = self.execution, None
        self.ramps = {}
        self.relay.cancel_ramp()
        self.faulted = self.latched = True
        if ex is not None:
            self.counts.aborted += 1
            self._event(ex.request, "aborted", reason, now_ns)
        if self.master_driven:
            self.master_driven = False
            self._master_mode("teach")
        self._set(PairMode.STOPPED, "fault", reason, now_ns)

    def cue(self, now_ns: int) -> None:
        """A "vibrate" cue: rendered on a driven master during an assist, or at the start of one soon after."""
        if not (self.cfg.cue.enabled and self.master_spec.can_drive):
            self.counts.cues_skipped += 1
            return
        if self.execution is not None and self.execution.drive_master:
            self._start_cue(now_ns)
        else:
            self._pending_cue_ns = now_ns

    def _start_cue(self, now_ns: int) -> None:
        c = self.cfg.cue
        self.execution.cue = VibrateCue(c.joint - 1, c.amplitude_rad, c.frequency_hz, c.duration_s, now_ns)
        self.counts.cues_rendered += 1
