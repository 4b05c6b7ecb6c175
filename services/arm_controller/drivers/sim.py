"""The sim arm backend: an `ArmDriver` whose cable is the bus, and a small simulated arm for the other end.

`SimArm` reads the simulated arm's encoders (`ArmState` on `keys.sim_arm_joints(site, pair, role)`) and
writes targets (`JointCommand` on `keys.sim_arm_target(site, pair, role)`): a joint frame carries `q` and no
`gripper_m`, a gripper frame `gripper_m` and an empty `q`, like the real arm's separate CAN frames.

The driver interface is synchronous and its factory takes only (config, clock), so the bus comes in
separately: build the driver
with `make_arm_driver(config)`, then `bind(ctx, pair)` it to the service context before `connect()`. It
reads and writes through the context, so its handler runs on the service thread like every other one.

The link carries no mode or enable frames: modes and enable are kept by the driver and reported in its
state; a master is driven only by the targets it receives (`can_drive_master` is configurable, true by
default). An emergency stop sends one target at the arm's measured pose, which a simulated servo holds.

`SimArmPeer` is the simulated end of the link for tests and benchmarks: first-order servos that follow their
targets, and masters that move with an operator's hand velocity when no target drives them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Self

import numpy as np

from common import keys
from common.bus import Mode, Subscription
from common.messages import ArmState as ArmStateMessage
from common.messages import JointCommand

from .base import ArmDriver, ArmDriverConfig, Clock
from .errors import ArmConnectionError, ArmNotConnectedError
from .registry import register_arm_backend
from .state import ArmCapabilities, ArmFault, ArmMode, ArmRole, ArmState, modes_for_role

if TYPE_CHECKING:
    from common.runtime import ServiceContext

_FAULTS = {f.value: f for f in ArmFault}


class SimArmConfig(ArmDriverConfig, frozen=True, kw_only=True):
    """One simulated arm; its pair comes from `SimArm.bind`."""

    has_gripper: bool = True
    can_drive_master: bool = True
    command_rate_hz_max: float = 1000.0
    stale_after_s: float = 0.1

    def __post_init__(self) -> None:
        if not self.stale_after_s > 0:
            raise ValueError(f"sim arm config: stale_after_s = {self.stale_after_s} must be > 0")
        if not self.command_rate_hz_max > 0:
            raise ValueError(f"sim arm config: command_rate_hz_max = {self.command_rate_hz_max} must be > 0")


class SimArm(ArmDriver):
    """A simulated master or slave on the bus; `bind(ctx, pair)` it before `connect()`."""

    config: SimArmConfig

    def __init__(self, config: SimArmConfig, clock: Clock | None = None) -> None:
        super().__init__(config, clock)
        drivable = config.role is ArmRole.MASTER and config.can_drive_master
        self._capabilities = ArmCapabilities(
            joint_count=config.limits.joint_count,
            has_gripper=config.has_gripper,
            can_drive_master=drivable,
            command_rate_hz_max=config.command_rate_hz_max,
            gripper_opening_max_m=config.limits.gripper_max_m,
            modes=modes_for_role(config.role, drivable),
        )
        self._ctx: ServiceContext | None = None
        self._pair = ""
        self._sub: Subscription | None = None
        self._latest: tuple[int, ArmStateMessage] | None = None
        self._keys = ("", "")  # joints, target: fixed by bind()
        # the state built from the latest frame, and what else it depends on: reads between frames reuse it
        self._state: tuple[tuple[bool, bool, ArmMode, bool], ArmState] | None = None

    @property
    def capabilities(self) -> ArmCapabilities:
        return self._capabilities

    def bind(self, ctx: ServiceContext, pair: str) -> Self:
        """Attach the driver to a service context and the pair whose sim keys it uses; the clock becomes ctx's."""
        if self.is_connected:
            raise ArmConnectionError(f"{self._name()} is connected; bind it before connect()")
        self._ctx, self._pair = ctx, pair
        self._clock = ctx.now_ns
        role = self.role.value
        self._keys = (keys.sim_arm_joints(ctx.site, pair, role), keys.sim_arm_target(ctx.site, pair, role))
        return self

    @property
    def joints_key(self) -> str:
        self._bound()
        return self._keys[0]

    @property
    def target_key(self) -> str:
        self._bound()
        return self._keys[1]

    def _bound(self) -> ServiceContext:
        if self._ctx is None:
            raise ArmNotConnectedError(
                f"sim {self._name()} has no bus: call bind(ctx, pair) with the service context before connect()"
            )
        return self._ctx

    def _on_joints(self, _key: str, msg: ArmStateMessage) -> None:
        self._latest = (self._clock(), msg)
        self._state = None

    def _open(self) -> None:
        ctx = self._bound()
        self._latest, self._state = None, None
        self._sub = ctx.subscribe(self.joints_key, ArmStateMessage, self._on_joints, mode=Mode.LATEST, capacity=1)

    def _close(self) -> None:
        if self._sub is not None:
            self._sub.close()
            self._sub = None

    def _read_state(self) -> ArmState:
        if self._latest is None:
            raise ArmConnectionError(f"no joint state from the simulated {self._name()} on {self.joints_key} yet")
        stamp_ns, msg = self._latest
        stale = self._clock() - stamp_ns > self.config.stale_after_s * 1e9
        depends = (stale, self.is_estopped, self.commanded_mode, self._enabled)
        if self._state is not None and self._state[0] == depends:
            return self._state[1]  # immutable: the same frame read again gives the same state
        faults = {_FAULTS.get(e, ArmFault.OTHER) for e in msg.errors}
        if stale:
            faults.add(ArmFault.FEEDBACK_STALE)
        if self.is_estopped:
            faults.add(ArmFault.EMERGENCY_STOP)
        state = ArmState(
            stamp_ns=stamp_ns,
            joint_positions=np.array(msg.q, dtype=np.float64),
            joint_velocities=np.array(msg.dq, dtype=np.float64),
            gripper_opening_m=msg.gripper_m,
            mode=self.commanded_mode,  # the link has no mode frames: the mode is what this driver set
            enabled=self._enabled and msg.enabled,
            faults=frozenset(faults),
        )
        self._state = (depends, state)
        return state

    def _put(self, q: list[float], gripper_m: float | None) -> None:
        cmd = JointCommand(t_ns=self._clock(), pair=self._pair, role=self.role.value, q=q, gripper_m=gripper_m)
        self._bound().publish(self._keys[1], cmd)

    def _send_joints(self, q: np.ndarray) -> None:
        self._put(q.tolist(), None)

    def _send_gripper(self, opening_m: float, effort: float) -> None:
        self._put([], opening_m)  # a gripper frame: no joint target in it, as on the real arm's bus

    def _send_mode(self, mode: ArmMode) -> None:
        """Nothing travels: the simulated arm follows whatever targets it gets."""

    def _send_enable(self, enabled: bool) -> None:
        """Nothing travels: the simulated arm is always powered."""

    def _send_emergency_stop(self) -> None:
        if self._latest is not None:
            self._put(list(self._latest[1].q), None)  # the servo freezes where the arm is, as a braking arm would

    def _send_resume(self) -> None:
        """Nothing travels: the next target moves the arm again."""


register_arm_backend("sim", SimArmConfig, SimArm)


@dataclass
class ServoArm:
    """A simulated arm: its joints follow the latest target as a first-order servo (time constant `tau_s`,
    speed at most `v_max`). A master (`hand`) with no target for `release_s` moves with the operator's `hand_dq`."""

    q: np.ndarray
    hand: bool = False
    tau_s: float = 0.02
    v_max: float = 3.0
    release_s: float = 0.03
    gripper_m: float = 0.0
    hand_dq: np.ndarray = field(default_factory=lambda: np.zeros(6))
    hand_gripper_m_s: float = 0.0
    paused: bool = False  # stops publishing (a cable pulled, for watchdog tests)
    target: np.ndarray | None = None
    gripper_target: float | None = None
    target_t_ns: int = 0
    dq: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def on_target(self, cmd: JointCommand, now_ns: int) -> None:
        if cmd.q:
            self.target = np.array(cmd.q, dtype=np.float64)
            self.target_t_ns = now_ns
        if cmd.gripper_m is not None:
            self.gripper_target = cmd.gripper_m

    def step(self, dt: float, now_ns: int) -> None:
        driven = self.target is not None and (not self.hand or now_ns - self.target_t_ns <= self.release_s * 1e9)
        if driven:
            step = (self.target - self.q) * min(1.0, dt / self.tau_s)
            dq = np.clip(step / dt, -self.v_max, self.v_max)
        else:
            dq = np.asarray(self.hand_dq, dtype=np.float64)
        self.q = self.q + dq * dt
        self.dq = dq
        if self.gripper_target is not None and (driven or not self.hand):
            self.gripper_m += (self.gripper_target - self.gripper_m) * min(1.0, dt / self.tau_s)
        else:
            self.gripper_m = min(0.08, max(0.0, self.gripper_m + self.hand_gripper_m_s * dt))


class SimArmPeer:
    """The simulator's end of the sim arm links: publishes each arm's state every `period_s`, takes targets."""

    def __init__(self, ctx: ServiceContext, arms: dict[tuple[str, str], ServoArm], period_s: float = 0.005):
        self.ctx = ctx
        self.arms = arms
        self._dt = period_s
        for (pair, role), arm in arms.items():
            ctx.subscribe(
                keys.sim_arm_target(ctx.site, pair, role),
                JointCommand,
                lambda _k, cmd, arm=arm: arm.on_target(cmd, ctx.now_ns()),
                mode=Mode.FIFO,
                capacity=64,
            )
        ctx.every(period_s, self._tick)

    def _tick(self, now_ns: int) -> None:
        for (pair, role), arm in self.arms.items():
            arm.step(self._dt, now_ns)
            if arm.paused:
                continue
            self.ctx.publish(
                keys.sim_arm_joints(self.ctx.site, pair, role),
                ArmStateMessage(
                    t_ns=now_ns,
                    pair=pair,
                    role=role,
                    q=arm.q.tolist(),
                    dq=arm.dq.tolist(),
                    gripper_m=arm.gripper_m,
                    mode="sim",
                    enabled=True,
                ),
            )
