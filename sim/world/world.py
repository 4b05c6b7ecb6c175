"""The remote site: a table, two slave arms at known base poses, and the two master arms (own frames).

Pure and dt-stepped: `step(dt)` advances every arm; nothing reads a clock. One `ArmKinematics` (from the
project URDF) serves all four arms, so a `World` is single-threaded.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from services.arm_controller.kinematics import ArmKinematics
from services.perception.objects import load_object_table
from sim.world.arms import MasterArm, SlaveArm
from sim.world.bodies import RGB, Body, Capsule, Cylinder, TableTop, Vec3, WorldState
from sim.world.config import PAIRS, Pair, WorldConfig

# Arm link shapes, from the URDF visuals: (from frame, offset, to frame, offset, radius). Frames are rows of
# ArmKinematics.link_poses; offsets (m) are in the from/to frame.
_LINKS: tuple[tuple[str, Vec3, str, Vec3, float], ...] = (
    ("link2", (0.0, 0.0, 0.0), "link3", (0.0, 0.0, 0.0), 0.030),  # upper arm
    ("link3", (0.0, 0.0, 0.0), "link4", (0.0, 0.0, 0.0), 0.025),  # forearm
    ("link4", (0.0, 0.0, 0.0), "link6", (0.0, 0.0, 0.0), 0.025),  # wrist
    ("link6", (0.0, 0.0, 0.02), "link6", (0.0, 0.0, 0.075), 0.032),  # gripper housing
)
BASE_RADIUS_M = 0.055
BASE_HEIGHT_M = 0.13
FINGER_RADIUS_M = 0.007
FINGER_LENGTH_M = 0.04  # fingers reach from the housing to the TCP at their tips
ARM_RGB: RGB = (62, 63, 67)  # neutral dark grey: no object's colour range comes near it
FINGER_RGB: RGB = (112, 114, 118)


def pose_xyz_yaw(xyz: Sequence[float], yaw: float) -> np.ndarray:
    """4×4 pose at `xyz` (m) turned by `yaw` (rad) about z."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = ((c, -s), (s, c))
    T[:3, 3] = xyz
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4×4 transform."""
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv


def apply_pose(T: np.ndarray, p: Sequence[float] | np.ndarray) -> np.ndarray:
    """T·p for a point (3,) or points (n, 3)."""
    p = np.asarray(p, dtype=float)
    return p @ T[:3, :3].T + T[:3, 3]


class World:
    """Table, slave arms (`slaves[pair]`) on the table and master arms (`masters[pair]`) at the station."""

    def __init__(
        self, config: WorldConfig, kinematics: ArmKinematics | None = None, table_rgb: RGB | None = None
    ) -> None:
        self.config = config
        self.kinematics = kinematics or ArmKinematics.default()
        limits = (self.kinematics.lower, self.kinematics.upper)
        q0 = np.asarray(config.home_q, dtype=float)
        g0 = config.home_gripper_m
        self.slaves: dict[Pair, SlaveArm] = {p: SlaveArm(p, config.slave, limits, q0, g0) for p in PAIRS}
        self.masters: dict[Pair, MasterArm] = {p: MasterArm(p, config.master, limits, q0, g0) for p in PAIRS}
        self._T_world_base = {
            p: pose_xyz_yaw(config.pairs[p].base_xyz_m, math.radians(config.pairs[p].base_yaw_deg)) for p in PAIRS
        }
        rgb = table_rgb if table_rgb is not None else load_object_table().table_rgb
        self.table = TableTop(config.table.x_m, config.table.y_m, tuple(int(c) for c in rgb))  # type: ignore[arg-type]
        self.t_ns = 0  # sim time as integer ns, so that many small steps add up exactly
        names = self.kinematics.link_names
        self._frame = {name: names.index(name) for name in ("link2", "link3", "link4", "link6", "tcp")}
        # the link shapes' end points: (frame row, homogeneous offset) per end, from then to
        self._link_frames = [self._frame[f] for f_a, _, f_b, _, _ in _LINKS for f in (f_a, f_b)]
        self._link_offsets = [(*off, 1.0) for _, off_a, _, off_b, _ in _LINKS for off in (off_a, off_b)]
        self._poses: dict[Pair, tuple[int, np.ndarray]] = {}
        self._tcp: dict[Pair, tuple[int, np.ndarray]] = {}
        self._bodies: dict[Pair, tuple[tuple[int, float], tuple[Body, ...]]] = {}

    def step(self, dt: float) -> None:
        """Advance every arm by `dt` seconds."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"world step must be a finite dt > 0 s, got {dt!r}")
        for arm in (*self.slaves.values(), *self.masters.values()):
            arm.step(dt)
        self.t_ns += round(dt * 1e9)

    @property
    def t_s(self) -> float:
        """Sim time since the world was made (s)."""
        return self.t_ns / 1e9

    def T_world_base(self, pair: Pair) -> np.ndarray:
        """Pose of a pair's slave base in the world frame (4×4)."""
        return self._T_world_base[pair].copy()

    def base_poses(self) -> dict[Pair, np.ndarray]:
        return {p: self.T_world_base(p) for p in PAIRS}

    def to_base(self, pair: Pair, p_world: Sequence[float] | np.ndarray) -> np.ndarray:
        """World-frame point(s) in a pair's base frame."""
        return apply_pose(invert_pose(self._T_world_base[pair]), p_world)

    def tcp_pose(self, pair: Pair) -> np.ndarray:
        """World-frame 4×4 pose of a slave's TCP (tool z points from the wrist through the fingertips)."""
        return self._tcp_pose(pair).copy()

    def tcp_position(self, pair: Pair) -> np.ndarray:
        return self._tcp_pose(pair)[:3, 3].copy()

    def arm_bodies(self, pair: Pair) -> tuple[Body, ...]:
        """The slave arm of `pair` as shapes in the world frame: base column, links, housing, two fingers."""
        arm = self.slaves[pair]
        key = (arm.version, arm.gripper_m)
        cached = self._bodies.get(pair)
        if cached is None or cached[0] != key:
            cached = (key, self._shapes(pair, arm.gripper_m))
            self._bodies[pair] = cached
        return cached[1]

    def state(self, fixed: Sequence[Body] = (), moving: Sequence[Body] = ()) -> WorldState:
        """A snapshot for the camera: the table, `fixed` bodies, and `moving` ones plus both slave arms.

        The arm base columns never move and go with the fixed bodies.
        """
        arms = [self.arm_bodies(p) for p in PAIRS]
        bases = tuple(a[0] for a in arms)
        links = tuple(b for a in arms for b in a[1:])
        return WorldState(self.t_s, self.table, (*bases, *fixed), (*links, *moving))

    def _tcp_pose(self, pair: Pair) -> np.ndarray:
        """The TCP's world pose, recomputed only after the joints moved (alone: the task rules ask every step)."""
        arm = self.slaves[pair]
        cached = self._tcp.get(pair)
        if cached is None or cached[0] != arm.version:
            links = self._poses.get(pair)
            if links is not None and links[0] == arm.version:
                cached = (arm.version, links[1][self._frame["tcp"]])
            else:
                cached = (arm.version, self._T_world_base[pair] @ self.kinematics.fk(arm.q))
            self._tcp[pair] = cached
        return cached[1]

    def _link_poses(self, pair: Pair) -> np.ndarray:
        """World-frame poses of the slave's link frames and TCP, recomputed only after the joints moved."""
        arm = self.slaves[pair]
        cached = self._poses.get(pair)
        if cached is None or cached[0] != arm.version:
            cached = (arm.version, self._T_world_base[pair] @ self.kinematics.link_poses(arm.q))
            self._poses[pair] = cached
        return cached[1]

    def _shapes(self, pair: Pair, opening_m: float) -> tuple[Body, ...]:
        poses = self._link_poses(pair)
        base = self._T_world_base[pair][:3, 3]
        y = opening_m / 2.0 + FINGER_RADIUS_M
        tcp = self._frame["tcp"]
        frames = [*self._link_frames, tcp, tcp, tcp, tcp]
        offsets = [
            *self._link_offsets,
            *((0.0, side * y, -FINGER_LENGTH_M + FINGER_RADIUS_M, 1.0) for side in (1.0, -1.0)),
            *((0.0, side * y, -FINGER_RADIUS_M, 1.0) for side in (1.0, -1.0)),
        ]
        # every shape's end points in the world frame in one product: pose · (offset, 1)
        ends = np.einsum("nij,nj->ni", poses[frames, :3], np.array(offsets)).tolist()
        bodies: list[Body] = [Cylinder(_vec(base), BASE_RADIUS_M, BASE_HEIGHT_M, ARM_RGB)]
        for k, (*_, radius) in enumerate(_LINKS):
            bodies.append(Capsule(tuple(ends[2 * k]), tuple(ends[2 * k + 1]), radius, ARM_RGB))  # type: ignore[arg-type]
        n = 2 * len(_LINKS)
        for root, tip in ((ends[n], ends[n + 2]), (ends[n + 1], ends[n + 3])):
            bodies.append(Capsule(tuple(root), tuple(tip), FINGER_RADIUS_M, FINGER_RGB))  # type: ignore[arg-type]
        return tuple(bodies)


def _vec(p: np.ndarray) -> Vec3:
    return (float(p[0]), float(p[1]), float(p[2]))
