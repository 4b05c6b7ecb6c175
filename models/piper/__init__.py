"""The PiPER arm model: URDF path, TCP frame and the controller's joint limits (REFERENCE.md §Arms)."""

from pathlib import Path

URDF_PATH: Path = Path(__file__).with_name("piper.urdf")

ARM_JOINTS: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
FINGER_JOINTS: tuple[str, ...] = ("joint7", "joint8")

# The TCP is where the finger frames sit: 0.13503 m along link6 z, same orientation as link6.
TCP_PARENT: str = "link6"
TCP_OFFSET: tuple[float, float, float] = (0.0, 0.0, 0.13503)

# The arm firmware stops j4 and j6 earlier than the URDF does (j4 ±1.745 vs ±1.832, j6 ±2.094 vs ±3.14);
# plans are held to the tighter of the two.
FIRMWARE_LOWER: tuple[float, ...] = (-2.618, 0.0, -2.967, -1.745, -1.22, -2.094)
FIRMWARE_UPPER: tuple[float, ...] = (2.618, 3.14, 0.0, 1.745, 1.22, 2.094)

# The arm's own base (base_link and link1 housings) as a keep-out column above its mounting plane (m).
MOUNT_Z: float = 0.0
BASE_COLUMN_RADIUS: float = 0.07
BASE_COLUMN_TOP: float = 0.17

# IK seed postures with the gripper pointing down near, mid and far in front of the base (TCP at
# (0.15, 0, 0.0), (0.30, 0, 0.05), (0.42, 0, 0.0) m); the IK turns joint 1 to face the target.
TOP_DOWN_POSTURES: tuple[tuple[float, ...], ...] = (
    (0.0, 1.35, -0.37, 0.0, 0.68, 0.0),
    (0.0, 1.72, -1.04, 0.0, 0.98, 0.0),
    (0.0, 2.18, -1.56, 0.0, 1.04, 0.0),
)
