"""The operator's latent affect: a semi-Markov process over the seven states, driven by the task and by events.

The process stays in a state for a gamma-distributed dwell (mean per state). When the dwell ends, or when an
event makes the operator re-appraise (an error, the start of a precision step, a success, help arriving), the
next state is drawn from softmax(base + features · W): the features are the trial phase (neutral at the start,
focused in the middle, release at the end), difficulty over skill, a pending precision step, decaying error
arousal, fatigue, active assistance, relief (help during an adverse spell), success, annoyance (unannounced
help during focus) and engagement (after any help the operator watches the partner rather than idling). The
draw may renew the current state. Stressor weights towards adverse states scale with the operator's
reactivity. Help during an adverse spell also cuts the spell's remaining dwell.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from common.labels import ADVERSE_STATES, AFFECT_STATES, PRODUCTIVE_STATES
from sim.operator.config import AFFECT_FEATURES, STRESSOR_FEATURES, AffectConfig
from sim.operator.traits import OperatorTraits

_ADVERSE = np.array([s in ADVERSE_STATES for s in AFFECT_STATES])
_DECAYING = ("error", "relief", "success", "annoyance", "engagement")


@dataclass(frozen=True, slots=True)
class AffectContext:
    """What the operator perceives of the trial at one step.

    `progress` is the trial's phase in [0, 1] (task completion; a runner whose trials can time out may pass
    max(completion, elapsed / limit) so that the release comes at either end); `precision` is true while the
    pending sub-goal is a precision step (grasp or insert alignment); `fatigue` is the accumulated level in
    [0, 1]; `assist_active` while the robot assists either pair. Errors, successes and the start and end of
    assistance (announced or not) arrive through the process's hooks, which keep their own decaying traces.
    """

    task: int
    progress: float
    precision: bool = False
    fatigue: float = 0.0
    assist_active: bool = False


class StateTimeline:
    """The latent states of one trial as change points: state k holds from times[k] until times[k+1]."""

    def __init__(self, t0_s: float, state: str) -> None:
        self.times: list[float] = [t0_s]
        self.states: list[str] = [state]

    def append(self, t_s: float, state: str) -> None:
        if t_s < self.times[-1]:
            raise ValueError(f"state change at {t_s} s precedes the last one at {self.times[-1]} s")
        if state != self.states[-1]:
            self.times.append(t_s)
            self.states.append(state)

    def at(self, t_s: float) -> str:
        """The state at `t_s` (the first state before the timeline starts)."""
        return self.states[max(bisect.bisect_right(self.times, t_s) - 1, 0)]

    def shifts(self) -> Iterator[tuple[float, str]]:
        """(time, new state) of every change after the first state."""
        yield from zip(self.times[1:], self.states[1:], strict=True)

    def spans(self, end_s: float) -> Iterator[tuple[float, float, str]]:
        """(start, end, state) of each spell up to `end_s`."""
        ends = [*self.times[1:], end_s]
        for t0, t1, s in zip(self.times, ends, self.states, strict=True):
            if t0 < end_s:
                yield t0, min(t1, end_s), s


class AffectProcess:
    """One operator's affect over one trial; `step` at the simulation rate, the `on_*` hooks at task events.

    A hook acts at the time of the latest `step`, so call it right after stepping to the event's time. The
    process keeps the trial's `timeline` and the event times the annotation flags need (`errors_s`,
    `assist_starts_s`, `assist_ends_s`), all in the time base of `t0_s` (seconds from trial start).
    """

    def __init__(self, traits: OperatorTraits, rng: np.random.Generator, config: AffectConfig, t0_s: float = 0.0):
        self._traits = traits
        self._rng = rng
        self._config = config
        self._base = np.array([config.base[s] for s in AFFECT_STATES])
        self._weights = self._effective_weights(config, traits.reactivity)
        self._dwell_mean = np.array([config.dwell_s[s] for s in AFFECT_STATES])
        self._arousal = dict.fromkeys(_DECAYING, 0.0)
        self._tau = {
            "error": config.error_tau_s,
            "relief": config.relief_tau_s,
            "success": config.success_tau_s,
            "annoyance": config.annoyance_tau_s,
            "engagement": config.engagement_tau_s,
        }
        self._t = t0_s
        self._ctx = AffectContext(task=1, progress=0.0)
        self._was_precision = False
        self.state = config.initial_state
        self.entered_s = t0_s
        self._dwell_until = t0_s + self._draw_dwell(self.state)
        self.timeline = StateTimeline(t0_s, self.state)
        self.errors_s: list[float] = []
        self.assist_starts_s: list[float] = []
        self.assist_ends_s: list[float] = []

    @staticmethod
    def _effective_weights(config: AffectConfig, reactivity: float) -> np.ndarray:
        w = np.zeros((len(AFFECT_FEATURES), len(AFFECT_STATES)))
        for i, feature in enumerate(AFFECT_FEATURES):
            for j, state in enumerate(AFFECT_STATES):
                w[i, j] = config.weights.get(feature, {}).get(state, 0.0)
            if feature in STRESSOR_FEATURES:
                w[i, _ADVERSE] *= reactivity
        return w

    @property
    def adverse(self) -> bool:
        return self.state in ADVERSE_STATES

    def features(self, ctx: AffectContext) -> np.ndarray:
        """The feature vector (order AFFECT_FEATURES) for a context and the current arousal levels."""
        c = self._config
        p = min(max(ctx.progress, 0.0), 1.0)
        start = max(0.0, 1.0 - p / c.start_until) if c.start_until > 0 else 0.0
        release = max(0.0, (p - c.release_from) / (1.0 - c.release_from)) if c.release_from < 1 else 0.0
        hardness = c.task_difficulty[ctx.task - 1] / self._traits.skill
        values = {
            "start": start,
            "middle": 1.0 - start - release,
            "release": release,
            "difficulty": hardness * (1.0 - start),
            "precision": hardness * (1.0 - start) if ctx.precision else 0.0,
            "fatigue": ctx.fatigue,
            "assist": 1.0 if ctx.assist_active else 0.0,
            **self._arousal,
        }
        return np.array([values[f] for f in AFFECT_FEATURES])

    def probabilities(self, ctx: AffectContext) -> np.ndarray:
        """The next-state distribution (order AFFECT_STATES) a re-draw would use now."""
        logits = self._base + self.features(ctx) @ self._weights
        e = np.exp(logits - logits.max())
        return e / e.sum()

    def step(self, t_s: float, dt_s: float, ctx: AffectContext) -> str:
        """Advances to `t_s` (`dt_s` since the last step) and returns the current state."""
        if not 1 <= ctx.task <= len(self._config.task_difficulty):
            raise ValueError(f"task must be 1–{len(self._config.task_difficulty)}, got {ctx.task}")
        for name, value in self._arousal.items():
            self._arousal[name] = value * math.exp(-dt_s / self._tau[name])
        self._t, self._ctx = t_s, ctx
        if ctx.precision and not self._was_precision:
            self._maybe_reappraise(self._config.reappraise.precision)
        self._was_precision = ctx.precision
        if t_s >= self._dwell_until:
            self._redraw()
        return self.state

    def on_error(self, kind: str = "") -> None:
        """A task error (`kind` e.g. "misgrasp", "drop", "misplacement"; every kind upsets alike) just happened."""
        self.errors_s.append(self._t)
        self._arousal["error"] += 1.0
        p = 1.0 - (1.0 - self._config.reappraise.error) ** self._traits.reactivity
        self._maybe_reappraise(p)

    def on_subgoal_done(self) -> None:
        """A sub-goal was just achieved."""
        self._arousal["success"] += 1.0
        self._maybe_reappraise(self._config.reappraise.success)

    def on_assist_start(self, announced: bool) -> None:
        """Assistance takes over a pair; `announced` when the operator noticed the cue in advance."""
        c = self._config
        self.assist_starts_s.append(self._t)
        if self.adverse:
            # help during an adverse spell: relief, engagement, and the spell ends sooner
            self._arousal["relief"] = self._arousal["engagement"] = 1.0
            self._dwell_until = self._t + (self._dwell_until - self._t) * c.assist_recovery
        elif (
            self.state in PRODUCTIVE_STATES
            and not announced
            and self._rng.random() < min(1.0, c.annoy_prob * self._traits.reactivity)
        ):
            self._arousal["annoyance"] += 1.0
            self._redraw()
        else:
            self._maybe_reappraise(c.reappraise.assist_start)
        if not self.adverse:
            self._arousal["engagement"] = max(self._arousal["engagement"], c.unsought_engagement)

    def on_assist_end(self) -> None:
        """Control returned to the operator."""
        self.assist_ends_s.append(self._t)
        self._maybe_reappraise(self._config.reappraise.assist_end)

    def _maybe_reappraise(self, probability: float) -> None:
        if self._rng.random() < probability:
            self._redraw()

    def _redraw(self) -> None:
        p = self.probabilities(self._ctx)
        k = min(int(np.searchsorted(np.cumsum(p), self._rng.random() * p.sum(), side="right")), len(p) - 1)
        state = AFFECT_STATES[k]
        if state != self.state:
            self.state, self.entered_s = state, self._t
            self.timeline.append(self._t, state)
        self._dwell_until = self._t + self._draw_dwell(state)

    def _draw_dwell(self, state: str) -> float:
        shape = self._config.dwell_shape
        return float(self._rng.gamma(shape, self._dwell_mean[AFFECT_STATES.index(state)] / shape))
