"""The latent state's drive of the signal generators: heart, breathing, perfusion, tremor, motion artefacts.

Each state shifts the operator's baseline (traits) by a relative HR change, a relative HRV-scale change, a
breathing-rate delta, a relative perfusion change and added tremor and artefact, all scaled by reactivity;
fatigue adds its own effect. Motion artefacts also follow the master arms' speed. The body does not jump: each
channel follows its target through a first-order lag, and the heart rate wanders slowly around it. The output
feeds sim/signals: PpgSynth.step(hr_bpm, hrv_scale, motion=artefact, breath_bpm=, perfusion=),
RadarSynth.step(breath_bpm, hr_bpm) and ImuSynth.step(tremor=).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
    artefact: float  # PPG motion-artefact intensity (0 = none, 1 ≈ three pulse amplitudes)


# Channel order of PhysioDrive and DriveEffect alike; relative channels scale the baseline, the others add to it.
_RELATIVE = np.array([True, True, False, True, False, False])
_LOWER = np.array([HR_RANGE_BPM[0], HRV_RANGE[0], BREATH_RANGE_BPM[0], PERFUSION_RANGE[0], 0.0, 0.0])
_UPPER = np.array([HR_RANGE_BPM[1], HRV_RANGE[1], BREATH_RANGE_BPM[1], PERFUSION_RANGE[1], np.inf, np.inf])


def _baseline(traits: OperatorTraits) -> np.ndarray:
    return np.array([traits.base_hr_bpm, traits.hrv_scale, traits.breath_bpm, traits.perfusion, 1.0, 0.0])


def _target(baseline: np.ndarray, shift: np.ndarray, artefact_per_speed: float, joint_speed: float) -> np.ndarray:
    x = np.where(_RELATIVE, baseline * (1.0 + shift), baseline + shift)
    x[5] += artefact_per_speed * joint_speed
    return np.clip(x, _LOWER, _UPPER)


def target_drive(
    state: str, traits: OperatorTraits, config: PhysiologyConfig, fatigue: float = 0.0, joint_speed: float = 0.0
) -> PhysioDrive:
    """The drive the body settles at in `state` (no lag), with `fatigue` in [0, 1] and the master arms'
    joint-speed norm (rad/s) for motion artefacts."""
    if state not in config.state:
        raise ValueError(f"unknown affect state {state!r}; the states are {sorted(config.state)}")
    shift = traits.reactivity * np.array(astuple(config.state[state])) + fatigue * np.array(astuple(config.fatigue))
    return PhysioDrive(*_target(_baseline(traits), shift, config.artefact_per_speed, joint_speed).tolist())


class PhysioDriver:
    """The lagged drive of one operator; `step` once per simulation step."""

    def __init__(self, traits: OperatorTraits, config: PhysiologyConfig, rng: np.random.Generator | None = None):
        self._config = config
        self._rng = rng
        self._baseline = _baseline(traits)
        self._shift = {s: traits.reactivity * np.array(astuple(e)) for s, e in config.state.items()}
        self._fatigue_shift = np.array(astuple(config.fatigue))
        self._tau = np.array(astuple(config.tau_s))
        self._x = _target(self._baseline, self._shift["neutral"], config.artefact_per_speed, 0.0)
        self._wander = 0.0

    @property
    def drive(self) -> PhysioDrive:
        """The current drive (without the heart-rate wander)."""
        return PhysioDrive(*self._x.tolist())

    def step(self, dt_s: float, state: str, fatigue: float = 0.0, joint_speed: float = 0.0) -> PhysioDrive:
        """Moves each channel towards the target for `state` by its lag over `dt_s`."""
        if dt_s < 0:
            raise ValueError(f"time step must be ≥ 0, got {dt_s} s")
        if state not in self._shift:
            raise ValueError(f"unknown affect state {state!r}; the states are {sorted(self._shift)}")
        shift = self._shift[state] + fatigue * self._fatigue_shift
        target = _target(self._baseline, shift, self._config.artefact_per_speed, joint_speed)
        self._x += (1.0 - np.exp(-dt_s / self._tau)) * (target - self._x)
        out = self._x.tolist()
        if self._rng is not None and self._config.hr_wander_bpm > 0:
            # a slow Ornstein–Uhlenbeck wander: the heart is never quite at its set point
            rho = math.exp(-dt_s / self._config.hr_wander_tau_s)
            noise = float(self._rng.standard_normal())
            self._wander = rho * self._wander + math.sqrt(1.0 - rho * rho) * self._config.hr_wander_bpm * noise
            out[0] = min(max(out[0] + self._wander, HR_RANGE_BPM[0]), HR_RANGE_BPM[1])
        return PhysioDrive(*out)
