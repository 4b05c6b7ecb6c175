"""How often the operator errs: per-attempt probabilities of a misgrasp, a drop and a misplacement.

p(kind) = base(kind) · (1 + g_d·difficulty) · (adverse factor when adverse) · (1 + g_f·fatigue) · skill^(−k),
capped at `max_prob`. The hands planner and the world-free calibration harness draw errors from here alike.
"""

from __future__ import annotations

import numpy as np

from sim.operator.config import ErrorConfig

ERROR_KINDS: tuple[str, ...] = ("misgrasp", "drop", "misplacement")


def error_probability(
    kind: str, difficulty: float, adverse: bool, skill: float, config: ErrorConfig, fatigue: float = 0.0
) -> float:
    """Probability that one attempt at the stage where `kind` can happen ends in that error."""
    if kind not in config.base:
        raise ValueError(f"unknown task error {kind!r}; the errors are {sorted(config.base)}")
    if skill <= 0:
        raise ValueError(f"skill must be positive, got {skill}")
    p = config.base[kind] * (1.0 + config.difficulty_gain * difficulty)
    p *= config.adverse_factor if adverse else 1.0
    p *= (1.0 + config.fatigue_gain * fatigue) * skill ** (-config.skill_exponent)
    return min(p, config.max_prob)


def draw_error(
    kind: str,
    rng: np.random.Generator,
    difficulty: float,
    adverse: bool,
    skill: float,
    config: ErrorConfig,
    fatigue: float = 0.0,
) -> bool:
    """Whether this attempt ends in the error `kind`."""
    return bool(rng.random() < error_probability(kind, difficulty, adverse, skill, config, fatigue))
