"""Joint and gripper limits checked on every command at the driver boundary."""

import math

import msgspec
import numpy as np

from models.piper import FIRMWARE_LOWER, FIRMWARE_UPPER

from .errors import CommandRejectedError, JointLimitError, NonFiniteCommandError

PIPER_GRIPPER_MAX_M = 0.08  # gripper 0–80 mm (REFERENCE.md §Arms)


class JointLimits(msgspec.Struct, frozen=True, kw_only=True):
    """Closed position intervals per joint (rad) and the gripper opening range (m).

    The defaults are the PiPER firmware's limits (REFERENCE.md §Arms), tighter than its URDF for j4 and j6.
    """

    lower_rad: tuple[float, ...] = FIRMWARE_LOWER
    upper_rad: tuple[float, ...] = FIRMWARE_UPPER
    gripper_max_m: float = PIPER_GRIPPER_MAX_M

    def __post_init__(self) -> None:
        if len(self.lower_rad) != len(self.upper_rad):
            raise ValueError(f"joint limits: {len(self.lower_rad)} lower bounds but {len(self.upper_rad)} upper bounds")
        for j, (lo, hi) in enumerate(zip(self.lower_rad, self.upper_rad, strict=True), start=1):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"joint limits: j{j} interval [{lo}, {hi}] rad is not a finite lo ≤ hi")
        if not (math.isfinite(self.gripper_max_m) and self.gripper_max_m > 0.0):
            raise ValueError(f"joint limits: gripper_max_m = {self.gripper_max_m} must be finite and > 0")

    @property
    def joint_count(self) -> int:
        """Number of joints these limits describe."""
        return len(self.lower_rad)

    def check_joints(self, q: object) -> np.ndarray:
        """Return `q` as a float64 array of joint positions, or raise if it must not be sent."""
        arr = np.asarray(q, dtype=np.float64)
        if arr.shape != (self.joint_count,):
            raise CommandRejectedError(f"joint command has shape {arr.shape}, need ({self.joint_count},)")
        values = arr.tolist()  # Python floats: checking them is several times cheaper than numpy scalars
        for j, value in enumerate(values, start=1):
            if not math.isfinite(value):
                raise NonFiniteCommandError(f"joint command j{j} is {value}; non-finite commands are refused")
        for j, (value, lo, hi) in enumerate(zip(values, self.lower_rad, self.upper_rad, strict=True), start=1):
            if not lo <= value <= hi:
                raise JointLimitError(f"joint command j{j} = {value:.4f} rad is outside [{lo:.4f}, {hi:.4f}] rad")
        return arr.copy()

    def check_gripper(self, opening_m: float, effort: float) -> tuple[float, float]:
        """Return (opening in m, effort fraction 0…1), or raise if the command must not be sent."""
        for name, value in (("opening", opening_m), ("effort", effort)):
            if not math.isfinite(value):
                raise NonFiniteCommandError(f"gripper {name} is {value}; non-finite commands are refused")
        if not 0.0 <= opening_m <= self.gripper_max_m:
            raise JointLimitError(f"gripper opening {opening_m:.4f} m is outside [0, {self.gripper_max_m:.4f}] m")
        if not 0.0 <= effort <= 1.0:
            raise JointLimitError(f"gripper effort {effort:.3f} is outside [0, 1] (fraction of rated effort)")
        return float(opening_m), float(effort)


PIPER_LIMITS = JointLimits()
