"""Group C: affect-aware assistance, the AdverseTrigger (eq. affect-trigger) on the live AffectEstimate stream.

An estimate with `available=False` (every modality missing) is not evidence: it is not fed to the trigger, so
the time it covers is a gap between predictions, and a gap above g clears the hold. An estimate whose
p_adverse is not a probability is treated the same way.

Event time reaches the trigger in seconds since the trial's first estimate, floored to a 2^-20 s grid (about
1 µs): differences that are whole seconds or binary fractions of one, such as H = 1 s between estimates stamped
exactly 1 s apart, then compare exactly instead of falling a float rounding short (4.1 − 3.1 < 1.0).
"""

from __future__ import annotations

import math

from common.messages import AffectEstimate
from common.time import NS_PER_S
from services.coordinator.config import AffectPolicyConfig
from services.coordinator.policies.base import AssistCue, AssistPolicy
from services.coordinator.trial import TaskProgress
from services.coordinator.trigger import AdverseTrigger

_GRID = 2**20  # ticks per second of the trigger's time base


class AffectPolicy(AssistPolicy):
    name = "affect"

    def __init__(self, progress: TaskProgress, config: AffectPolicyConfig):
        super().__init__(progress)
        self.trigger = AdverseTrigger(config.theta, config.hold_s, config.max_gap_s, config.cooldown_s)
        self._origin_ns: int | None = None
        self.ignored = 0

    def seconds(self, t_ns: int) -> float:
        """Event time as the trigger sees it."""
        if self._origin_ns is None:
            self._origin_ns = t_ns
        return (t_ns - self._origin_ns) * _GRID // NS_PER_S / _GRID

    def on_affect(self, est: AffectEstimate) -> AssistCue | None:
        p = est.p_adverse
        if not est.available or not (math.isfinite(p) and 0.0 <= p <= 1.0):
            self.ignored += 1
            return None
        if not self.trigger.update(self.seconds(est.t_ns), p):
            return None
        t = self.trigger
        reason = f"sustained adverse state: p_adverse {p:.2f}, above θ = {t.theta:g} for {t.held_s:.1f} s"
        return AssistCue(est.t_ns, reason, self.progress.pending, p_adverse=p)
