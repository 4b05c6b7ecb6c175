"""The episode lifecycle: trigger → target query → assist request → accepted | refused → running → end.

At most one episode is open per pair, and none opens while an operator or safety stop is active or while a
needed service (perception, arm controller) is not alive. An open episode ends on the arm controller's
completed/aborted, on the coordinator's own causes (stop, lost liveliness, no answer in time, running too
long, and the task causes the core passes to `end`), never on a declining p_adverse. Every transition is
published as an AssistEvent from source "coordinator"; the operator display is told, with a vibration cue,
when the pair is taken over and when it is handed back. A coordinator-sourced terminal AssistEvent on the
pair's episode key is also how the arm controller learns to stop an episode it is running.

Pure: messages and event time in, effects out (AssistEvent, AssistRequest, DisplayMessage to publish, and
TargetQuery for the node to send to perception, whose replies come back through `on_target_reply`).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Literal

from common import keys
from common.labels import PAIRS
from common.messages import AssistEvent, AssistRequest, DisplayMessage, OperatorStop, TargetQuery, TargetReply
from services.coordinator.config import CoordinatorConfig, TaskOffsets, floored_offset
from services.coordinator.episode import AssistEpisode
from services.coordinator.policies import AssistCue
from services.coordinator.trial import TrialContext

Effect = AssistEvent | AssistRequest | DisplayMessage | TargetQuery
EndState = Literal["refused", "completed", "aborted"]


class EpisodeLifecycle:
    """Opens, follows and ends assist episodes; one open episode per pair."""

    def __init__(self, config: CoordinatorConfig):
        self.config = config
        self.limits = config.episode
        self.needed = (self.limits.perception_service, self.limits.arm_controller_service)
        self.open: dict[str, AssistEpisode] = {}  # pair → its open episode
        self.stops: dict[str, str] = {}  # source → reason of each active stop
        self.alive: dict[str, bool] = dict.fromkeys(self.needed, False)
        self.outcomes: Counter[str] = Counter()
        self._numbers: Counter[str] = Counter()  # episodes per trial label, for the ids

    def begin(self, cue: AssistCue, trial: TrialContext, policy: str, now_ns: int) -> list[Effect]:
        """A policy fired: a new episode, refused at once or waiting for its target."""
        self._numbers[trial.label] += 1
        ep = AssistEpisode(
            episode_id=f"{trial.label}-e{self._numbers[trial.label]}",
            subgoal=cue.subgoal,
            policy=policy,
            reason=cue.reason,
            trigger_t_ns=cue.t_ns,
            p_adverse=cue.p_adverse,
        )
        out: list[Effect] = [ep.event("triggered", cue.reason, now_ns)]
        task = self.config.task_offsets(trial.task)
        refusal = self._refusal(ep, trial, task)
        if refusal is not None or task is None:
            self.outcomes["refused"] += 1
            return [*out, ep.event("refused", refusal or "no approach offset", now_ns)]
        ep.offset, ep.min_tcp_z_m = task.offset_for(ep.object_name), task.min_tcp_z_m
        self.open[ep.pair] = ep
        limit = self.limits.target_max_age_s
        return [*out, TargetQuery(t_ns=now_ns, object_name=ep.object_name, pair=ep.pair, max_age_s=limit)]

    def _refusal(self, ep: AssistEpisode, trial: TrialContext, task: TaskOffsets | None) -> str | None:
        if ep.subgoal is None:
            return "no pending sub-goal to assist with"
        if ep.pair not in PAIRS:
            return f"sub-goal '{ep.subgoal.label}' names pair {ep.pair!r}; the pairs are {', '.join(PAIRS)}"
        try:  # the object and the pair become segments of the target query's key
            keys.target_query("site", ep.object_name, ep.pair)
        except ValueError as exc:
            return f"sub-goal '{ep.subgoal.label}' cannot be located: {exc}"
        busy = self.open.get(ep.pair)
        if busy is not None:
            return f"pair '{ep.pair}' already has episode {busy.episode_id} ({busy.state}); one episode per pair"
        if self.stops:
            return f"a stop is active ({self._stops_text()})"
        for service in self.needed:
            if not self.alive[service]:
                return f"{service} is not alive"
        if task is None:
            return f"task {trial.task} has no approach offset in the coordinator configuration"
        return None

    def on_target_reply(self, query: TargetQuery, replies: list[TargetReply], now_ns: int) -> list[Effect]:
        """The perception box's answer (or none) to an episode's target query."""
        ep = self.open.get(query.pair)
        if ep is None or ep.state != "triggered" or ep.object_name != query.object_name:
            return []  # the episode ended while the query was out
        what = f"target '{query.object_name}' in the {query.pair} frame"
        reply = next((r for r in replies if r.ok), replies[0] if replies else None)
        limit = self.limits.target_max_age_s
        if reply is None:
            refusal = f"perception did not answer for {what} within {self.limits.target_query_timeout_s:g} s"
        elif not reply.ok:
            refusal = f"perception refused {what}: {reply.reason or 'no reason given'}"
        elif reply.age_s > limit:
            refusal = f"target '{query.object_name}' is {reply.age_s:.2f} s old (limit {limit:g} s)"
        elif len(reply.p_base) != 3 or not all(math.isfinite(v) for v in reply.p_base):
            refusal = f"perception gave {what} as {reply.p_base}, not three finite coordinates"
        else:
            return self._request(ep, reply, now_ns)
        return self._finish(ep, "refused", refusal, now_ns)

    def _request(self, ep: AssistEpisode, reply: TargetReply, now_ns: int) -> list[Effect]:
        ep.offset = floored_offset(ep.offset, ep.min_tcp_z_m, float(reply.p_base[2]))
        request = AssistRequest(
            t_ns=now_ns,
            episode_id=ep.episode_id,
            pair=ep.pair,  # type: ignore[arg-type]  # checked against PAIRS in _refusal
            object_name=ep.object_name,
            p_object=list(reply.p_base),
            target_t_ns=reply.target_t_ns,
            approach_offset=list(ep.offset),  # eq. tcp_target_position: p*_TCP = p_O + d_A
            level=self.limits.level,
            policy=ep.policy,
        )
        ep.state, ep.requested_t_ns = "requested", now_ns
        reason = f"approach to '{ep.object_name}' at {_xyz(reply.p_base)} + offset {_xyz(ep.offset)}"
        return [request, ep.event("requested", reason, now_ns)]

    def on_arm_event(self, ev: AssistEvent, now_ns: int) -> list[Effect]:
        """The arm controller's answer to, or report on, an episode it was asked to run."""
        ep = self.open.get(ev.pair)
        if ep is None or ep.episode_id != ev.episode_id or ev.source == "coordinator":
            return []
        ep.progress = ev.progress
        if ev.state == "accepted" and ep.state == "requested":
            return self._take_over(ep, "accepted", ev.reason or "arm controller accepted", now_ns)
        if ev.state == "running" and ep.state in ("requested", "accepted"):
            return self._take_over(ep, "running", ev.reason or "assist trajectory running", now_ns)
        if ev.state == "refused":
            state: EndState = "refused" if ep.state == "requested" else "aborted"
            return self._finish(ep, state, f"arm controller refused: {ev.reason or 'no reason given'}", now_ns)
        if ev.state == "completed":
            return self._finish(ep, "completed", ev.reason or "assist trajectory completed", now_ns)
        if ev.state == "aborted":
            return self._finish(ep, "aborted", f"execution error: {ev.reason or 'arm controller aborted'}", now_ns)
        return []

    def _take_over(self, ep: AssistEpisode, state: str, reason: str, now_ns: int) -> list[Effect]:
        out: list[Effect] = []
        if ep.accepted_t_ns == 0:
            ep.accepted_t_ns = now_ns
        ep.state = state
        out.append(ep.event(state, reason, now_ns))
        if not ep.announced:
            ep.announced = True
            text = (
                f"Assist on the {ep.pair} arm ({ep.reason}): moving the gripper above {ep.object_name}. "
                "Keep a light grip; the master arm moves with it."
            )
            out.append(self._display(ep, "assist", text, now_ns))
        return out

    def end(self, pairs: tuple[str, ...] | None, state: EndState, reason: str, now_ns: int) -> list[Effect]:
        """Ends the open episodes on `pairs` (None: all) as `state` ("completed" or "aborted")."""
        chosen = [ep for pair, ep in self.open.items() if pairs is None or pair in pairs]
        return [e for ep in chosen for e in self._finish(ep, state, reason, now_ns)]

    def on_stop(self, stop: OperatorStop, now_ns: int) -> list[Effect]:
        """An operator or safety stop ends every open episode; its release by the same source lifts it."""
        if not stop.active:
            self.stops.pop(stop.source, None)
            return []
        self.stops[stop.source] = stop.reason or "no reason given"
        return self.end(None, "aborted", f"stop from {stop.source}: {self.stops[stop.source]}", now_ns)

    def on_liveliness(self, service: str, alive: bool, now_ns: int) -> list[Effect]:
        if service not in self.alive:
            return []
        self.alive[service] = alive
        if alive:
            return []
        return self.end(None, "aborted", f"{service} lost liveliness during the episode", now_ns)

    def on_tick(self, now_ns: int) -> list[Effect]:
        """Ends episodes that waited too long for an answer or ran too long."""
        out: list[Effect] = []
        for ep in list(self.open.values()):
            if ep.state == "requested" and now_ns - ep.requested_t_ns > self.limits.answer_timeout_s * 1e9:
                reason = f"arm controller did not answer within {self.limits.answer_timeout_s:g} s"
                out += self._finish(ep, "aborted", reason, now_ns)
            elif ep.accepted_t_ns and now_ns - ep.accepted_t_ns > self.limits.max_duration_s * 1e9:
                ran_s = (now_ns - ep.accepted_t_ns) / 1e9
                reason = f"assist ran {ran_s:.1f} s, longer than the limit of {self.limits.max_duration_s:g} s"
                out += self._finish(ep, "aborted", reason, now_ns)
        return out

    def _finish(self, ep: AssistEpisode, state: EndState, reason: str, now_ns: int) -> list[Effect]:
        if self.open.get(ep.pair) is ep:
            del self.open[ep.pair]
        ep.state = state
        self.outcomes[state] += 1
        out: list[Effect] = [ep.event(state, reason, now_ns)]
        if ep.announced:
            level: Literal["info", "warning"] = "info" if state == "completed" else "warning"
            text = f"Assist on the {ep.pair} arm ended: {reason}. You have control."
            out.append(self._display(ep, level, text, now_ns))
        return out

    @staticmethod
    def _display(
        ep: AssistEpisode, level: Literal["assist", "info", "warning"], text: str, now_ns: int
    ) -> DisplayMessage:
        # cue="vibrate": the paper's participants missed pop-ups; the master arm renders a vibration
        return DisplayMessage(
            t_ns=now_ns, level=level, text=text, pair=ep.pair, episode_id=ep.episode_id, cue="vibrate"
        )

    def _stops_text(self) -> str:
        return "; ".join(f"{source}: {reason}" for source, reason in self.stops.items())

    def stop_active(self) -> bool:
        return bool(self.stops)


def _xyz(v: Sequence[float]) -> str:
    return "[" + ", ".join(f"{c:.3f}" for c in v) + "]"
