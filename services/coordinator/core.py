"""The coordinator's functional core: trial context, the group's policy, and the episode lifecycle.

Inputs are messages with the event time of their handling (`now_ns`); outputs are effects (lifecycle.py).
Task events close episodes for the paper's reasons: the sub-goal achieved or the task completed (completed),
an execution error, trial end, trial stop or task exit (aborted). A declining p_adverse ends nothing.
An error that ends an episode is that episode's outcome, not evidence for the next one.
"""

from __future__ import annotations

import logging

from common.labels import PAIRS
from common.messages import (
    AffectEstimate,
    ArmState,
    AssistEvent,
    ObjectTarget,
    OperatorStop,
    TargetQuery,
    TargetReply,
    TaskEvent,
)
from services.coordinator.config import CoordinatorConfig, PolicyName
from services.coordinator.episode import STATE_CODES
from services.coordinator.lifecycle import Effect, EpisodeLifecycle
from services.coordinator.policies import AssistCue, AssistPolicy, TcpSource, make_policy
from services.coordinator.trial import TRIAL_CLOSING, TaskProgress, TrialContext

log = logging.getLogger("asa.coordinator")


class CoordinatorCore:
    """Everything the coordinator decides, with no bus, clock or thread."""

    def __init__(self, config: CoordinatorConfig, tcp: TcpSource | None = None):
        self.config = config
        self.tcp = tcp
        self.lifecycle = EpisodeLifecycle(config)
        self.trial: TrialContext | None = None
        self.progress = TaskProgress()
        self.policy: AssistPolicy | None = None
        self.ignored_events = 0  # task events of another trial, or outside any trial

    @property
    def policy_name(self) -> str:
        return self.policy.name if self.policy is not None else ""

    def on_task(self, ev: TaskEvent, now_ns: int) -> list[Effect]:
        out: list[Effect] = []
        if ev.kind == "start":
            out += self._start_trial(ev, now_ns)
            return out
        if self.trial is None or not self.trial.matches(ev):
            self.ignored_events += 1
            return out
        if ev.kind in TRIAL_CLOSING:
            return self._close_trial(ev, now_ns)
        if ev.kind == "error":
            reason = f"execution error: {ev.detail or 'task error'}"
            ended = self.lifecycle.end(_pairs_of(ev), "aborted", reason, now_ns)
            if ended:
                return ended
        done = self.progress.update(ev)
        if done is not None:
            ep = self.lifecycle.open.get(done.pair)
            if ep is not None and ep.subgoal == done:
                out += self.lifecycle.end((done.pair,), "completed", f"sub-goal '{done.label}' achieved", now_ns)
        if self.policy is not None:
            out += self._begin(self.policy.on_task(ev), now_ns)
        return out

    def _start_trial(self, ev: TaskEvent, now_ns: int) -> list[Effect]:
        trial = TrialContext.of(ev)
        out: list[Effect] = []
        if self.trial is not None:
            out += self.lifecycle.end(None, "aborted", f"trial {self.trial.label} ended: {trial.label} started", now_ns)
        name: PolicyName | None = self.config.policy_for(ev.participant, ev.group)
        if name is None:
            log.warning(
                "group %r (participant %r) has no policy in the coordinator configuration; "
                "running the trial as 'manual' (never assists)",
                ev.group,
                ev.participant,
            )
            name = "manual"
        self.trial, self.progress = trial, TaskProgress()
        self.policy = make_policy(name, self.config, self.progress, self.tcp)
        log.info("trial %s started: group %s, policy %s", trial.label, ev.group, name)
        return out

    def _close_trial(self, ev: TaskEvent, now_ns: int) -> list[Effect]:
        detail = f" ({ev.detail})" if ev.detail else ""
        if ev.kind == "end" and ev.success is not False:
            out = self.lifecycle.end(None, "completed", f"task completed{detail}", now_ns)
        elif ev.kind == "end":
            out = self.lifecycle.end(None, "aborted", f"trial ended without completing the task{detail}", now_ns)
        elif ev.kind == "stop":
            out = self.lifecycle.end(None, "aborted", f"trial stopped{detail}", now_ns)
        else:
            out = self.lifecycle.end(None, "aborted", f"operator exited the task{detail}", now_ns)
        self.trial, self.policy = None, None
        return out

    def on_affect(self, est: AffectEstimate, now_ns: int) -> list[Effect]:
        if self.policy is None:
            return []
        return self._begin(self.policy.on_affect(est), now_ns)

    def on_arm_state(self, state: ArmState, now_ns: int) -> list[Effect]:
        # an arm under assistance moves by itself: not evidence of the operator lingering
        if self.policy is None or state.pair in self.lifecycle.open:
            return []
        return self._begin(self.policy.on_arm(state), now_ns)

    def on_target(self, target: ObjectTarget, now_ns: int) -> list[Effect]:
        if self.policy is not None:
            self.policy.on_target(target)
        return []

    def on_assist_event(self, ev: AssistEvent, now_ns: int) -> list[Effect]:
        return self.lifecycle.on_arm_event(ev, now_ns)

    def on_target_reply(self, query: TargetQuery, replies: list[TargetReply], now_ns: int) -> list[Effect]:
        return self.lifecycle.on_target_reply(query, replies, now_ns)

    def on_stop(self, stop: OperatorStop, now_ns: int) -> list[Effect]:
        if stop.active:
            log.warning("stop from %s: %s; no assistance until it is released", stop.source, stop.reason)
        else:
            log.info("stop from %s released", stop.source)
        return self.lifecycle.on_stop(stop, now_ns)

    def on_liveliness(self, service: str, alive: bool, now_ns: int) -> list[Effect]:
        return self.lifecycle.on_liveliness(service, alive, now_ns)

    def on_tick(self, now_ns: int) -> list[Effect]:
        return self.lifecycle.on_tick(now_ns)

    def _begin(self, cue: AssistCue | None, now_ns: int) -> list[Effect]:
        if cue is None or self.trial is None:
            return []
        return self.lifecycle.begin(cue, self.trial, self.policy_name, now_ns)

    def health(self) -> dict[str, float]:
        """Episode counts by outcome and the current state, for the Health message."""
        lc = self.lifecycle
        figures = {f"episodes_{state}": float(lc.outcomes[state]) for state in ("completed", "aborted", "refused")}
        figures["episodes_open"] = float(len(lc.open))
        for pair in PAIRS:  # STATE_CODES: 0 idle, 1 triggered, 2 requested, 3 accepted, 4 running
            ep = lc.open.get(pair)
            figures[f"{pair}_state"] = float(STATE_CODES[ep.state if ep is not None else "idle"])
        figures["trial_active"] = float(self.trial is not None)
        figures["stop_active"] = float(lc.stop_active())
        for service, alive in lc.alive.items():
            figures[f"{service}_alive"] = float(alive)
        figures["ignored_task_events"] = float(self.ignored_events)
        return figures

    def status(self) -> str:
        """'ok', or what keeps an assisting trial from being assisted."""
        if self.policy is None or self.policy.name == "manual":
            return "ok"
        missing = [s for s, alive in self.lifecycle.alive.items() if not alive]
        if missing:
            return f"degraded: {', '.join(missing)} not alive"
        return "ok"


def _pairs_of(ev: TaskEvent) -> tuple[str, ...] | None:
    """The pair a task event is about, or None (every pair) when it names none."""
    return (ev.pair,) if ev.pair in PAIRS else None
