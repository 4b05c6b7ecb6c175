"""Accumulated fatigue: grows with effort on task, recovers exponentially at rest, stays in [0, 1)."""

from __future__ import annotations

import math

from sim.operator.config import FatigueConfig


class Fatigue:
    """One operator's fatigue over a session (carry the same instance across trials)."""

    def __init__(self, fatigability: float, config: FatigueConfig, level: float = 0.0) -> None:
        if not 0.0 <= level < 1.0:
            raise ValueError(f"fatigue level must be in [0, 1), got {level}")
        self._fatigability = fatigability
        self._config = config
        self.level = level

    def work(self, dt_s: float, difficulty: float, extra_effort: float = 0.0) -> float:
        """Advances `dt_s` on task; `extra_effort` adds e.g. for holding an object still (T3)."""
        effort = 1.0 + self._config.difficulty_effort * difficulty + extra_effort
        # saturating growth: the tired get tired more slowly, and the level never reaches 1
        rate = self._config.rate_per_s * self._fatigability * effort
        self.level = 1.0 - (1.0 - self.level) * math.exp(-rate * dt_s)
        return self.level

    def rest(self, dt_s: float) -> float:
        """Advances `dt_s` off task (between trials)."""
        self.level *= math.exp(-dt_s / self._config.recovery_tau_s)
        return self.level
