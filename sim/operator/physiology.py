"""The latent state's drive of the signal generators: heart, breathing, perfusion, tremor, motion artefacts.

Each state shifts the operator's baseline (traits) by a relative HR change, a relative HRV-scale change, a
breathing-rate delta, a relative perfusion change and added tremor and artefact, all scaled by reactivity;
fatigue adds its own effect. Motion artefacts also follow each forearm's own master arm's speed (the arm that
moves shakes its sensor; the one holding still does not). The body does not jump: each channel follows its
target through a first-order lag, and the heart rate wanders slowly around it. The output feeds sim/signals:
PpgSynth.step(hr_bpm, hrv_scale, motion=artefact_sides[i], breath_bpm=, perfusion=),
RadarSynth.step(breath_bpm, hr_bpm) and ImuSynth.step(tremor=).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from msgspec.structs import astuple

from sim.operator.config import PhysiologyConfig
from sim.operator.traits import OperatorTraits

# Bounds that keep every generator inside its accepted input range.
HR_RANGE_BPM = (40.0, 180.0)
HRV_RANGE = (0.05, 3.0)
BREATH_RANGE_BPM = (6.0, 40.0)
PERFUSION_RANGE = (0.001, 0.05)


@dataclass(frozen=True, slots=True)
class PhysioDrive:
    """Per-step inputs of the PPG, radar and IMU generators."""

    hr_bpm: float
    hrv_scale: float  # multiplies beat-to-beat variability (RMSSD ∝ this)
    breath_bpm: float
    perfusion: float  # pulse amplitude as a fraction of the PPG DC level
    tremor: float  # IMU tremor factor (1 = resting physiological tremor)
    # PPG motion-artefact intensity of the left and the right forearm (0 = none, 1 ≈ three pulse amplitudes)
    artefact_sides: tuple[float, float]

    @property
    def artefact(self) -> float:
        """Both forearms' mean motion-artefact intensity."""
        return 0.5 * (self.artefact_sides[0] + self.artefact_sides[1])


def _speeds(joint_speed: float | tuple[float, float]) -> np.ndarray:
    """(left, right) joint-speed norms (rad/s); one number is both arms'."""
    v = np.broadcast_to(np.asarray(joint_speed, np.float64), (2,)).copy()
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError(f"joint speed must be finite and ≥ 0 (rad/s), got {joint_speed}")
    return v


# Channel order of PhysioDrive and DriveEffect alike; relative channels scale the baseline, the others add to it.
_RELATIVE = np.array([True, True, False, True, False, False])
_LOWER = np.array([HR_RANGE_BPM[0], HRV_RANGE[0], BREATH_RANGE_BPM[0], PERFUSION_RANGE[0], 0.0, 0.0])
_UPPER = np.array([HR_RANGE_BPM[1], HRV_RANGE[1], BREATH_RANGE_BPM[1], PERFUSION_RANGE[1], np.inf, np.inf])


def _baseline(traits: OperatorTraits) -> np.ndarray:
    return np.array([traits.base_hr_bpm, traits.hrv_scale, traits.breath_bpm, traits.perfusion, 1.0, 0.0])


def _target(baseline: np.ndarray, shift: np.ndarray) -> np.ndarray:
    return np.clip(np.where(_RELATIVE, baseline * (1.0 + shift), baseline + shift), _LOWER, _UPPER)


def _drive(x: np.ndarray, motion: np.ndarray) -> PhysioDrive:
    """The drive from the state channels `x` and the forearms' lagged motion artefacts."""
    values = x.tolist()
    return PhysioDrive(*values[:5], artefact_sides=(values[5] + float(motion[0]), values[5] + float(motion[1])))


def target_drive(
    state: str,
    traits: OperatorTraits,
    config: PhysiologyConfig,
    fatigue: float = 0.0,
    joint_speed: float | tuple[float, float] = 0.0,
) -> PhysioDrive:
    """The drive the body settles at in `state` (no lag), with `fatigue` in [0, 1] and the master arms'
    joint-speed norms (rad/s; left, right, or one for both) for motion artefacts."""
    if state not in config.state:
        raise ValueError(f"unknown affect state {state!r}; the states are {sorted(config.state)}")
    shift = traits.reactivity * np.array(astuple(config.state[state])) + fatigue * np.array(astuple(config.fatigue))
    return _drive(_target(_baseline(traits), shift), config.artefact_per_speed * _speeds(joint_speed))


class PhysioDriver:
    """The lagged drive of one operator; `step` once per simulation step."""

    def __init__(self, traits: OperatorTraits, config: PhysiologyConfig, rng: np.random.Generator | None = None):
        self._config = config
        self._rng = rng
        self._baseline = _baseline(traits)
        self._shift = {s: traits.reactivity * np.array(astuple(e)) for s, e in config.state.items()}
        self._fatigue_shift = np.array(astuple(config.fatigue))
        self._tau = np.array(astuple(config.tau_s))
        self._x = _target(self._baseline, self._shift["neutral"])
        self._motion = np.zeros(2)  # the forearms' lagged motion artefacts (left, right), with the artefact's lag
        self._wander = 0.0

    @property
    def drive(self) -> PhysioDrive:
        """The current drive (without the heart-rate wander)."""
        return _drive(self._x, self._motion)

    def step(
        self, dt_s: float, state: str, fatigue: float = 0.0, joint_speed: float | tuple[float, float] = 0.0
    ) -> PhysioDrive:
        """Moves each channel towards the target for `state` by its lag over `dt_s`; `joint_speed` is the
        master arms' joint-speed norms (rad/s; left, right, or one for both)."""
        if dt_s < 0:
            raise ValueError(f"time step must be ≥ 0, got {dt_s} s")
        if state not in self._shift:
            raise ValueError(f"unknown affect state {state!r}; the states are {sorted(self._shift)}")
        speeds = _speeds(joint_speed)  # checked before any state moves
        shift = self._shift[state] + fatigue * self._fatigue_shift
        gain = 1.0 - np.exp(-dt_s / self._tau)
        self._x += gain * (_target(self._baseline, shift) - self._x)
        self._motion += gain[5] * (self._config.artefact_per_speed * speeds - self._motion)
        d = _drive(self._x, self._motion)
        if self._rng is None or self._config.hr_wander_bpm <= 0:
            return d
        # a slow Ornstein–Uhlenbeck wander: the heart is never quite at its set point
        rho = math.exp(-dt_s / self._config.hr_wander_tau_s)
        noise = float(self._rng.standard_normal())
        self._wander = rho * self._wander + math.sqrt(1.0 - rho * rho) * self._config.hr_wander_bpm * noise
        return replace(d, hr_bpm=min(max(d.hr_bpm + self._wander, HR_RANGE_BPM[0]), HR_RANGE_BPM[1]))
