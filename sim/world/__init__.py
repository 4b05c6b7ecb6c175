"""The simulated remote site: table, two master–slave PiPER pairs, renderable shapes (DESIGN.md §5)."""

from sim.world.arms import ArmReading, MasterArm, MasterModeError, SlaveArm
from sim.world.bodies import Body, Box, Capsule, Cup, Cylinder, Rack, TableTop, WorldState
from sim.world.config import PAIRS, Pair, WorldConfig, load_world_config
from sim.world.world import World, apply_pose, invert_pose, pose_xyz_yaw

__all__ = [
    "PAIRS",
    "ArmReading",
    "Body",
    "Box",
    "Capsule",
    "Cup",
    "Cylinder",
    "MasterArm",
    "MasterModeError",
    "Pair",
    "Rack",
    "SlaveArm",
    "TableTop",
    "World",
    "WorldConfig",
    "WorldState",
    "apply_pose",
    "invert_pose",
    "load_world_config",
    "pose_xyz_yaw",
]
