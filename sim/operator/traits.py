"""Individual differences of a simulated operator, drawn once per participant from the population."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from sim.operator.config import PopulationConfig, Spread


@dataclass(frozen=True, slots=True)
class OperatorTraits:
    """One participant's fixed traits.

    `reactivity` scales how strongly stressors pull towards adverse states and how far physiology moves with
    the state; `expressiveness` scales how much of the state reaches the face (0 = a poker face); `skill`
    speeds reaches and lowers errors; the two mismatch flags decouple face from state as the paper observes.
    """

    participant: str
    base_hr_bpm: float
    hrv_scale: float
    breath_bpm: float
    perfusion: float
    reactivity: float
    expressiveness: float
    skill: float
    fatigability: float
    annotation_noise: float  # probability that a self-report differs from the latent state
    smile_when_confused: bool = False
    frown_when_focused: bool = False


def _draw(rng: np.random.Generator, spread: Spread) -> float:
    return float(np.clip(rng.normal(spread.mean, spread.sd), spread.lo, spread.hi))


def sample_traits(rng: np.random.Generator, participant_id: str, population: PopulationConfig) -> OperatorTraits:
    """Traits of one participant; the same generator state gives the same operator."""
    return OperatorTraits(
        participant=participant_id,
        base_hr_bpm=_draw(rng, population.base_hr_bpm),
        hrv_scale=_draw(rng, population.hrv_scale),
        breath_bpm=_draw(rng, population.breath_bpm),
        perfusion=_draw(rng, population.perfusion),
        reactivity=_draw(rng, population.reactivity),
        expressiveness=_draw(rng, population.expressiveness),
        skill=_draw(rng, population.skill),
        fatigability=_draw(rng, population.fatigability),
        annotation_noise=_draw(rng, population.annotation_noise),
        smile_when_confused=bool(rng.random() < population.smile_when_confused),
        frown_when_focused=bool(rng.random() < population.frown_when_focused),
    )


def check_trait_overrides(overrides: object, where: str = "traits") -> dict[str, float]:
    """`overrides` as {trait name: number}, or a ValueError that says what is wrong (`where` names the source)."""
    if not isinstance(overrides, dict):
        raise ValueError(f"{where} must be an object of trait name → number, got {type(overrides).__name__}")
    known = {f.name for f in fields(OperatorTraits)} - {"participant"}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"{where}: unknown operator traits {unknown}; the traits are {sorted(known)}")
    bad = sorted(k for k, v in overrides.items() if not isinstance(v, int | float) or not math.isfinite(v))
    if bad:
        raise ValueError(f"{where}: traits {bad} must be finite numbers (the flags: 0/1 or true/false)")
    return {k: float(v) for k, v in overrides.items()}


def with_traits(traits: OperatorTraits, overrides: dict[str, float]) -> OperatorTraits:
    """`traits` with some fixed by name (a study of strong individual differences, a test's operator)."""
    check_trait_overrides(overrides)
    flags = {"smile_when_confused", "frown_when_focused"}
    return replace(traits, **{k: bool(v) if k in flags else float(v) for k, v in overrides.items()})
