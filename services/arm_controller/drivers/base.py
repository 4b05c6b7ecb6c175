"""The arm driver interface: one small abstract class, every command checked before a backend sees it.

Backends implement the `_open`/`_close`/`_read_state`/`_send_*` hooks. The public methods here refuse bad
values (non-finite, wrong shape, outside `config.limits`) and commands the arm's role, mode, enable or
e-stop state does not allow, so nothing reaches the hardware that this class did not check. A driver is
used from one control thread.
"""

import abc
import time
from collections.abc import Callable
from typing import Self

import msgspec
import numpy as np

from .errors import ArmNotConnectedError, ArmStateError
from .limits import PIPER_LIMITS, JointLimits
from .state import COMMAND_MODES, ArmCapabilities, ArmMode, ArmRole, ArmState

Clock = Callable[[], int]
"""Returns the current time in integer ns (UTC epoch in live use; a virtual clock in batch runs)."""


class ArmDriverConfig(msgspec.Struct, frozen=True, kw_only=True):
    """Settings every backend shares; backends subclass it with their own typed fields."""

    role: ArmRole
    arm_id: str = ""
    limits: JointLimits = PIPER_LIMITS


class ArmDriver(abc.ABC):
    """One arm (master or slave) behind a connect / read_state / command interface."""

    def __init__(self, config: ArmDriverConfig, clock: Clock | None = None) -> None:
        self.config = config
        self._clock: Clock = clock or time.time_ns
        self._connected = False
        self._mode = ArmMode.IDLE
        self._enabled = False
        self._estopped = False

    @property
    @abc.abstractmethod
    def capabilities(self) -> ArmCapabilities:
        """What this arm can do."""

    @property
    def role(self) -> ArmRole:
        """Master (leader) or slave (follower)."""
        return self.config.role

    @property
    def is_connected(self) -> bool:
        """Whether `connect()` succeeded and `disconnect()` has not been called since."""
        return self._connected

    @property
    def commanded_mode(self) -> ArmMode:
        """The mode last set through this driver (the arm's reported mode is in `read_state()`)."""
        return self._mode

    @property
    def is_estopped(self) -> bool:
        """Whether `emergency_stop()` was called and `resume()` has not been since."""
        return self._estopped

    def connect(self) -> None:
        """Open the transport and wait for the arm to answer. The arm starts idle and disabled here."""
        if self._connected:
            return
        self._open()
        self._connected = True
        self._mode, self._enabled, self._estopped = ArmMode.IDLE, False, False

    def disconnect(self) -> None:
        """Close the transport and stop every thread the driver started. Sends nothing to the arm."""
        if not self._connected:
            return
        self._connected = False
        self._close()

    def read_state(self) -> ArmState:
        """The latest state the arm reported."""
        self._require_connected()
        return self._read_state()

    def command_joints(self, q: np.ndarray) -> None:
        """Send joint position targets (rad); refused unless finite, within limits and in a command mode."""
        target = self.config.limits.check_joints(q)
        self._require_commandable("joint position commands")
        self._send_joints(target)

    def command_gripper(self, opening_m: float, effort: float) -> None:
        """Send a gripper opening (m) with an effort as a fraction 0…1 of the gripper's rated effort."""
        opening_m, effort = self.config.limits.check_gripper(opening_m, effort)
        if not self.capabilities.has_gripper:
            raise ArmStateError(f"{self._name()} has no gripper (has_gripper is false in its config)")
        self._require_commandable("gripper commands")
        self._send_gripper(opening_m, effort)

    def set_mode(self, mode: ArmMode) -> None:
        """Switch the arm's mode; refused when its role, enable or e-stop state does not allow it."""
        self._require_connected()
        self._check_mode_allowed(ArmMode(mode))
        self._send_mode(ArmMode(mode))
        self._mode = ArmMode(mode)

    def enable(self) -> None:
        """Power the joint drivers (and gripper)."""
        self._require_connected()
        self._send_enable(True)
        self._enabled = True

    def disable(self) -> None:
        """Cut power to the joint drivers; an unsupported arm will sag or fall."""
        self._require_connected()
        self._send_enable(False)
        self._enabled = False

    def emergency_stop(self) -> None:
        """Stop the arm now; every command is refused until `resume()`."""
        self._require_connected()
        self._estopped = True
        self._send_emergency_stop()

    def resume(self) -> None:
        """Leave the e-stop. The arm comes back idle and disabled: call `enable()` and `set_mode()` again."""
        self._require_connected()
        self._send_resume()
        self._estopped = False
        self._mode, self._enabled = ArmMode.IDLE, False

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    def _name(self) -> str:
        return f"{self.role} arm {self.config.arm_id!r}" if self.config.arm_id else f"{self.role} arm"

    def _require_connected(self) -> None:
        if not self._connected:
            raise ArmNotConnectedError(f"{self._name()} is not connected; call connect() first")

    def _require_commandable(self, what: str) -> None:
        self._require_connected()
        if self._estopped:
            raise ArmStateError(f"{self._name()} is emergency-stopped and refuses {what}; call resume()")
        if not self._enabled:
            raise ArmStateError(f"{self._name()} is disabled and refuses {what}; call enable()")
        if self._mode not in COMMAND_MODES:
            hint = (
                "; a teaching-input master is moved by the operator: switch it to motion_output to drive it"
                if self._mode is ArmMode.TEACH
                else f"; set_mode({ArmMode.POSITION if self.role is ArmRole.SLAVE else ArmMode.MOTION_OUTPUT})"
            )
            raise ArmStateError(f"{self._name()} in {self._mode} mode does not accept {what}{hint}")

    def _check_mode_allowed(self, mode: ArmMode) -> None:
        caps = self.capabilities
        if mode is ArmMode.MOTION_OUTPUT and self.role is ArmRole.MASTER and not caps.can_drive_master:
            raise ArmStateError(
                f"{self._name()} cannot be driven (can_drive_master is false in its config); keep it in teach"
            )
        if mode not in caps.modes:
            supported = ", ".join(sorted(caps.modes))
            raise ArmStateError(f"{self._name()} does not support mode {mode}; supported: {supported}")
        if self._estopped and mode is not ArmMode.IDLE:
            raise ArmStateError(f"{self._name()} is emergency-stopped; call resume() before set_mode({mode})")
        if mode in COMMAND_MODES and not self._enabled:
            raise ArmStateError(f"enable() {self._name()} before set_mode({mode}) so it holds its pose")

    @abc.abstractmethod
    def _open(self) -> None:
        """Open the transport; raise `ArmConnectionError` if the arm does not answer."""

    @abc.abstractmethod
    def _close(self) -> None:
        """Close the transport and join every thread `_open` started."""

    @abc.abstractmethod
    def _read_state(self) -> ArmState:
        """Build the latest state from the arm's feedback."""

    @abc.abstractmethod
    def _send_joints(self, q: np.ndarray) -> None:
        """Send checked joint targets (rad)."""

    @abc.abstractmethod
    def _send_gripper(self, opening_m: float, effort: float) -> None:
        """Send a checked gripper opening (m) and effort fraction."""

    @abc.abstractmethod
    def _send_mode(self, mode: ArmMode) -> None:
        """Switch the arm to an allowed mode."""

    @abc.abstractmethod
    def _send_enable(self, enabled: bool) -> None:
        """Enable or disable the joint drivers."""

    @abc.abstractmethod
    def _send_emergency_stop(self) -> None:
        """Stop the arm."""

    @abc.abstractmethod
    def _send_resume(self) -> None:
        """Leave the emergency stop."""
