"""Affect-informed assistance trigger (paper eq. affect-adverse, eq. affect-trigger).

An episode starts at prediction time t when every prediction of the current run over the last H seconds has
p_adverse > θ and at least C seconds have passed since the previous trigger. A run is a sequence of
predictions with strictly increasing timestamps and gaps of at most g; a prediction at or below θ, a
non-monotonic timestamp or a gap above g clears the hold.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from common.labels import ADVERSE_STATES, AFFECT_CATEGORIES, AFFECT_STATES
from common.time import NS_PER_S

__all__ = ["ADVERSE_STATES", "AFFECT_CATEGORIES", "AFFECT_STATES", "AdverseTrigger", "p_adverse"]
_ADVERSE_INDICES = tuple(AFFECT_STATES.index(s) for s in ADVERSE_STATES)


def p_adverse(p_states: Sequence[float]) -> float:
    """Adverse probability from the seven-state distribution in `AFFECT_STATES` order."""
    if len(p_states) != len(AFFECT_STATES):
        raise ValueError(
            f"p_states has {len(p_states)} values, need {len(AFFECT_STATES)} in order {', '.join(AFFECT_STATES)}"
        )
    for name, p in zip(AFFECT_STATES, p_states, strict=True):
        if not (math.isfinite(p) and 0.0 <= p <= 1.0):
            raise ValueError(f"p_states[{name!r}] is {p}, need a probability in [0, 1]")
    # eq. affect-adverse; a sum of float32 parts of a distribution can pass 1 by rounding (1.0000000596 when
    # nearly all the mass is adverse): it is a probability, so at most 1
    return min(1.0, float(sum(float(p_states[i]) for i in _ADVERSE_INDICES)))


def _check_finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


class AdverseTrigger:
    """Stateful eq. affect-trigger over a stream of (t, p_adverse) predictions in event time.

    Times are kept in integer nanoseconds (`update_ns`; `update` takes seconds and rounds them to the ns), and
    H, g and C are rounded to the ns once: a hold of exactly H, a gap of exactly g or a cooldown of exactly C
    then compares exactly, where float seconds fall an ulp short (2.3 − 1.3 < 1.0)."""

    def __init__(self, theta: float, hold_s: float = 1.0, max_gap_s: float = 0.5, cooldown_s: float = 10.0):
        self._theta = _check_finite("theta", theta)
        if not 0.0 <= self._theta <= 1.0:
            raise ValueError(f"theta must be in [0, 1], got {self._theta}")
        self._hold_s = self._check_duration("hold_s", hold_s)
        self._max_gap_s = self._check_duration("max_gap_s", max_gap_s)
        self._cooldown_s = self._check_duration("cooldown_s", cooldown_s)
        self._hold_ns, self._max_gap_ns, self._cooldown_ns = (
            _to_ns(v) for v in (self._hold_s, self._max_gap_s, self._cooldown_s)
        )
        self.reset()

    @staticmethod
    def _check_duration(name: str, value: float) -> float:
        value = _check_finite(name, value)
        if value < 0.0:
            raise ValueError(f"{name} must be >= 0 s, got {value}")
        return value

    def reset(self) -> None:
        """Forgets the hold, the previous prediction and the previous trigger (e.g. at a trial boundary)."""
        self._t_prev: int | None = None
        self._t0: int | None = None
        self._t_last: int | None = None

    def update(self, t_s: float, p_adverse: float) -> bool:
        """Feeds one prediction at `t_s` seconds; True exactly when an assistance episode starts at it."""
        return self.update_ns(_to_ns(_check_finite("t_s", t_s)), p_adverse)

    def update_ns(self, t_ns: int, p_adverse: float) -> bool:
        """Feeds one prediction at `t_ns` (integer ns); True exactly when an assistance episode starts at it."""
        t = int(t_ns)
        p = _check_finite("p_adverse", p_adverse)
        if self._starts_new_run(t):
            self._t0 = None
        self._t_prev = t
        if p <= self._theta:
            self._t0 = None
            return False
        if self._t0 is None:
            self._t0 = t
        # eq. affect-trigger: above θ throughout [t − H, t] and t − t_last ≥ C
        held = t - self._t0 >= self._hold_ns
        cooled = self._t_last is None or t - self._t_last >= self._cooldown_ns
        if held and cooled:
            self._t_last = t
            return True
        return False

    def _starts_new_run(self, t: int) -> bool:
        if self._t_prev is None:
            return True
        return t <= self._t_prev or t - self._t_prev > self._max_gap_ns

    @property
    def theta(self) -> float:
        return self._theta

    @property
    def hold_s(self) -> float:
        return self._hold_s

    @property
    def max_gap_s(self) -> float:
        return self._max_gap_s

    @property
    def cooldown_s(self) -> float:
        return self._cooldown_s

    @property
    def holding(self) -> bool:
        """Whether above-threshold evidence is currently accumulating."""
        return self._t0 is not None

    @property
    def hold_start_s(self) -> float | None:
        """t0: time of the first above-threshold prediction of the current hold, None when not holding."""
        return _to_s(self._t0)

    @property
    def held_s(self) -> float:
        """Seconds of continuous above-threshold evidence up to the latest prediction (0 when not holding)."""
        if self._t0 is None or self._t_prev is None:
            return 0.0
        return (self._t_prev - self._t0) / NS_PER_S

    @property
    def last_trigger_s(self) -> float | None:
        """t_last: time of the previous trigger, None before the first one."""
        return _to_s(self._t_last)

    @property
    def last_prediction_s(self) -> float | None:
        return _to_s(self._t_prev)


def _to_ns(t_s: float) -> int:
    return round(t_s * NS_PER_S)


def _to_s(t_ns: int | None) -> float | None:
    return None if t_ns is None else t_ns / NS_PER_S
