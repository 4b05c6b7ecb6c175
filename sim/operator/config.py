"""The simulated operator's typed configuration (sim/config/operator.toml is the only source of its numbers).

Every field is required, so the TOML file, not a class default, holds each calibrated value; the calibration
that produced them is documented in sim/operator/calibrate.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import msgspec

from common.config import load_config
from common.labels import AFFECT_STATES

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[1] / "config" / "operator.toml"

Probability = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Positive = Annotated[float, msgspec.Meta(gt=0.0, le=1e6)]
NonNegative = Annotated[float, msgspec.Meta(ge=0.0, le=1e6)]
StateTable = dict[str, float]

AFFECT_FEATURES: tuple[str, ...] = (
    "start",  # the opening phase of a trial, fading out by `start_until`
    "middle",  # the working phase between opening and release
    "release",  # the closing phase, rising from `release_from` to the end
    "difficulty",  # task difficulty over skill
    "precision",  # a precision sub-goal is pending (grasp/insert alignment), times the difficulty over skill
    "error",  # error arousal: +1 per task error, decaying
    "fatigue",  # accumulated fatigue in [0, 1]
    "assist",  # assistance is active on either pair
    "relief",  # help arrived during an adverse spell, decaying
    "success",  # a sub-goal was just achieved, decaying
    "annoyance",  # unannounced help during focus, decaying
    "engagement",  # the robot just helped: the operator watches the partner instead of idling, decaying
)
# Features whose pull towards adverse states scales with the operator's reactivity.
STRESSOR_FEATURES: tuple[str, ...] = ("difficulty", "precision", "error", "fatigue", "annoyance")


def _check_states(where: str, table: dict[str, object], *, complete: bool) -> None:
    unknown = sorted(set(table) - set(AFFECT_STATES))
    if unknown:
        raise ValueError(f"{where}: unknown affect states {unknown}; the states are {', '.join(AFFECT_STATES)}")
    missing = [s for s in AFFECT_STATES if s not in table]
    if complete and missing:
        raise ValueError(f"{where}: missing affect states {missing}")


class Spread(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A population distribution: normal(mean, sd) clipped to [lo, hi]."""

    mean: float
    sd: NonNegative
    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not self.lo <= self.mean <= self.hi:
            raise ValueError(f"spread mean {self.mean} lies outside [{self.lo}, {self.hi}]")


class PopulationConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How individual traits vary across participants."""

    base_hr_bpm: Spread
    hrv_scale: Spread
    breath_bpm: Spread
    perfusion: Spread
    reactivity: Spread
    expressiveness: Spread
    skill: Spread
    fatigability: Spread
    annotation_noise: Spread
    smile_when_confused: Probability  # share of operators who smile while frustrated or stressed
    frown_when_focused: Probability  # share who knit their brows while focused


class ReappraisalConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Probability that an event makes the operator re-draw the state at once instead of at the dwell's end."""

    error: Probability
    precision: Probability  # a precision sub-goal begins
    success: Probability
    assist_start: Probability
    assist_end: Probability


class AffectConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The latent semi-Markov affect process (sim/operator/affect.py)."""

    initial_state: str
    dwell_s: StateTable  # mean dwell per state
    dwell_shape: Positive  # gamma shape of the dwell distributions (1 = exponential)
    base: StateTable  # base logits of the next-state draw
    weights: dict[str, StateTable]  # feature → state → logit weight (absent = 0)
    task_difficulty: list[Annotated[float, msgspec.Meta(ge=0.0, le=2.0)]]  # per task 1, 2, 3
    start_until: Probability
    release_from: Probability
    error_tau_s: Positive
    relief_tau_s: Positive
    success_tau_s: Positive
    annoyance_tau_s: Positive
    engagement_tau_s: Positive
    assist_recovery: Probability  # help during an adverse spell scales the spell's remaining dwell by this
    unsought_engagement: Probability  # engagement after help the operator did not need (1 after needed help)
    annoy_prob: Probability  # unannounced help during focus annoys with this probability (times reactivity)
    reappraise: ReappraisalConfig

    def __post_init__(self) -> None:
        if self.initial_state not in AFFECT_STATES:
            raise ValueError(f"affect.initial_state {self.initial_state!r} is not one of {AFFECT_STATES}")
        _check_states("affect.dwell_s", self.dwell_s, complete=True)
        _check_states("affect.base", self.base, complete=True)
        if any(v <= 0 for v in self.dwell_s.values()):
            raise ValueError(f"affect.dwell_s must be positive, got {self.dwell_s}")
        for feature, table in self.weights.items():
            if feature not in AFFECT_FEATURES:
                raise ValueError(f"affect.weights: unknown feature {feature!r}; the features are {AFFECT_FEATURES}")
            _check_states(f"affect.weights.{feature}", table, complete=False)
        if len(self.task_difficulty) != 3:
            raise ValueError(f"affect.task_difficulty needs 3 values (tasks 1–3), got {self.task_difficulty}")
        if not self.start_until < self.release_from:
            raise ValueError(f"affect.start_until {self.start_until} must be below release_from {self.release_from}")


class DriveEffect(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A state's (or fatigue's) effect on physiology: relative HR, relative HRV scale, breathing bpm delta,
    relative perfusion, added tremor factor, added motion-artefact intensity."""

    hr: float = 0.0
    hrv: float = 0.0
    breath: float = 0.0
    perfusion: float = 0.0
    tremor: float = 0.0
    artefact: float = 0.0


class PhysiologyConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Latent state → drive of the PPG, radar and IMU generators (sim/operator/physiology.py)."""

    state: dict[str, DriveEffect]
    fatigue: DriveEffect
    artefact_per_speed: NonNegative  # motion-artefact intensity per rad/s of master-joint speed
    tau_s: DriveEffect  # first-order lag of each channel (s); all must be positive
    hr_wander_bpm: NonNegative  # sd of the slow heart-rate wander
    hr_wander_tau_s: Positive

    def __post_init__(self) -> None:
        _check_states("physiology.state", self.state, complete=True)
        if min(msgspec.structs.astuple(self.tau_s)) <= 0:
            raise ValueError(f"physiology.tau_s must all be positive, got {self.tau_s}")


class FaceOffset(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Expression offsets from the neutral face (sim/face_render.py's units; absent = 0)."""

    smile: float = 0.0
    brow_lower: float = 0.0
    brow_inner: float = 0.0
    eye_open: float = 0.0
    gaze_y: float = 0.0
    head_dy: float = 0.0


class FaceState(FaceOffset, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A state's expression offsets and its blink, gaze and head-motion statistics."""

    blink_per_min: Positive
    gaze_jitter: NonNegative  # sd of a fixation's gaze offset
    saccade_per_s: NonNegative
    head_sway_px: NonNegative
    tilt_sway_deg: NonNegative


class FaceConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Latent state → face parameters of sim/face_render.py (sim/operator/face.py)."""

    neutral_eye_open: Probability
    state: dict[str, FaceState]
    smile_when_confused: FaceOffset  # added in frustrated and stressed for operators with the trait
    frown_when_focused: FaceOffset  # added in focused for operators with the trait
    expression_tau_s: Positive
    head_tau_s: Positive
    blink_s: Positive

    def __post_init__(self) -> None:
        _check_states("face.state", self.state, complete=True)


class ErrorConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Per-attempt probabilities of task errors (sim/operator/errors.py)."""

    base: dict[str, Probability]  # misgrasp, drop, misplacement at difficulty 0, calm, skill 1
    difficulty_gain: NonNegative  # p × (1 + gain · difficulty)
    adverse_factor: Annotated[float, msgspec.Meta(ge=1.0, le=100.0)]  # p × this in an adverse state
    fatigue_gain: NonNegative  # p × (1 + gain · fatigue)
    skill_exponent: NonNegative  # p × skill^(−exponent)
    max_prob: Probability


class HandsConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The master-arm motion planner (sim/operator/hands.py)."""

    rest_q: list[float]
    clearance_m: Positive  # approach and carry height above the pick and place points
    min_clearance_m: Positive  # lowest clearance tried when the arm cannot reach the higher one
    offer_clearance_m: NonNegative  # a held-up host's middle: the other slave reaches this far above its top
    open_m: NonNegative  # gripper opening before a grasp
    closed_m: NonNegative  # commanded opening once closed on an object
    grip_s: Positive  # duration of opening or closing the gripper
    fitts_a_s: NonNegative  # movement time = (a + b · log2(1 + D/W)) / skill
    fitts_b_s: Positive
    free_width_m: Positive  # W of free moves
    grasp_tolerance_m: Positive  # W of grasp and place descents; a misgrasp aims beyond it
    place_tolerance_m: Positive
    error_offset: list[Positive]  # a misgrasp or misplacement lands this many tolerances off, [lo, hi]
    overshoot: NonNegative  # fraction of a reach's length it overshoots before the correction
    aim_sd_m: NonNegative  # lateral aiming error of a reach, at skill 1, calm
    corrections_mean: NonNegative  # mean number of corrective sub-movements before a descent
    correction_gain: Probability  # residual aiming error kept by each correction
    look_s: Positive  # median pause before a reach starts (finding the object on the camera view)
    hesitation_s: Positive  # median pause before each corrective sub-movement
    hesitation_sd: NonNegative  # log-normal spread of pauses
    adverse_slowdown: Annotated[float, msgspec.Meta(ge=1.0, le=10.0)]  # pauses and corrections × this when adverse
    adverse_noise: Annotated[float, msgspec.Meta(ge=1.0, le=10.0)]  # joint noise × this when adverse
    fatigue_slowdown: NonNegative  # movement time × (1 + this · fatigue)
    noise_rad: NonNegative  # amplitude of the smooth joint noise at skill 1, calm

    def __post_init__(self) -> None:
        if len(self.rest_q) != 6 or len(self.error_offset) != 2 or self.error_offset[0] > self.error_offset[1]:
            raise ValueError(f"hands.rest_q needs 6 angles and error_offset [lo, hi], got {self.rest_q}")
        if self.min_clearance_m > self.clearance_m:
            raise ValueError("hands.min_clearance_m must not exceed clearance_m")


class AnnotationConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Rule-flagged moments and the self-report at each (sim/annotation.py)."""

    shift_lag_s: list[NonNegative]  # a state-shift flag lands this long after the shift, uniform [lo, hi]
    merge_s: NonNegative  # flags closer than this are one moment
    checkins_per_trial: Annotated[int, msgspec.Meta(ge=0, le=1000)]  # evenly spread review check-ins
    same_category: NonNegative  # confusion weight of a state in the same category
    adjacent: NonNegative  # confusion weight of a listed neighbour pair
    other: NonNegative  # confusion weight of any other state
    neighbours: list[list[str]]

    def __post_init__(self) -> None:
        for pair in self.neighbours:
            if len(pair) != 2 or any(s not in AFFECT_STATES for s in pair):
                raise ValueError(f"annotation.neighbours: {pair} is not a pair of affect states")
        if len(self.shift_lag_s) != 2 or self.shift_lag_s[0] > self.shift_lag_s[1]:
            raise ValueError(f"annotation.shift_lag_s must be [lo, hi], got {self.shift_lag_s}")


class StageSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One stage of a task in the calibration harness: its time at skill 1, whether it needs precision, the task
    error that can end it ("" for none), and whether completing it achieves a sub-goal."""

    name: str
    duration_s: Positive
    precision: bool
    error: str = ""
    subgoal_end: bool = False


class TaskSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A task as the calibration harness sees it: `stages` done `repeat` times, within a time limit."""

    repeat: Annotated[int, msgspec.Meta(ge=1, le=50)]
    stages: list[StageSpec]
    time_limit_s: Positive

    def __post_init__(self) -> None:
        if not any(s.subgoal_end for s in self.stages):
            raise ValueError("calibration task needs stages, at least one of which ends a sub-goal")


class CalibrationConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The world-free study harness (sim/operator/calibrate.py)."""

    tasks: list[TaskSpec]  # tasks 1, 2, 3
    duration_sd: NonNegative  # relative spread of each stage's duration
    rest_s: NonNegative  # break between trials (fatigue recovers)
    detect_s: NonNegative  # group C: adverse this long before the affect trigger fires (H plus estimator lag)
    linger_s: NonNegative  # group B: a precision stage this long fires the geometry rule
    cooldown_s: NonNegative
    notice_prob: Probability  # the operator notices the assistance pop-up
    assisted_speedup: Positive  # an assisted stage takes this fraction of its time
    assisted_error_factor: NonNegative  # and errs this much as often
    dt_s: Positive

    def __post_init__(self) -> None:
        if len(self.tasks) != 3:
            raise ValueError(f"calibration.tasks needs tasks 1–3, got {len(self.tasks)}")


class FatigueConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Fatigue grows with effort on task and recovers at rest (sim/operator/fatigue.py)."""

    rate_per_s: Positive  # at effort 1, fatigability 1
    difficulty_effort: NonNegative  # effort = 1 + this × difficulty
    recovery_tau_s: Positive


class OperatorConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    population: PopulationConfig
    affect: AffectConfig
    fatigue: FatigueConfig
    errors: ErrorConfig
    physiology: PhysiologyConfig
    face: FaceConfig
    hands: HandsConfig
    annotation: AnnotationConfig
    calibration: CalibrationConfig


def load_operator_config(path: str | Path | None = None, overrides: list[str] | None = None) -> OperatorConfig:
    """sim/config/operator.toml (or `path`), with `section.field=value` overrides."""
    return load_config(DEFAULT_CONFIG_PATH if path is None else path, OperatorConfig, overrides)
