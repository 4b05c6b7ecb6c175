"""Group C: affect-aware assistance, the AdverseTrigger (eq. affect-trigger) on the live AffectEstimate stream.

An estimate with `available=False` (every modality missing) is not evidence: it is not fed to the trigger, so
the time it covers is a gap between predictions, and a gap above g clears the hold. So is an estimate whose
p_adverse is not a probability; one within the bus's rounding tolerance of [0, 1] (a float32 distribution's
adverse mass summed to 1.00000006) is clamped to it, for those are the most adverse estimates there are.

The trigger runs on the estimates' integer-nanosecond event time, so H, g and C compare exactly.
"""

from __future__ import annotations

import math

from common.messages import AffectEstimate
from common.validation import SIMPLEX_TOLERANCE
from services.coordinator.config import AffectPolicyConfig
from services.coordinator.policies.base import AssistCue, AssistPolicy
from services.coordinator.trial import TaskProgress
from services.coordinator.trigger import AdverseTrigger


class AffectPolicy(AssistPolicy):
    name = "affect"

    def __init__(self, progress: TaskProgress, config: AffectPolicyConfig):
        super().__init__(progress)
        self.trigger = AdverseTrigger(config.theta, config.hold_s, config.max_gap_s, config.cooldown_s)
        self.ignored = 0

    def on_affect(self, est: AffectEstimate) -> AssistCue | None:
        p = est.p_adverse
        if not est.available or not (math.isfinite(p) and -SIMPLEX_TOLERANCE <= p <= 1.0 + SIMPLEX_TOLERANCE):
            self.ignored += 1
            return None
        p = min(1.0, max(0.0, p))
        if not self.trigger.update_ns(est.t_ns, p):
            return None
        t = self.trigger
        reason = f"sustained adverse state: p_adverse {p:.2f}, above θ = {t.theta:g} for {t.held_s:.1f} s"
        return AssistCue(est.t_ns, reason, self.progress.pending, p_adverse=p)
