"""The operator's hands on the master arms: human-like pick-and-place reaches, planned once per sub-goal.

A reach is a look for the object → approach above it → corrective sub-movements (overshoot, then
corrections, each after a hesitation) → descend → close → lift → carry above the goal → corrections → descend
→ open → retreat.
Each Cartesian waypoint is solved once with the top-down IK and joined to the next by a minimum-jerk
joint-space segment whose duration follows Fitts' law (a + b·log2(1 + D/W)) / skill, so a step only evaluates
one polynomial (between waypoints the TCP strays a millimetre or two from the straight line, as a hand does,
and stays top-down only approximately). Pauses and corrections grow when the operator is adverse; aim spreads
shrink with skill. At most one error per reach is drawn from sim/operator/errors.py, and the hands make it
physically: a misgrasp closes beyond the grasp tolerance, a drop opens mid-carry, a misplacement opens beyond
the place tolerance; the world judges the outcome. A smooth joint noise rides on every command. The arm pose
vector is the six master joint angles (rad) and the gripper opening (m).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from common.labels import PAIRS
from sim.operator.config import ErrorConfig, HandsConfig
from sim.operator.errors import ERROR_KINDS, draw_error
from sim.operator.minjerk import MinJerkSegment, Track
from sim.operator.traits import OperatorTraits

if TYPE_CHECKING:
    from services.arm_controller.kinematics import ArmKinematics

PRECISION_PHASES = ("align", "descend")
NOISE_LINES = 3
OVERSHOOT_BACKOFF = (1.0, 0.5, 0.25, 0.0)  # fractions of a drawn overshoot tried, largest first
MAX_CORRECTIONS = 4
ALIGN_LABEL, ALIGN_SPEED_RAD_S = "align_master", 1.0  # the hand's move onto the slave's pose, at most this fast
# A clean reach's final aim lands well inside the tolerance: lateral sd and cap as fractions of it.
CLEAN_AIM_SD, CLEAN_AIM_MAX = 0.2, 0.5
NOISE_BAND_HZ = (0.3, 1.5)


@dataclass(frozen=True, slots=True, eq=False)
class Reach:
    """A pick-and-place sub-goal as the operator sees it, in the pair's base frame (m).

    `pick_p` and `place_p` are the TCP points where the fingers close and open; with `release=False` the
    object is held at `place_p` (the holding arm of task 3). `held`: the object is already in the hand (an
    assist or an alignment replaced the reach after the grasp), so the reach starts with the carry.
    `tolerance_m` overrides the configured grasp and place tolerances (the world's), `yaw` the free tool yaw.
    """

    pair: str
    pick_p: np.ndarray
    place_p: np.ndarray
    release: bool = True
    held: bool = False
    yaw: float | None = None
    grasp_tolerance_m: float | None = None
    place_tolerance_m: float | None = None


@dataclass(frozen=True, slots=True, eq=False)
class ReachPlan:
    """The planned motion of one pair: its track, the error the operator will make (None, "misgrasp", "drop",
    "misplacement") and the spans of precision work (alignment and descents)."""

    pair: str
    track: Track
    error: str | None
    precision_spans: list[tuple[float, float]] = field(default_factory=list)

    @property
    def t_end_s(self) -> float:
        return self.track.t_end_s


@dataclass(frozen=True, slots=True, eq=False)
class HandsCommand:
    """Master targets of both pairs at one step: joints (rad, 6), gripper opening (m), joint-speed norm
    (rad/s, for motion artefacts) and the motion phase label."""

    q: dict[str, np.ndarray]
    gripper_m: dict[str, float]
    joint_speed: dict[str, float]
    phase: dict[str, str]

    def precision(self, pair: str) -> bool:
        return self.phase[pair] in PRECISION_PHASES


def fitts_time(distance_m: float, width_m: float, skill: float, config: HandsConfig, fatigue: float = 0.0) -> float:
    """Movement time of a reach over `distance_m` onto a target `width_m` wide (Fitts' law), in seconds."""
    index_of_difficulty = math.log2(1.0 + distance_m / width_m)
    t = (config.fitts_a_s + config.fitts_b_s * index_of_difficulty) / skill
    return max(t, 0.05) * (1.0 + config.fatigue_slowdown * fatigue)


class _Noise:
    """Smooth joint noise: a few sinusoids per joint, amplitude set per reach."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._w = 2 * np.pi * rng.uniform(*NOISE_BAND_HZ, size=(NOISE_LINES, 6))
        self._phase = rng.uniform(0, 2 * np.pi, size=(NOISE_LINES, 6))
        self.amplitude = 0.0

    def at(self, t_s: float) -> np.ndarray:
        return self.amplitude / math.sqrt(NOISE_LINES / 2) * np.sin(self._w * t_s + self._phase).sum(axis=0)


class HandsPlanner:
    """Both hands of one operator. `plan` a reach per sub-goal, `command(t)` at every simulation step."""

    def __init__(
        self,
        traits: OperatorTraits,
        rng: np.random.Generator,
        hands: HandsConfig,
        errors: ErrorConfig,
        kinematics: ArmKinematics | None = None,
        pairs: Sequence[str] = PAIRS,
        t0_s: float = 0.0,
    ) -> None:
        if kinematics is None:
            from services.arm_controller.kinematics import ArmKinematics

            kinematics = ArmKinematics.default()
        self._kin = kinematics
        self._ceiling = TopDownCeiling(kinematics)
        self._traits, self._rng, self._cfg, self._errors = traits, rng, hands, errors
        rest = np.append(np.asarray(hands.rest_q, dtype=float), hands.open_m)
        self._tracks = {p: Track([MinJerkSegment(t0_s, 1e-3, rest, rest, "rest")]) for p in pairs}
        self._noise = {p: _Noise(rng) for p in pairs}
        for pair in pairs:
            self.set_steadiness(pair, adverse=False, fatigue=0.0)

    def set_steadiness(self, pair: str, *, adverse: bool, fatigue: float) -> None:
        """Sets how much the pair's hand wanders (e.g. while holding still for long in task 3)."""
        c = self._cfg
        scale = (c.adverse_noise if adverse else 1.0) * (1.0 + fatigue) / self._traits.skill
        self._noise[pair].amplitude = c.noise_rad * scale

    def busy(self, pair: str, t_s: float) -> bool:
        """Whether the pair's current plan is still moving at `t_s`."""
        return t_s < self._tracks[pair].t_end_s

    def parked(self, pair: str, t_s: float) -> bool:
        """Whether the pair's plan is done and left the hand where its work ended, not at rest."""
        track = self._tracks[pair]
        return t_s >= track.t_end_s and track.segments[-1].label != "rest"

    def pose(self, pair: str, t_s: float) -> np.ndarray:
        """The planned pose vector (6 joints + gripper) without noise."""
        return self._tracks[pair].at(t_s)[0]

    def command(self, t_s: float) -> HandsCommand:
        """Both pairs' master targets at `t_s` (a pure lookup: any time may be asked, in any order)."""
        q, grip, speed, phase = {}, {}, {}, {}
        for pair, track in self._tracks.items():
            x, v, label = track.at(t_s)
            q[pair] = x[:6] + self._noise[pair].at(t_s)
            grip[pair] = float(x[6])
            speed[pair] = math.sqrt(float(v[:6] @ v[:6]))
            if t_s >= track.t_end_s:  # the plan is done: the hand rests, or holds where the plan left it
                label = "rest" if track.segments[-1].label == "rest" else "hold"
            phase[pair] = label
        return HandsCommand(q, grip, speed, phase)

    def sync(self, t_s: float, pair: str, q: np.ndarray, gripper_m: float) -> None:
        """The pair was moved by someone else (an assist episode): hold where it is now."""
        x = np.append(np.asarray(q, dtype=float), gripper_m)
        self._tracks[pair] = Track([MinJerkSegment(t_s, 1e-3, x, x, "hold")])

    def go_rest(self, t_s: float, pair: str, *, keep_grip: bool = False) -> ReachPlan:
        """Back to the rest pose (end of a task, or the idle pair), opening the gripper to open_m on the way;
        with `keep_grip` the gripper stays as it is (a hand leaving what it just released: closing it there
        would grasp the object again)."""
        start = self.pose(pair, t_s)
        rest = np.append(np.asarray(self._cfg.rest_q, dtype=float), start[6] if keep_grip else self._cfg.open_m)
        p0, p1 = self._kin.fk(start[:6])[:3, 3], self._kin.fk(rest[:6])[:3, 3]
        duration = fitts_time(float(np.linalg.norm(p1 - p0)), self._cfg.free_width_m, self._traits.skill, self._cfg)
        return self._install(pair, [MinJerkSegment(t_s, duration, start, rest, "rest")], None, [])

    def align(self, t_s: float, pair: str, q: np.ndarray, gripper_m: float) -> ReachPlan:
        """Brings the master to pose `q` (the slave's) in one smooth joint move, as the arm controller's display
        asks before it relays a pair; replaces the pair's current plan."""
        start = self.pose(pair, t_s)
        target = np.append(np.asarray(q, dtype=float), gripper_m)
        p0, p1 = self._kin.fk(start[:6])[:3, 3], self._kin.fk(target[:6])[:3, 3]
        fitts = fitts_time(float(np.linalg.norm(p1 - p0)), self._cfg.free_width_m, self._traits.skill, self._cfg)
        duration = max(fitts, float(np.max(np.abs(target[:6] - start[:6]))) / ALIGN_SPEED_RAD_S)
        return self._install(pair, [MinJerkSegment(t_s, duration, start, target, ALIGN_LABEL)], None, [])

    def aligning(self, pair: str, t_s: float) -> bool:
        """Whether the pair's hand is still on its way to the slave's pose (`align`)."""
        track = self._tracks[pair]
        return t_s < track.t_end_s and track.segments[-1].label == ALIGN_LABEL

    def plan(self, t_s: float, reach: Reach, *, difficulty: float, adverse: bool, fatigue: float = 0.0) -> ReachPlan:
        """Plans `reach` from where the pair is at `t_s`; replaces the pair's current plan."""
        if reach.pair not in self._tracks:
            raise ValueError(f"unknown pair {reach.pair!r}; the pairs are {sorted(self._tracks)}")
        error = self._draw_error(reach, difficulty, adverse, fatigue)
        self.set_steadiness(reach.pair, adverse=adverse, fatigue=fatigue)
        strain = _Strain(adverse, difficulty, fatigue)
        builder = _ReachBuilder(self._kin, self._ceiling, self._traits, self._cfg, self._rng, reach, strain)
        segments, spans = builder.build(t_s, self.pose(reach.pair, t_s), error)
        return self._install(reach.pair, segments, error, spans)

    def _install(self, pair: str, segments: list[MinJerkSegment], error: str | None, spans: list) -> ReachPlan:
        plan = ReachPlan(pair, Track(segments), error, spans)
        self._tracks[pair] = plan.track
        return plan

    def _draw_error(self, reach: Reach, difficulty: float, adverse: bool, fatigue: float) -> str | None:
        # ERROR_KINDS is in the order the stages come: the first error ends the reach; a held object is never placed,
        # and one already in the hand is not grasped again
        kinds = tuple(
            k for k in ERROR_KINDS if (reach.release or k != "misplacement") and not (reach.held and k == "misgrasp")
        )
        for kind in kinds:
            if draw_error(kind, self._rng, difficulty, adverse, self._traits.skill, self._errors, fatigue):
                return kind
        return None


@dataclass(frozen=True, slots=True)
class _Strain:
    """What slows and spreads a reach: the operator's state, the task's difficulty, fatigue."""

    adverse: bool
    difficulty: float
    fatigue: float


class _ReachBuilder:
    """Builds one reach's segments, waypoint by waypoint, seeding each IK with the previous solution."""

    def __init__(
        self,
        kin: ArmKinematics,
        ceiling: TopDownCeiling,
        traits: OperatorTraits,
        config: HandsConfig,
        rng: np.random.Generator,
        reach: Reach,
        strain: _Strain,
    ) -> None:
        self._kin, self._ceiling, self._traits, self._cfg, self._rng = kin, ceiling, traits, config, rng
        self._reach, self._strain = reach, strain
        self._slow = config.adverse_slowdown if strain.adverse else 1.0
        self._t = 0.0
        self._x = np.zeros(7)
        self._segments: list[MinJerkSegment] = []
        self._spans: list[tuple[float, float]] = []

    def build(
        self, t_s: float, start: np.ndarray, error: str | None
    ) -> tuple[list[MinJerkSegment], list[tuple[float, float]]]:
        """Segments from pose `start` at `t_s`, making `error` if one is given, and the precision spans."""
        self._t, self._x = t_s, start.copy()
        c, r = self._cfg, self._reach
        grasp_tol = r.grasp_tolerance_m or c.grasp_tolerance_m
        place_tol = r.place_tolerance_m or c.place_tolerance_m
        pick = np.asarray(r.pick_p, dtype=float)
        place = np.asarray(r.place_p, dtype=float)
        pick_aim = pick + self._final_offset(grasp_tol, error == "misgrasp") if not r.held else pick
        self._pause("look", self._hesitation(c.look_s))  # finding the object (or the goal) on the camera view
        if not r.held:
            self._aimed_move(pick_aim, grasp_tol, gripper=c.open_m)
            self._descend(pick_aim, grasp_tol)
            self._grip(c.closed_m, "close")
            self._move(self._above(pick_aim), c.free_width_m, "lift", over=pick_aim)
        if error == "misgrasp":
            self._pause("notice")
            return self._segments, self._spans
        place_aim = place + self._final_offset(place_tol, error == "misplacement")
        if error == "drop":
            way = 0.5 * (self._above(pick_aim) + self._above(place_aim))
            self._move(way, c.free_width_m, "carry", over=np.maximum(pick_aim, place_aim))
            self._grip(c.open_m, "drop")
            self._pause("notice")
            return self._segments, self._spans
        self._aimed_move(place_aim, place_tol, gripper=None, first_label="carry")
        self._descend(place_aim, place_tol)
        if r.release:
            self._grip(c.open_m, "open")
            self._move(self._above(place_aim), c.free_width_m, "retreat", over=place_aim)
        return self._segments, self._spans

    def _final_offset(self, tolerance: float, erring: bool) -> np.ndarray:
        """Lateral offset of the final aim: beyond the tolerance when erring, well inside it otherwise."""
        angle = self._rng.uniform(0.0, 2 * np.pi)
        if erring:
            radius = tolerance * self._rng.uniform(*self._cfg.error_offset)
        else:
            radius = min(abs(self._rng.normal(0.0, CLEAN_AIM_SD * tolerance)), CLEAN_AIM_MAX * tolerance)
        return radius * np.array([math.cos(angle), math.sin(angle), 0.0])

    def _above(self, p: np.ndarray) -> np.ndarray:
        return p + np.array([0.0, 0.0, self._cfg.clearance_m])

    def _aimed_move(self, aim: np.ndarray, tolerance: float, gripper: float | None, first_label: str = "approach"):
        """Overshooting primary movement above `aim`, then corrective sub-movements onto it."""
        c = self._cfg
        here = self._tcp()
        above = self._above(aim)
        travel = above - here
        travel[2] = 0.0
        lateral = self._rng.normal(0.0, c.aim_sd_m / self._traits.skill, 3) * np.array([1.0, 1.0, 0.0])
        overshoot = c.overshoot * travel + lateral
        for scale in OVERSHOOT_BACKOFF:  # an overshoot beyond the arm's reach is cut short, not attempted
            if self._reachable(above + scale * overshoot, aim):
                break
        overshoot = scale * overshoot
        self._move(above + overshoot, c.free_width_m, first_label, gripper, over=aim)
        n = self._rng.poisson(c.corrections_mean * self._slow * (1.0 + self._strain.difficulty) / self._traits.skill)
        t_align = self._t
        residual = overshoot
        for _ in range(min(int(n), MAX_CORRECTIONS)):
            residual = residual * c.correction_gain
            if np.linalg.norm(residual) < 0.2 * tolerance:
                break  # close enough that only the final, aimed sub-movement remains
            if not self._reachable(above + residual, aim):
                continue
            self._pause("align", self._hesitation())
            self._move(above + residual, tolerance, "align", over=aim)
        self._pause("align", self._hesitation())
        self._move(above, tolerance, "align", over=aim)
        self._spans.append((t_align, self._t))

    def _descend(self, aim: np.ndarray, tolerance: float) -> None:
        t0 = self._t
        self._move(aim, tolerance, "descend")
        self._spans.append((t0, self._t))

    def _hesitation(self, median_s: float | None = None) -> float:
        c = self._cfg
        return float((median_s or c.hesitation_s) * self._slow * self._rng.lognormal(0.0, c.hesitation_sd))

    def _tcp(self) -> np.ndarray:
        return self._kin.fk(self._x[:6])[:3, 3]

    def _move(
        self, p: np.ndarray, width: float, label: str, gripper: float | None = None, over: np.ndarray | None = None
    ) -> None:
        """A minimum-jerk move to TCP point `p`; a waypoint `over` a pick or place point may be lowered
        towards the minimum clearance above it where the arm cannot reach it."""
        q = self._solve(p, over)
        target = np.append(q, self._x[6] if gripper is None else gripper)
        distance = float(np.linalg.norm(p - self._tcp()))
        duration = fitts_time(distance, width, self._traits.skill, self._cfg, self._strain.fatigue)
        self._append(target, duration, label)

    def _grip(self, opening: float, label: str) -> None:
        target = self._x.copy()
        target[6] = opening
        self._append(target, self._cfg.grip_s, label)

    def _pause(self, label: str, duration: float | None = None) -> None:
        self._append(self._x.copy(), duration or self._hesitation(), label)

    def _append(self, target: np.ndarray, duration: float, label: str) -> None:
        seg = MinJerkSegment(self._t, duration, self._x, target, label)
        self._segments.append(seg)
        self._t, self._x = seg.t1_s, target

    def _solve(self, p: np.ndarray, over: np.ndarray | None = None) -> np.ndarray:
        """Top-down IK for `p`; a waypoint `over` a point is lowered towards it where the arm cannot reach it."""
        q = self._lowered(p, over)
        if q is None:
            where = np.round(p, 3).tolist()
            raise ValueError(f"pair {self._reach.pair}: TCP point {where} m is outside the top-down reach")
        return q

    def _reachable(self, p: np.ndarray, over: np.ndarray) -> bool:
        return self._lowered(p, over) is not None

    def _lowered(self, p: np.ndarray, over: np.ndarray | None) -> np.ndarray | None:
        kin, c = self._kin, self._cfg
        if over is None:
            return kin.ik_top_down(p, self._x[:6], self._reach.yaw)
        # down to the minimum clearance over the point, then (an aim at the slab's edge) level with it; from
        # just under the slab's ceiling there, as heights above it fail (and a failing IK costs the most)
        top = min(float(p[2]), self._ceiling.at(math.hypot(p[0], p[1])))
        heights = [*np.arange(top, over[2] + c.min_clearance_m - 1e-9, -0.01), over[2]]
        for z in heights:
            q = kin.ik_top_down(np.array([p[0], p[1], z]), self._x[:6], self._reach.yaw)
            if q is not None:
                return q
        return None


class TopDownCeiling:
    """The highest TCP z at which the arm reaches a point with the tool straight down, by distance from its
    base axis (the top-down workspace is a thin slab): bisected with the IK once per 5 mm ring, on first use,
    at both edges of the ring (the lower one counts), less a 2 mm margin. A guess to start from; the IK of
    the actual point decides."""

    RING_M = 0.005
    MARGIN_M = 0.002

    def __init__(self, kinematics: ArmKinematics, z_range: tuple[float, float] = (0.0, 0.25)) -> None:
        self._kin = kinematics
        self._z_range = z_range
        self._edges: dict[int, float] = {}

    def at(self, radius_m: float) -> float:
        ring = math.floor(radius_m / self.RING_M)
        return min(self._edge(ring), self._edge(ring + 1)) - self.MARGIN_M

    def _edge(self, k: int) -> float:
        if k not in self._edges:
            self._edges[k] = self._bisect(k * self.RING_M)
        return self._edges[k]

    def _bisect(self, r: float) -> float:
        kin, (lo, hi) = self._kin, self._z_range
        seed = np.zeros(6)
        if kin.ik_top_down(np.array([r, 0.0, lo]), seed) is None:
            return math.inf  # nothing reachable at the table here: the guess does not limit the IK
        if kin.ik_top_down(np.array([r, 0.0, hi]), seed) is not None:
            return hi
        for _ in range(7):  # 2 mm
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if kin.ik_top_down(np.array([r, 0.0, mid]), seed) is not None else (lo, mid)
        return lo
