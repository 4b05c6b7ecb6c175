"""Simulated PiPER arms: a slave that follows joint targets, a master that the operator's hand moves.

A master in teaching-input mode (0xFA) is moved by the hand and refuses position commands; switched to
motion-output mode (0xFC) it follows commands with the same servo as a slave (REFERENCE.md §Arms).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from common.messages import ArmState
from common.validation import all_finite
from sim.world.config import GRIPPER_MAX_M, MasterServoConfig, Pair, ServoConfig
from sim.world.servo import GripperServo, JointServo

MasterMode = Literal["teach", "motion"]


class MasterModeError(RuntimeError):
    """A position command to a master arm that is in teaching-input mode."""


@dataclass(frozen=True, slots=True)
class ArmReading:
    """What an arm reports: joints (rad), joint speeds (rad/s), gripper opening (m), mode, faults."""

    q: tuple[float, ...]
    dq: tuple[float, ...]
    gripper_m: float
    mode: str
    enabled: bool
    errors: tuple[str, ...] = field(default=())


def _servo_errors(servo: JointServo, bound: float) -> list[str]:
    errors = []
    e = [abs(v) for v in servo.tracking_error.tolist()]
    worst = max(range(len(e)), key=e.__getitem__)  # the first of the largest, as argmax
    if e[worst] > bound:
        errors.append(f"tracking: j{worst + 1} is {e[worst]:.2f} rad from its target (bound {bound:.2f} rad)")
    for j in servo.clamped:
        errors.append(f"target clamped: j{j + 1} target outside [{servo.lower[j]:.3f}, {servo.upper[j]:.3f}] rad")
    return errors


class _ServoedArm:
    """What a slave and a master share: joint and gripper servos, and their reading."""

    _joints: JointServo
    _gripper: GripperServo
    enabled: bool = True

    @property
    def q(self) -> np.ndarray:
        return self._joints.q.copy()

    @property
    def dq(self) -> np.ndarray:
        return self._joints.dq.copy()

    @property
    def gripper_m(self) -> float:
        return self._gripper.opening

    @property
    def mode(self) -> str:
        raise NotImplementedError

    @property
    def errors(self) -> list[str]:
        raise NotImplementedError

    def arm_state(self, t_ns: int, pair: Pair, role: Literal["master", "slave"]) -> ArmState:
        """The ArmState message a driver publishes for the arm's reading now (each arm, every step of a session)."""
        joints = self._joints
        return ArmState(
            t_ns=t_ns, pair=pair, role=role, q=joints.q.tolist(), dq=joints.dq.tolist(), gripper_m=self.gripper_m,
            mode=self.mode, enabled=self.enabled, errors=self.errors,
        )  # fmt: skip

    def reading(self) -> ArmReading:
        return ArmReading(
            tuple(self._joints.q.tolist()),
            tuple(self._joints.dq.tolist()),
            self.gripper_m,
            self.mode,
            self.enabled,
            tuple(self.errors),
        )


class SlaveArm(_ServoedArm):
    """A follower arm: joint and gripper targets in, servoed motion out (enabled at start)."""

    def __init__(
        self, pair: Pair, config: ServoConfig, limits: tuple[np.ndarray, np.ndarray], q0: np.ndarray, grip0: float
    ) -> None:
        self.pair = pair
        self._bound = config.tracking_bound_rad
        self._joints = JointServo(config, limits[0], limits[1], q0)
        self._gripper = GripperServo(config.gripper_speed_m_s, grip0)
        self.enabled = True
        self.ignored_commands = 0
        self.version = 0  # counts steps that moved the joints; caches of poses key on it

    def command(self, q: np.ndarray, gripper_m: float | None = None) -> None:
        """New joint target (rad) and, if given, gripper opening (m); ignored (and counted) while disabled."""
        if not self.enabled:
            self.ignored_commands += 1
            return
        self._joints.set_target(q)
        if gripper_m is not None:
            self._gripper.set_target(gripper_m)

    def enable(self) -> None:
        self.enabled = True
        self._joints.hold()

    def disable(self) -> None:
        """Brake to a stop where the arm is and ignore commands until enabled."""
        self.enabled = False
        self._joints.hold()
        self._gripper.set_target(self._gripper.opening)

    def set_gripper_stop(self, width_m: float | None) -> None:
        """The fingers close on an object of this width and go no further (None: nothing in the gripper)."""
        self._gripper.set_stop(width_m)

    def step(self, dt: float) -> None:
        before = self._joints.q
        self._joints.step(dt)
        self._gripper.step(dt)
        if before is not self._joints.q and before.tolist() != self._joints.q.tolist():  # a servo step makes a new q
            self.version += 1

    @property
    def mode(self) -> str:
        return "position" if self.enabled else "disabled"

    @property
    def errors(self) -> list[str]:
        errors = _servo_errors(self._joints, self._bound)
        if not self.enabled and self.ignored_commands:
            errors.append(f"disabled: {self.ignored_commands} commands ignored")
        return errors


class MasterArm(_ServoedArm):
    """A leader arm at the operator station, in teaching-input ("teach") or motion-output ("motion") mode."""

    def __init__(
        self,
        pair: Pair,
        config: MasterServoConfig,
        limits: tuple[np.ndarray, np.ndarray],
        q0: np.ndarray,
        grip0: float,
    ) -> None:
        self.pair = pair
        self._bound = config.tracking_bound_rad
        self._switch_s = config.mode_switch_s
        self._joints = JointServo(config, limits[0], limits[1], q0)
        self._gripper = GripperServo(config.gripper_speed_m_s, grip0)
        self._mode: MasterMode = "teach"
        self._requested: MasterMode = "teach"
        self._switch_left_s = 0.0
        self._hand: tuple[np.ndarray, float] | None = None

    @property
    def mode(self) -> MasterMode:
        """The mode the arm is in now (a requested switch takes effect after mode_switch_s)."""
        return self._mode

    @property
    def can_be_driven(self) -> bool:
        """Whether position commands are accepted: in motion-output mode with no switch under way."""
        return self._mode == "motion" and self._requested == "motion"

    def request_mode(self, mode: MasterMode) -> None:
        if mode not in ("teach", "motion"):
            raise ValueError(f"master mode must be 'teach' or 'motion', got {mode!r}")
        if mode == self._requested:
            return
        self._requested = mode
        self._switch_left_s = self._switch_s
        if self._switch_s == 0.0:
            self._finish_switch()

    def command(self, q: np.ndarray, gripper_m: float | None = None) -> None:
        """Joint target (rad) and optional gripper opening (m) in motion-output mode."""
        if not self.can_be_driven:
            raise MasterModeError(
                f"master arm {self.pair!r} is in {self._mode!r} mode (requested {self._requested!r}) and does not "
                "accept position commands: request_mode('motion') and wait until can_be_driven"
            )
        self._joints.set_target(q)
        if gripper_m is not None:
            self._gripper.set_target(gripper_m)

    def hand_input(self, q: np.ndarray, gripper_m: float) -> bool:
        """Where the operator's hand holds the master (applied at the next step); False in motion mode,
        where the arm moves the hand rather than the hand the arm."""
        q = np.asarray(q, dtype=float)
        if q.shape != self._joints.q.shape or not all_finite(q):
            raise ValueError(f"hand pose must be {self._joints.q.size} finite joint angles (rad), got {q!r}")
        if self._mode != "teach":
            return False
        held = np.minimum(np.maximum(q, self._joints.lower), self._joints.upper)
        self._hand = (held, min(max(float(gripper_m), 0.0), GRIPPER_MAX_M))
        return True

    def step(self, dt: float) -> None:
        if self._mode == "teach":
            self._follow_hand(dt)
        else:
            self._joints.step(dt)
            self._gripper.step(dt)
        if self._requested != self._mode:
            self._switch_left_s -= dt
            if self._switch_left_s <= 1e-12:
                self._finish_switch()

    def _follow_hand(self, dt: float) -> None:
        if self._hand is None:
            self._joints.dq = np.zeros_like(self._joints.q)
            return
        q, grip = self._hand  # a fresh array of hand_input's: the arm may keep it
        self._joints.dq = (q - self._joints.q) / dt
        self._joints.q = q
        self._gripper.opening = grip
        self._hand = None

    def _finish_switch(self) -> None:
        self._mode = self._requested
        # either way the arm starts from where it is: the servo holds that pose, the hand finds it there
        self._joints.hold()
        self._gripper.set_target(self._gripper.opening)
        self._hand = None

    @property
    def errors(self) -> list[str]:
        return _servo_errors(self._joints, self._bound) if self._mode == "motion" else []
