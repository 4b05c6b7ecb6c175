"""AgileX PiPER backend: the documented CAN frames (`piper_codec`) over python-can.

piper_sdk 0.6.2 is not used at runtime. It does run on python-can's virtual bus (`CreateCanBus(...,
bustype="virtual")`), but its interface objects are per-channel singletons and `DisconnectPort()` leaves its
ReadCan, CanMonitor and FPS threads running, so a driver built on it could not be closed or reopened
cleanly. `piper_codec` encodes the same bytes; the tests check it against piper_sdk's own parser.

A master (leader) in teaching input (0x470 0xFA) is backdriven by the operator and ignores position
commands; driving it needs motion output (0x470 0xFC). piper_sdk's demo README says older firmware applies
0xFC to a teaching-input arm only after a restart, so `can_drive_master` is true only where the config says
this arm's firmware switches at runtime, and every mode change waits for the arm to report the new mode.
"""

import time

import numpy as np

from . import piper_codec as codec
from .base import ArmDriver, ArmDriverConfig, Clock
from .can_link import CanLink
from .errors import ArmConnectionError, ArmStateError
from .piper_feedback import PiperFeedback
from .registry import register_arm_backend
from .state import ArmCapabilities, ArmMode, ArmRole, ArmState, modes_for_role

COMMAND_RATE_HZ_MAX = 200.0  # the vendor demo streams joint commands at 200 Hz (REFERENCE.md §Arms)
_ENABLE_RESEND_S = 0.1  # piper_sdk demos resend 0x471 until all drivers report enabled
# Receive filters (id, mask): status + joints 0x2A0–0x2A7, gripper 0x2A8, driver feedback 0x25x and 0x26x.
_FEEDBACK_FILTERS = ((0x2A0, 0x7F8), (0x2A8, 0x7FF), (0x250, 0x7F8), (0x260, 0x7F8))


class PiperArmConfig(ArmDriverConfig, frozen=True, kw_only=True):
    """One PiPER on one CAN channel."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1_000_000
    speed_percent: int = 50
    has_gripper: bool = True
    master_runtime_motion_output: bool = False
    connect_timeout_s: float = 1.0
    mode_timeout_s: float = 0.5
    enable_timeout_s: float = 2.0
    stale_after_s: float = 0.1

    def __post_init__(self) -> None:
        if not 0 <= self.speed_percent <= 100:
            raise ValueError(f"piper config: speed_percent = {self.speed_percent} must be 0…100 (0x151 byte 2)")
        if len(self.limits.lower_rad) != 6:
            raise ValueError(f"piper config: limits describe {len(self.limits.lower_rad)} joints, PiPER has 6")
        for name in ("connect_timeout_s", "mode_timeout_s", "enable_timeout_s", "stale_after_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"piper config: {name} = {getattr(self, name)} must be > 0")


class PiperArm(ArmDriver):
    """A PiPER master or slave."""

    config: PiperArmConfig

    def __init__(self, config: PiperArmConfig, clock: Clock | None = None) -> None:
        super().__init__(config, clock)
        drivable = config.role is ArmRole.MASTER and config.master_runtime_motion_output
        self._capabilities = ArmCapabilities(
            joint_count=6,
            has_gripper=config.has_gripper,
            can_drive_master=drivable,
            command_rate_hz_max=COMMAND_RATE_HZ_MAX,
            gripper_opening_max_m=config.limits.gripper_max_m,
            modes=modes_for_role(config.role, drivable),
        )
        self._feedback = PiperFeedback()
        self._link = CanLink(
            config.interface, config.channel, self._on_frame, bitrate=config.bitrate, accept=_FEEDBACK_FILTERS
        )

    @property
    def capabilities(self) -> ArmCapabilities:
        """`can_drive_master` is true only for a master configured with `master_runtime_motion_output`."""
        return self._capabilities

    @property
    def dropped_frames(self) -> int:
        """Feedback frames refused as malformed since `connect()`."""
        return self._feedback.dropped_frames

    def _on_frame(self, arbitration_id: int, data: bytes) -> None:
        self._feedback.apply(arbitration_id, data, self._clock())

    def _open(self) -> None:
        self._feedback = PiperFeedback()
        self._link.open()
        if not self._feedback.wait_for_joints(self.config.connect_timeout_s):
            self._link.close()
            raise ArmConnectionError(
                f"no PiPER joint feedback (0x2A5–0x2A7) on CAN {self.config.interface}:{self.config.channel} "
                f"within {self.config.connect_timeout_s} s; check the arm's power and CAN wiring"
            )

    def _close(self) -> None:
        self._link.close()

    def _read_state(self) -> ArmState:
        return self._feedback.state(
            self.role,
            now_ns=self._clock(),
            stale_after_ns=round(self.config.stale_after_s * 1e9),
            bus_error=self._link.error is not None,
        )

    def _send_joints(self, q: np.ndarray) -> None:
        for frame in codec.encode_joint_ctrl(q):
            self._link.send(frame)

    def _send_gripper(self, opening_m: float, effort: float) -> None:
        effort_raw = round(effort * codec.GRIPPER_EFFORT_FULL_SCALE)
        self._link.send(codec.encode_gripper_ctrl(opening_m, effort_raw, codec.GRIPPER_ENABLE))

    def _send_mode(self, mode: ArmMode) -> None:
        if mode is ArmMode.TEACH:
            self._link.send(codec.encode_master_slave(codec.Linkage.TEACHING_INPUT))
        else:
            if self._capabilities.can_drive_master:
                # 0xFC takes a master out of teaching input into standby (arm_master_slave_config.py).
                self._link.send(codec.encode_master_slave(codec.Linkage.MOTION_OUTPUT))
            ctrl = codec.CtrlMode.STANDBY if mode is ArmMode.IDLE else codec.CtrlMode.CAN
            self._link.send(codec.encode_motion_ctrl_2(ctrl, codec.MoveMode.J, self.config.speed_percent))
        if mode is not ArmMode.IDLE:
            self._confirm_mode(mode)

    def _confirm_mode(self, mode: ArmMode) -> None:
        if self._feedback.wait_for_mode(self.role, mode, self.config.mode_timeout_s):
            return
        reported = self._feedback.reported_mode(self.role)
        hint = (
            "its firmware may apply 0x470 0xFC only after a restart: set master_runtime_motion_output = false"
            if mode is ArmMode.MOTION_OUTPUT
            else "check that no other controller (ethernet, wifi, remote) holds the arm"
        )
        raise ArmStateError(
            f"{self._name()} still reports {reported} {self.config.mode_timeout_s} s after being set to {mode}; {hint}"
        )

    def _send_enable(self, enabled: bool) -> None:
        if not enabled:
            self._link.send(codec.encode_motor_enable(False))
            return
        deadline = time.monotonic() + self.config.enable_timeout_s
        while True:
            self._link.send(codec.encode_motor_enable(True))
            remaining = deadline - time.monotonic()
            if self._feedback.wait_for_enabled(min(_ENABLE_RESEND_S, max(remaining, 0.0))):
                return
            if time.monotonic() >= deadline:
                raise ArmStateError(
                    f"{self._name()}'s joint drivers did not report enabled (0x261–0x266) within "
                    f"{self.config.enable_timeout_s} s; release the e-stop button and check the arm's power"
                )

    def _send_emergency_stop(self) -> None:
        self._link.send(codec.encode_motion_ctrl_1(codec.EStop.STOP))

    def _send_resume(self) -> None:
        # 0x150 0x02 is also piper_sdk's ResetPiper: the arm may lose power and drop; support it first.
        self._link.send(codec.encode_motion_ctrl_1(codec.EStop.RESUME))


register_arm_backend("piper", PiperArmConfig, PiperArm)
