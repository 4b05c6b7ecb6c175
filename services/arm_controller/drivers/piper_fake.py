"""A fake PiPER on a python-can bus (the in-process virtual bus by default), for tests and hardware-free runs.

It answers the documented frames (enable 0x471, e-stop/resume 0x150, mode 0x151, joints 0x155–0x157,
gripper 0x159, master/slave 0x470), moves its joints toward their targets at a bounded rate, and emits status
0x2A1, joints 0x2A5–0x2A7, gripper 0x2A8 and driver feedback 0x251–0x256 / 0x261–0x266 every cycle from
its own thread. It does not emit the 0x155–0x157 frames a real teaching-input master sends to a slave on
its bus: ASA relays master to slave through the arm controller.
"""

import threading
import time
from typing import Any, Self

import numpy as np

from . import piper_codec as codec
from .can_link import import_python_can
from .limits import PIPER_LIMITS

_CTRL_MODES = frozenset(codec.CtrlMode)
_MOVE_MODES = frozenset(codec.MoveMode)


class FakePiper:
    """One simulated arm on `channel`. Joint targets outside the PiPER limits are refused with status 0x04."""

    def __init__(
        self,
        channel: str,
        *,
        interface: str = "virtual",
        period_s: float = 0.005,
        joint_speed_rad_s: float = 3.0,
        gripper_speed_m_s: float = 0.2,
        runtime_motion_output: bool = True,
        teaching_input: bool = False,
        q0: np.ndarray | None = None,
    ) -> None:
        """`joint_speed_rad_s` is the rate at 100 % speed; `runtime_motion_output=False` models firmware
        that ignores 0x470 0xFC on a teaching-input arm until restarted."""
        self.channel, self._interface = channel, interface
        self._period_s = period_s
        self._joint_speed = joint_speed_rad_s
        self._gripper_speed = gripper_speed_m_s
        self._runtime_motion_output = runtime_motion_output
        self._lock = threading.Condition()
        self._q = np.zeros(6) if q0 is None else np.array(q0, dtype=np.float64)
        self._q_target = self._q.copy()
        self._qd = np.zeros(6)
        self._gripper_m = self._gripper_target_m = 0.0
        self._joint_enabled = [False] * 6
        self._gripper_enabled = False
        self._teaching_input = teaching_input
        self._ctrl_mode = codec.CtrlMode.LINKAGE_TEACHING_INPUT if teaching_input else codec.CtrlMode.STANDBY
        self._move_mode = codec.MoveMode.P
        self._speed_percent = 0
        self._estopped = False
        self._limit_refused = False
        self.cycles = 0
        self.malformed_frames = 0
        self._bus: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Open the bus and start emitting feedback."""
        can = import_python_can()
        self._bus = can.Bus(interface=self._interface, channel=self.channel)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(can,), name=f"fake-piper-{self.channel}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the bus."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    @property
    def is_running(self) -> bool:
        """Whether the feedback thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def joint_positions(self) -> np.ndarray:
        """The simulated joint angles (rad), exactly, without feedback quantization."""
        with self._lock:
            return self._q.copy()

    def gripper_opening_m(self) -> float:
        """The simulated gripper opening (m)."""
        with self._lock:
            return self._gripper_m

    def hand_guide(self, q: np.ndarray) -> None:
        """The operator moves a teaching-input master to `q`; refused on an arm that is not one."""
        with self._lock:
            if not self._teaching_input:
                raise RuntimeError("fake PiPER: only a teaching-input (0x470 0xFA) arm can be hand-guided")
            self._q = np.array(q, dtype=np.float64)
            self._q_target = self._q.copy()

    def wait_cycles(self, n: int, timeout_s: float = 5.0) -> None:
        """Block until `n` more feedback cycles have been emitted."""
        with self._lock:
            goal = self.cycles + n
            if not self._lock.wait_for(lambda: self.cycles >= goal, timeout_s):
                raise TimeoutError(f"fake PiPER on {self.channel!r} emitted no {n} cycles in {timeout_s} s")

    def _run(self, can: Any) -> None:
        next_cycle = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_cycle:
                self._cycle(can)
                next_cycle = max(next_cycle + self._period_s, now)
                continue
            msg = self._bus.recv(timeout=next_cycle - now)
            if msg is not None and not (msg.is_error_frame or msg.is_remote_frame):
                self._handle(msg.arbitration_id, bytes(msg.data))

    def _cycle(self, can: Any) -> None:
        with self._lock:
            self._step()
            frames = self._feedback_frames()
        for frame in frames:
            self._bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
        with self._lock:
            self.cycles += 1
            self._lock.notify_all()

    def _moving(self) -> bool:
        return (
            all(self._joint_enabled)
            and not self._estopped
            and not self._teaching_input
            and self._ctrl_mode == codec.CtrlMode.CAN
        )

    def _step(self) -> None:
        q_before = self._q.copy()
        if self._moving():
            step = self._joint_speed * self._speed_percent / 100.0 * self._period_s
            self._q += np.clip(self._q_target - self._q, -step, step)
        if self._gripper_enabled and not self._estopped and not self._teaching_input:
            step = self._gripper_speed * self._period_s
            self._gripper_m += float(np.clip(self._gripper_target_m - self._gripper_m, -step, step))
        self._qd = (self._q - q_before) / self._period_s

    def _feedback_frames(self) -> list[codec.CanFrame]:
        if self._estopped:
            arm_status = codec.ArmStatus.EMERGENCY_STOP
        elif self._limit_refused:
            arm_status = codec.ArmStatus.TARGET_EXCEEDS_LIMIT
        else:
            arm_status = codec.ArmStatus.NORMAL
        reached = bool(np.all(np.abs(self._q_target - self._q) < 1e-4))
        status = codec.StatusFeedback(self._ctrl_mode, arm_status, self._move_mode, 0, 0 if reached else 1, 0, 0)
        frames = [codec.encode_status(status), *codec.encode_joint_feedback(self._q)]
        gripper_status = codec.FOC_DRIVER_ENABLED if self._gripper_enabled else 0
        frames.append(codec.encode_gripper_feedback(self._gripper_m, 0, gripper_status))
        for j in range(1, 7):
            frames.append(codec.encode_high_speed(j, float(self._qd[j - 1])))
            foc = codec.FOC_DRIVER_ENABLED if self._joint_enabled[j - 1] else 0
            frames.append(codec.encode_low_speed(j, foc))
        return frames

    def _handle(self, arbitration_id: int, data: bytes) -> None:
        with self._lock:
            if len(data) != 8:
                self.malformed_frames += 1
                return
            if arbitration_id in codec.JOINT_CTRL_IDS:
                self._on_joint_ctrl(codec.JOINT_CTRL_IDS.index(arbitration_id), data)
            elif arbitration_id == codec.PiperCanId.MOTION_CTRL_1:
                self._on_motion_ctrl_1(codec.decode_motion_ctrl_1(data))
            elif arbitration_id == codec.PiperCanId.MOTION_CTRL_2:
                self._on_motion_ctrl_2(codec.decode_motion_ctrl_2(data))
            elif arbitration_id == codec.PiperCanId.MOTOR_ENABLE:
                self._on_motor_enable(*codec.decode_motor_enable(data))
            elif arbitration_id == codec.PiperCanId.GRIPPER_CTRL:
                self._on_gripper_ctrl(codec.decode_gripper_ctrl(data))
            elif arbitration_id == codec.PiperCanId.MASTER_SLAVE_CONFIG:
                self._on_master_slave(codec.decode_master_slave(data))

    def _accepts_motion_commands(self) -> bool:
        # A teaching-input arm "does not respond to control commands" (piper_sdk can_id.py, 0x470 notes).
        return self._moving() and self._move_mode == codec.MoveMode.J

    def _on_joint_ctrl(self, pair: int, data: bytes) -> None:
        if not self._accepts_motion_commands():
            return
        if pair == 0:
            self._limit_refused = False  # 0x155 starts a new j1…j6 command
        targets = codec.decode_joint_pair(data)
        joints = (2 * pair, 2 * pair + 1)
        if any(
            not PIPER_LIMITS.lower_rad[j] - 1e-5 <= t <= PIPER_LIMITS.upper_rad[j] + 1e-5
            for j, t in zip(joints, targets, strict=True)
        ):
            self._limit_refused = True
            return
        self._q_target[list(joints)] = targets

    def _on_motion_ctrl_1(self, estop: int) -> None:
        if estop == codec.EStop.STOP:
            self._estopped = True
            self._q_target = self._q.copy()
        elif estop == codec.EStop.RESUME:
            # Resume is also the SDK's ResetPiper: drivers lose power, the arm is left in standby.
            self._estopped = False
            self._joint_enabled = [False] * 6
            self._gripper_enabled = False
            self._ctrl_mode = codec.CtrlMode.STANDBY
            self._q_target = self._q.copy()

    def _on_motion_ctrl_2(self, ctrl: codec.MotionCtrl2) -> None:
        known = ctrl.ctrl_mode in _CTRL_MODES and ctrl.move_mode in _MOVE_MODES
        if self._teaching_input or not known:
            return
        if ctrl.ctrl_mode == codec.CtrlMode.CAN and self._ctrl_mode != codec.CtrlMode.CAN:
            self._q_target = self._q.copy()
        self._ctrl_mode = codec.CtrlMode(ctrl.ctrl_mode)
        self._move_mode = codec.MoveMode(ctrl.move_mode)
        self._speed_percent = ctrl.speed_percent

    def _on_motor_enable(self, motor: int, enabled: bool) -> None:
        if motor in (codec.ALL_MOTORS, 0xFF):
            self._joint_enabled = [enabled] * 6
            self._gripper_enabled = enabled
        elif 1 <= motor <= 6:
            self._joint_enabled[motor - 1] = enabled
        if not enabled:
            self._q_target = self._q.copy()

    def _on_gripper_ctrl(self, cmd: codec.GripperCommand) -> None:
        if self._estopped or self._teaching_input:
            return
        self._gripper_enabled = cmd.code in (codec.GRIPPER_ENABLE, 0x03)
        self._gripper_target_m = min(max(cmd.opening_m, 0.0), PIPER_LIMITS.gripper_max_m)

    def _on_master_slave(self, linkage: int) -> None:
        if linkage == codec.Linkage.TEACHING_INPUT:
            self._teaching_input = True
            self._ctrl_mode = codec.CtrlMode.LINKAGE_TEACHING_INPUT
            self._q_target = self._q.copy()
        elif linkage == codec.Linkage.MOTION_OUTPUT and self._teaching_input and self._runtime_motion_output:
            self._teaching_input = False
            self._ctrl_mode = codec.CtrlMode.STANDBY


class FrameRecorder:
    """The command frames (0x15x, 0x47x) sent on a virtual channel since this recorder opened, in order."""

    _COMMAND_ID_BASES = (0x150, 0x470)

    def __init__(self, channel: str) -> None:
        self._bus = import_python_can().Bus(interface="virtual", channel=channel)
        self._frames: list[codec.CanFrame] = []

    def frames(self) -> list[codec.CanFrame]:
        """Every command frame so far; the virtual bus delivers a frame before its `send` returns."""
        while (msg := self._bus.recv(timeout=0)) is not None:
            if (msg.arbitration_id & 0x7F0) in self._COMMAND_ID_BASES:
                self._frames.append(codec.CanFrame(msg.arbitration_id, bytes(msg.data)))
        return list(self._frames)

    def ids(self) -> list[int]:
        """The arbitration IDs of `frames()`."""
        return [frame.arbitration_id for frame in self.frames()]

    def close(self) -> None:
        """Close the recorder's bus."""
        self._bus.shutdown()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
