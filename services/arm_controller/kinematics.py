"""Forward and top-down inverse kinematics of one 6-DOF arm with its TCP frame (Pinocchio).

All poses and points are in the arm pair's base frame, in metres and radians. An `ArmKinematics` holds
one `pin.Data` scratch buffer, so one instance must not be shared between threads.
"""

from collections.abc import Sequence
from itertools import pairwise
from pathlib import Path

import numpy as np
import pinocchio as pin

import models.piper as piper
from common.validation import all_finite
from services.arm_controller.top_down_ik import DlsSettings, solve_top_down, tool_yaw
from services.arm_controller.workspace import BaseKeepOut

N_JOINTS = 6

# A returned IK solution is checked against these before it leaves ik_top_down.
VERIFY_POSITION_M = 1e-5
VERIFY_ANGLE_RAD = 1e-4


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


class ArmKinematics:
    """FK, link positions and top-down IK of a 6-joint arm whose first joint turns about the base z axis."""

    def __init__(
        self,
        model: pin.Model,
        tcp_frame: int,
        limits: tuple[np.ndarray, np.ndarray],
        keep_out: BaseKeepOut | None,
        postures: Sequence[Sequence[float]],
        settings: DlsSettings,
    ) -> None:
        self._model = model
        self._data = model.createData()
        self._tcp = tcp_frame
        self.lower, self.upper = limits
        self._keep_out = keep_out
        self._settings = settings
        self._body_frames = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY or i == tcp_frame]
        self.link_names: tuple[str, ...] = tuple(model.frames[i].name for i in self._body_frames)
        self._distal_names = (*(f"{model.names[j]} origin" for j in range(3, N_JOINTS + 1)), "TCP")
        # References into self._data, refreshed in place by every forward-kinematics call.
        self._distal_placements = [*(self._data.oMi[j] for j in range(3, N_JOINTS + 1)), self._data.oMf[tcp_frame]]
        self._postures = [np.clip(np.asarray(q, dtype=float), self.lower, self.upper) for q in postures]
        self._posture_points = [self.fk(q)[:3, 3] for q in self._postures]
        self._base_joint, self._reach = self._reach_bound()

    @property
    def n_joints(self) -> int:
        """Number of arm joints (gripper joints are locked out of the model)."""
        return N_JOINTS

    @classmethod
    def default(cls) -> "ArmKinematics":
        """The project's PiPER: its URDF, TCP at the fingers, and the firmware's tighter joint limits."""
        return cls.from_urdf(
            piper.URDF_PATH,
            tcp_parent=piper.TCP_PARENT,
            tcp_offset=piper.TCP_OFFSET,
            locked_joints=piper.FINGER_JOINTS,
            lower=piper.FIRMWARE_LOWER,
            upper=piper.FIRMWARE_UPPER,
            keep_out=BaseKeepOut(piper.MOUNT_Z, piper.BASE_COLUMN_RADIUS, piper.BASE_COLUMN_TOP),
            postures=piper.TOP_DOWN_POSTURES,
        )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        tcp_parent: str,
        tcp_offset: Sequence[float] = (0.0, 0.0, 0.0),
        *,
        locked_joints: Sequence[str] = (),
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        keep_out: BaseKeepOut | None = None,
        postures: Sequence[Sequence[float]] = (),
        settings: DlsSettings | None = None,
    ) -> "ArmKinematics":
        """Load `path`, lock `locked_joints`, and add a "tcp" frame at `tcp_offset` (m) in frame `tcp_parent`.

        `lower`/`upper` narrow the URDF limits; `keep_out` rejects IK solutions that reach into the arm's
        base; `postures` are extra IK seeds (the IK turns their joint 1 to face each target).
        """
        full = pin.buildModelFromUrdf(str(path))
        for name in locked_joints:
            if not full.existJointName(name):
                raise ValueError(f"{path}: no joint named {name!r} to lock (joints: {list(full.names)[1:]})")
        locked = [full.getJointId(name) for name in locked_joints]
        model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
        if model.nq != N_JOINTS or model.nv != N_JOINTS:
            raise ValueError(
                f"{path}: {model.nq} position / {model.nv} velocity coordinates after locking "
                f"{list(locked_joints)}; ArmKinematics needs {N_JOINTS} revolute or prismatic arm joints"
            )
        if not model.existFrame(tcp_parent):
            raise ValueError(f"{path}: no frame named {tcp_parent!r} to attach the TCP to")
        parent = model.getFrameId(tcp_parent)
        offset = pin.SE3(np.eye(3), np.asarray(tcp_offset, dtype=float))
        frame = model.frames[parent]
        tcp = model.addFrame(
            pin.Frame("tcp", frame.parentJoint, parent, frame.placement * offset, pin.FrameType.OP_FRAME)
        )
        limits = cls._narrowed_limits(model, lower, upper, path)
        return cls(model, tcp, limits, keep_out, postures, settings or DlsSettings())

    @staticmethod
    def _narrowed_limits(
        model: pin.Model, lower: Sequence[float] | None, upper: Sequence[float] | None, path: str | Path
    ) -> tuple[np.ndarray, np.ndarray]:
        lo = model.lowerPositionLimit.copy()
        hi = model.upperPositionLimit.copy()
        if lower is not None:
            lo = np.maximum(lo, np.asarray(lower, dtype=float))
        if upper is not None:
            hi = np.minimum(hi, np.asarray(upper, dtype=float))
        if lo.shape != (N_JOINTS,) or np.any(lo >= hi):
            raise ValueError(f"{path}: joint limits are empty or mis-sized: lower {lo}, upper {hi}")
        return lo, hi

    def fk(self, q: np.ndarray) -> np.ndarray:
        """4×4 TCP pose for joint angles `q` (the joints and the TCP frame only: the simulator asks every step)."""
        pin.forwardKinematics(self._model, self._data, self._checked_q(q))
        return pin.updateFramePlacement(self._model, self._data, self._tcp).homogeneous

    def link_positions(self, q: np.ndarray) -> np.ndarray:
        """Origins of every link frame and the TCP (rows in the order of `link_names`), k×3."""
        pin.framesForwardKinematics(self._model, self._data, self._checked_q(q))
        return np.array([self._data.oMf[i].translation for i in self._body_frames])

    def link_poses(self, q: np.ndarray) -> np.ndarray:
        """4×4 poses of every link frame and the TCP (in the order of `link_names`), k×4×4."""
        pin.framesForwardKinematics(self._model, self._data, self._checked_q(q))
        return np.array([self._data.oMf[i].homogeneous for i in self._body_frames])

    def distal_points(self, q: np.ndarray) -> np.ndarray:
        """Origins of joints 3–6 and the TCP (last row): the points held clear of table and base, 5×3."""
        return self.distal_points_along(self._checked_q(q)[np.newaxis])[0]

    def distal_points_along(self, qs: np.ndarray) -> np.ndarray:
        """`distal_points` for each row of `qs` (m×6), as an m×5×3 array."""
        qs = np.asarray(qs, dtype=float)
        if qs.ndim != 2 or qs.shape[1] != N_JOINTS or not np.all(np.isfinite(qs)):
            raise ValueError(f"joint path must be an m×{N_JOINTS} array of finite values, got shape {qs.shape}")
        model, data, placements = self._model, self._data, self._distal_placements
        points = np.empty((len(qs), len(placements), 3))
        for row, q in zip(points, qs, strict=True):
            pin.forwardKinematics(model, data, q)
            pin.updateFramePlacement(model, data, self._tcp)
            for k, placement in enumerate(placements):
                row[k] = placement.translation
        return points

    @property
    def distal_point_names(self) -> tuple[str, ...]:
        """Labels of the rows of `distal_points`."""
        return self._distal_names

    @property
    def keep_out(self) -> BaseKeepOut | None:
        """The arm's base keep-out that IK solutions and paths respect, if any."""
        return self._keep_out

    def keep_out_violation(self, q: np.ndarray) -> str | None:
        """Why configuration `q` reaches into the arm's own base, or None (also None without a keep-out)."""
        if self._keep_out is None:
            return None
        return self._keep_out.violation(self.distal_points(q), self._distal_names)

    def ik_top_down(self, p_tcp: np.ndarray, q_seed: np.ndarray, yaw: float | None = None) -> np.ndarray | None:
        """Joint angles with the TCP at `p_tcp` and the tool z axis straight down, or None if unreachable.

        With `yaw` (rad, tool x about the base z axis) the tool is turned to it; without, the yaw is free
        and joint 6 stays where `q_seed` has it, so the wrist does not roll. Every returned solution is
        within the joint limits, clear of the base, and verified by FK.
        """
        p = np.asarray(p_tcp, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"TCP target must be 3 finite coordinates (m), got {p_tcp!r}")
        q_seed = self._checked_q(q_seed)
        if yaw is not None and not np.isfinite(yaw):
            raise ValueError(f"yaw must be finite or None, got {yaw!r}")
        if np.linalg.norm(p - self._base_joint) > self._reach:
            return None
        for q0 in self._seeds(p, q_seed):
            q = solve_top_down(self._model, self._data, self._tcp, p, q0, self._limits, None, self._settings)
            if q is not None and yaw is not None:
                q = self._turn_to_yaw(q, p, yaw, q_seed[N_JOINTS - 1])
            if q is not None and self._verified(q, p, yaw):
                return q
        return None

    @property
    def _limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lower, self.upper

    def _seeds(self, p: np.ndarray, q_seed: np.ndarray) -> list[np.ndarray]:
        """Nearest posture facing the target, the seed facing the target, the seed, the other postures."""
        r, azimuth = float(np.hypot(p[0], p[1])), float(np.arctan2(p[1], p[0]))
        by_nearness = sorted(
            range(len(self._postures)),
            key=lambda k: np.hypot(np.hypot(*self._posture_points[k][:2]) - r, self._posture_points[k][2] - p[2]),
        )
        seed_point = self.fk(q_seed)[:3, 3]
        facing = [self._facing(self._postures[k], self._posture_points[k], azimuth) for k in by_nearness]
        seeds = [*facing[:1], self._facing(q_seed, seed_point, azimuth), q_seed.copy(), *facing[1:]]
        for q in seeds:
            q[N_JOINTS - 1] = q_seed[N_JOINTS - 1]
        return seeds

    @staticmethod
    def _facing(q: np.ndarray, tcp_point: np.ndarray, azimuth: float) -> np.ndarray:
        """`q` with joint 1 turned so its TCP points along `azimuth`."""
        turned = q.copy()
        turned[0] += _wrap(azimuth - float(np.arctan2(tcp_point[1], tcp_point[0])))
        return turned

    def _turn_to_yaw(self, q: np.ndarray, p: np.ndarray, yaw: float, q6_seed: float) -> np.ndarray | None:
        """Preset joint 6 for the requested yaw (branch nearest the seed's), then polish with full-pose DLS."""
        J = pin.computeFrameJacobian(self._model, self._data, q, self._tcp, pin.LOCAL_WORLD_ALIGNED)
        yaw_rate = J[5, N_JOINTS - 1]
        q = q.copy()
        if abs(yaw_rate) > 0.5:
            pin.framesForwardKinematics(self._model, self._data, q)
            q6 = q[-1] + _wrap(yaw - tool_yaw(self._data.oMf[self._tcp].rotation)) / yaw_rate
            branches = [q6 + k * 2.0 * np.pi for k in (-1, 0, 1)]
            inside = [b for b in branches if self.lower[-1] <= b <= self.upper[-1]]
            if not inside:
                return None
            q[-1] = min(inside, key=lambda b: abs(b - q6_seed))
        return solve_top_down(self._model, self._data, self._tcp, p, q, self._limits, yaw, self._settings)

    def _verified(self, q: np.ndarray, p: np.ndarray, yaw: float | None) -> bool:
        if np.any(q < self.lower) or np.any(q > self.upper):
            return False
        pose = self.fk(q)
        if np.linalg.norm(pose[:3, 3] - p) > VERIFY_POSITION_M:
            return False
        if np.arccos(np.clip(-pose[2, 2], -1.0, 1.0)) > VERIFY_ANGLE_RAD:
            return False
        if yaw is not None and abs(_wrap(tool_yaw(pose[:3, :3]) - yaw)) > VERIFY_ANGLE_RAD:
            return False
        return self.keep_out_violation(q) is None

    def _reach_bound(self) -> tuple[np.ndarray, float]:
        """Joint 1's (fixed) origin and a bound on the TCP's distance from it: the summed link lengths."""
        pin.forwardKinematics(self._model, self._data, np.zeros(N_JOINTS))
        pin.updateFramePlacement(self._model, self._data, self._tcp)
        chain = [self._data.oMi[j].translation.copy() for j in range(1, N_JOINTS + 1)]
        chain.append(self._data.oMf[self._tcp].translation.copy())
        return chain[0], float(sum(np.linalg.norm(b - a) for a, b in pairwise(chain)))

    def _checked_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (N_JOINTS,) or not all_finite(q):
            raise ValueError(f"joint angles must be {N_JOINTS} finite values (rad), got {q!r}")
        return q
