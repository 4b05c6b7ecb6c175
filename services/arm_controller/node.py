"""The arm controller service: binds the core to the bus and to one driver per (pair, role).

Every control cycle (a 200 Hz timer) reads each arm, publishes its `ArmState`, runs the core, and carries out
its outputs in order: joint commands go to the driver and, as sent, onto `keys.joint_command` for recording;
driver actions switch modes, e-stop or resume; `ControlMode` and `AssistEvent` go onto their keys. A driver
that refuses a command or mode change faults its pair (stopped until a stop release); the rest keeps running.
Planning runs inside the AssistRequest handler (a few ms), so the first trajectory command goes out on the
next cycle. Mode changes of real arms wait for the arm's confirmation on this thread (PiPER: up to
`mode_timeout_s`), delaying that cycle for both pairs.
"""

from __future__ import annotations

import gc
import time
from collections import deque

import numpy as np

from common import keys
from common.bus import Mode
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
from common.runtime import LiveContext, Service, ServiceContext
from models import piper
from services.arm_controller.config import ArmControllerConfig
from services.arm_controller.controller import ArmControllerCore
from services.arm_controller.drivers import ArmDriver, ArmDriverError, ArmMode, ArmRole, make_arm_driver
from services.arm_controller.drivers.base import ArmDriverConfig
from services.arm_controller.drivers.sim import SimArm
from services.arm_controller.handover import PairMode
from services.arm_controller.kinematics import ArmKinematics
from services.arm_controller.pair import ArmAction, ArmSpec
from services.arm_controller.planning import ApproachPlanner
from services.arm_controller.workspace import BaseKeepOut

CYCLE_WINDOW = 2000  # cycle-time samples kept for the health figures
MODE_CODES = {m: i for i, m in enumerate(PairMode)}
GRIPPER_RESEND_M = 1e-6  # gripper targets closer than this to the last one sent are not re-sent


class ArmController(Service):
    """The arm controller: manual relay per pair, assist trajectories with handover, safety stops."""

    name = "arm_controller"
    Config = ArmControllerConfig
    config: ArmControllerConfig

    def start(self, ctx: ServiceContext) -> None:
        cfg = self.config
        self.ctx = ctx
        self.drivers: dict[tuple[str, str], ArmDriver] = {}
        for pair, pc in cfg.pairs.items():
            if pc.enabled:
                for role in ArmRole:
                    self.drivers[(pair, role.value)] = self._open_driver(pair, pc.driver_config(role))
        specs = {key: _spec(drv) for key, drv in self.drivers.items()}
        # per arm: its state and command keys, and the last driver state read with the message made of it
        self._arm_keys = {
            (pair, role): (keys.arm_state(ctx.site, pair, role), keys.joint_command(ctx.site, pair, role))
            for pair, role in self.drivers
        }
        self._last_read: dict[tuple[str, str], tuple[object, ArmState]] = {}
        planners = {
            pair: ApproachPlanner(_kinematics(self.drivers[(pair, "slave")].config), cfg.assist.limits)
            for pair, pc in cfg.pairs.items()
            if pc.enabled
        }
        self.core = ArmControllerCore(cfg, specs, planners)
        self._gripper_sent: dict[tuple[str, str], float] = {}
        self._cycle_ms: deque[float] = deque(maxlen=CYCLE_WINDOW)
        self._ticks = 0
        self._state_every = max(1, round(cfg.control.rate_hz / cfg.control.state_publish_hz))
        self._rate_mark = (ctx.now_ns(), {p: 0 for p in self.core.pairs})
        self.driver_errors = 0
        self.dropped_commands = 0
        site = ctx.site
        fifo = Mode.FIFO
        ctx.subscribe(keys.assist_request(site, keys.WILD), AssistRequest, self._on_request, mode=fifo, capacity=16)
        ctx.subscribe(keys.operator_stop(site), OperatorStop, self._on_stop, mode=fifo, capacity=64)
        ctx.subscribe(keys.task_events(site), TaskEvent, self._on_task, mode=fifo, capacity=64)
        ctx.subscribe(keys.operator_display(site), DisplayMessage, self._on_display, mode=fifo, capacity=16)
        ctx.subscribe(keys.assist_episode(site, keys.WILD), AssistEvent, self._on_episode, mode=fifo, capacity=64)
        ctx.watch_liveliness(keys.liveliness(site, cfg.assist.coordinator_service), self._on_coordinator)
        ctx.every(cfg.control.period_s, self._tick)
        if isinstance(ctx, LiveContext):
            # The start-up heap lives as long as the process: kept out of the cyclic GC, a full collection no
            # longer stalls the 200 Hz loop (16 ms measured before). Batch runs share their process: not there.
            gc.collect()
            gc.freeze()

    def _open_driver(self, pair: str, config: ArmDriverConfig) -> ArmDriver:
        drv = make_arm_driver(config, self.ctx.now_ns)
        if isinstance(drv, SimArm):
            drv.bind(self.ctx, pair)
        drv.connect()
        _init_modes(drv)
        return drv

    def stop(self) -> None:
        for drv in self.drivers.values():
            try:
                if drv.role is ArmRole.MASTER and drv.commanded_mode is ArmMode.MOTION_OUTPUT:
                    drv.set_mode(ArmMode.TEACH)  # hand the master back to the operator before leaving
            except ArmDriverError as exc:
                self.ctx.log.warning("could not return the %s master to teach: %s", drv.config.arm_id, exc)
            finally:
                drv.disconnect()
        # The loop has ended, so no handler runs again. Let the planners' Ruckig instances go now. A closing
        # Zenoh session may still hold this service's handler closures for a moment, and then the collection
        # at exit would miss them, and nanobind reports them leaked (seen under load).
        self.core = None  # type: ignore[assignment]

    def _on_request(self, key: str, msg: AssistRequest) -> None:
        key_pair = next((p for p in self.core.pairs if key == keys.assist_request(self.ctx.site, p)), key)
        self.core.on_assist_request(key_pair, msg, self.ctx.now_ns())
        self._carry_out(self.ctx.now_ns())

    def _on_stop(self, _key: str, msg: OperatorStop) -> None:
        self.core.on_operator_stop(msg, self.ctx.now_ns())
        self._carry_out(self.ctx.now_ns())

    def _on_task(self, _key: str, msg: TaskEvent) -> None:
        self.core.on_task_event(msg, self.ctx.now_ns())
        self._carry_out(self.ctx.now_ns())

    def _on_display(self, _key: str, msg: DisplayMessage) -> None:
        self.core.on_display(msg, self.ctx.now_ns())
        self._carry_out(self.ctx.now_ns())

    def _on_episode(self, _key: str, msg: AssistEvent) -> None:
        self.core.on_assist_event(msg, self.ctx.now_ns())
        self._carry_out(self.ctx.now_ns())

    def _on_coordinator(self, _key: str, alive: bool) -> None:
        self.core.on_coordinator(alive, self.ctx.now_ns())
        self._carry_out(self.ctx.now_ns())

    def _tick(self, now_ns: int) -> None:
        t0 = time.perf_counter()
        states = {key: self._read(key, drv) for key, drv in self.drivers.items()}
        if self._ticks % self._state_every == 0:
            for key, state in states.items():
                if state is not None:
                    self.ctx.publish(self._arm_keys[key][0], state)
        self._ticks += 1
        self.core.tick(now_ns, states)
        self._carry_out(now_ns)
        self._cycle_ms.append((time.perf_counter() - t0) * 1e3)

    def _read(self, key: tuple[str, str], drv: ArmDriver) -> ArmState | None:
        try:
            s = drv.read_state()
        except ArmDriverError:
            return None  # no frame yet: the core's watchdog sees it as missing
        last = self._last_read.get(key)
        if last is not None and last[0] is s:
            return last[1]  # the driver handed back the same (immutable) state: the same message
        msg = ArmState(
            t_ns=s.stamp_ns,
            pair=key[0],
            role=key[1],
            q=s.joint_positions.tolist(),
            dq=s.joint_velocities.tolist(),
            gripper_m=s.gripper_opening_m,
            mode=s.mode.value,
            enabled=s.enabled,
            errors=sorted(f.value for f in s.faults),
        )
        self._last_read[key] = (s, msg)
        return msg

    def _carry_out(self, now_ns: int) -> None:
        while items := self.core.take():
            for item in items:
                if isinstance(item, JointCommand):
                    self._send(item, now_ns)
                elif isinstance(item, ArmAction):
                    self._act(item, now_ns)
                elif isinstance(item, ControlMode):
                    self.ctx.publish(keys.control_mode(self.ctx.site, item.pair), item)
                elif isinstance(item, AssistEvent):
                    self.ctx.publish(keys.assist_episode(self.ctx.site, item.pair), item)

    def _send(self, cmd: JointCommand, now_ns: int) -> None:
        key = (cmd.pair, cmd.role)
        if not self.core.accepts_commands(cmd.pair):
            self.dropped_commands += 1
            return
        drv = self.drivers[key]
        try:
            drv.command_joints(np.asarray(cmd.q))
            g = cmd.gripper_m
            if (
                g is not None
                and drv.capabilities.has_gripper
                and abs(g - self._gripper_sent.get(key, -1.0)) > GRIPPER_RESEND_M
            ):
                drv.command_gripper(g, self.config.control.gripper_effort)
                self._gripper_sent[key] = g
        except ArmDriverError as exc:
            self._driver_error(cmd.pair, cmd.role, f"refused a {cmd.source} command: {exc}", now_ns)
            return
        self.ctx.publish(self._arm_keys[key][1], cmd)

    def _act(self, action: ArmAction, now_ns: int) -> None:
        drv = self.drivers[(action.pair, action.role)]
        try:
            if action.kind == "estop":
                drv.emergency_stop()
            elif action.kind == "resume":
                drv.resume()
                _init_modes(drv)
            else:
                mode = ArmMode(action.mode)
                if mode is ArmMode.MOTION_OUTPUT:
                    drv.enable()
                drv.set_mode(mode)
        except ArmDriverError as exc:
            self._driver_error(action.pair, action.role, f"{action.kind} {action.mode}: {exc}".strip(), now_ns)

    def _driver_error(self, pair: str, role: str, text: str, now_ns: int) -> None:
        self.driver_errors += 1
        self.ctx.log.error("pair %s %s driver: %s", pair, role, text)
        self.core.on_driver_error(pair, role, text, now_ns)

    def health_extra(self) -> dict[str, float]:
        now = self.ctx.now_ns()
        t_mark, marks = self._rate_mark
        dt = max(1e-9, (now - t_mark) / 1e9)
        extra: dict[str, float] = {}
        counts = {p: c.counts for p, c in self.core.pairs.items()}
        for pair, c in counts.items():
            extra[f"relay_hz_{pair}"] = round((c.relay_commands - marks[pair]) / dt, 2)
            extra[f"mode_{pair}"] = float(MODE_CODES[self.core.mode(pair)])
            extra[f"clamped_{pair}"] = float(sum(lim.clamped for lim in self.core.pairs[pair].limiters.values()))
        self._rate_mark = (now, {p: c.relay_commands for p, c in counts.items()})
        for name in ("accepted", "refused", "completed", "aborted"):
            extra[f"episodes_{name}"] = float(sum(getattr(c, name) for c in counts.values()))
        for name in ("cues_rendered", "cues_skipped"):
            extra[name] = float(sum(getattr(c, name) for c in counts.values()))
        if self._cycle_ms:
            ordered = sorted(self._cycle_ms)
            extra["cycle_mean_ms"] = round(sum(ordered) / len(ordered), 4)
            extra["cycle_p99_ms"] = round(ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))], 4)
            extra["cycle_max_ms"] = round(ordered[-1], 4)
        extra["driver_errors"] = float(self.driver_errors)
        extra["dropped_commands"] = float(self.dropped_commands)
        extra["stop_active"] = float(self.core.safety.active)
        extra["coordinator_alive"] = float(self.core.coordinator_alive)
        return extra


def _init_modes(drv: ArmDriver) -> None:
    """A slave streams positions; a master starts as the operator's teaching input."""
    if drv.role is ArmRole.SLAVE:
        drv.enable()
        drv.set_mode(ArmMode.POSITION)
    else:
        drv.set_mode(ArmMode.TEACH)


def _spec(drv: ArmDriver) -> ArmSpec:
    limits, caps = drv.config.limits, drv.capabilities
    return ArmSpec(
        lower=np.asarray(limits.lower_rad, dtype=float),
        upper=np.asarray(limits.upper_rad, dtype=float),
        gripper_max_m=limits.gripper_max_m,
        has_gripper=caps.has_gripper,
        can_drive=drv.role is ArmRole.SLAVE or caps.can_drive_master,
    )


def _kinematics(slave: ArmDriverConfig) -> ArmKinematics:
    """The PiPER model held to the tighter of the firmware limits and the slave driver's configured limits."""
    return ArmKinematics.from_urdf(
        piper.URDF_PATH,
        tcp_parent=piper.TCP_PARENT,
        tcp_offset=piper.TCP_OFFSET,
        locked_joints=piper.FINGER_JOINTS,
        lower=np.maximum(piper.FIRMWARE_LOWER, slave.limits.lower_rad),
        upper=np.minimum(piper.FIRMWARE_UPPER, slave.limits.upper_rad),
        keep_out=BaseKeepOut(piper.MOUNT_Z, piper.BASE_COLUMN_RADIUS, piper.BASE_COLUMN_TOP),
        postures=piper.TOP_DOWN_POSTURES,
    )
