"""Planning limits: per-joint velocity, acceleration and jerk bounds, the workspace box and the table."""

import math

import msgspec

from services.arm_controller.workspace import WorkspaceBox


def _check_per_joint(name: str, values: tuple[float, ...], n: int) -> None:
    if len(values) != n:
        raise ValueError(f"{name} has {len(values)} values but v_max has {n}; give one value per joint")
    for j, v in enumerate(values, start=1):
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"{name} for j{j} is {v}; it must be finite and > 0")


class PlanningLimits(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Bounds every planned arm motion is held to.

    v_max, a_max and j_max are per joint (rad/s, rad/s², rad/s³). The TCP stays inside `workspace`; the
    TCP and joints 3–6 stay `table_clearance` above the table plane z = `table_z` (m, pair base frame).
    A trajectory's TCP path is checked every `path_check_dt` seconds. An approach the arm cannot reach
    top-down at its offset's height (the PiPER's top-down workspace is a thin slab) is lowered in 1 cm steps,
    down to `min_approach_clearance` above the object; 0 keeps every approach at its offset.
    """

    v_max: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    a_max: tuple[float, ...] = (2.0, 2.0, 2.0, 2.0, 2.0, 2.0)
    j_max: tuple[float, ...] = (10.0, 10.0, 10.0, 10.0, 10.0, 10.0)
    workspace: WorkspaceBox = msgspec.field(default_factory=WorkspaceBox)
    table_z: float = 0.0
    table_clearance: float = 0.005
    path_check_dt: float = 0.02
    min_approach_clearance: float = 0.03

    def __post_init__(self) -> None:
        n = len(self.v_max)
        _check_per_joint("v_max", self.v_max, n)
        _check_per_joint("a_max", self.a_max, n)
        _check_per_joint("j_max", self.j_max, n)
        if not math.isfinite(self.table_z):
            raise ValueError(f"table_z is {self.table_z}; it must be finite")
        if not (math.isfinite(self.table_clearance) and self.table_clearance >= 0.0):
            raise ValueError(f"table_clearance is {self.table_clearance} m; it must be finite and ≥ 0")
        if not (math.isfinite(self.min_approach_clearance) and self.min_approach_clearance >= 0.0):
            raise ValueError(f"min_approach_clearance is {self.min_approach_clearance} m; it must be finite and ≥ 0")
        if not (math.isfinite(self.path_check_dt) and self.path_check_dt > 0.0):
            raise ValueError(f"path_check_dt is {self.path_check_dt} s; it must be finite and > 0")

    @property
    def n_joints(self) -> int:
        """Number of joints these limits describe."""
        return len(self.v_max)
