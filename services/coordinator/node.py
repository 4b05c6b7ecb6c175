"""The coordinator service: binds CoordinatorCore to the bus (DESIGN.md §2 coordinator host).

Reads affect estimates, task events, arm states, object targets, the arm controller's assist events, operator
stops and the liveliness of perception and the arm controller; publishes assist requests, assist events and
operator-display messages. The target query runs on the service thread: in batch the in-process bus answers
at once, live it blocks for at most `episode.target_query_timeout_s`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from common import keys
from common.bus import Closeable, Mode
from common.labels import PAIRS
from common.messages import (
    AffectEstimate,
    ArmState,
    AssistEvent,
    AssistRequest,
    DisplayMessage,
    Message,
    ObjectTarget,
    OperatorStop,
    TargetQuery,
    TargetReply,
    TaskEvent,
)
from common.runtime import Service, ServiceContext
from services.coordinator.config import CoordinatorConfig
from services.coordinator.core import CoordinatorCore
from services.coordinator.episode import NO_PAIR
from services.coordinator.lifecycle import Effect
from services.coordinator.policies import TcpSource

WILD = keys.WILD


class Coordinator(Service):
    """Decides when to assist, asks perception for the target and the arm controller for the approach."""

    name = "coordinator"
    Config = CoordinatorConfig

    def __init__(self, config: CoordinatorConfig, tcp: TcpSource | None = None):
        super().__init__(config)
        self.config: CoordinatorConfig = config
        self.core = CoordinatorCore(config, tcp)

    def start(self, ctx: ServiceContext) -> None:
        self.ctx = ctx
        site, core = ctx.site, self.core
        self._display_key = keys.operator_display(site)

        def bind(handler: Callable[[Any, int], list[Effect]]) -> Callable[[str, Any], None]:
            return lambda _key, msg: self._apply(handler(msg, ctx.now_ns()))

        def events(key: str, schema: type[Message], handler: Callable[[Any, int], list[Effect]]) -> None:
            # every estimate counts for the trigger (a dropped one is a gap), every event and stop too: FIFO
            ctx.subscribe(key, schema, bind(handler), mode=Mode.FIFO, capacity=64)

        events(keys.affect(site, self.config.operator), AffectEstimate, core.on_affect)
        events(keys.task_events(site), TaskEvent, self._on_task)
        events(keys.operator_stop(site), OperatorStop, core.on_stop)
        events(keys.assist_episode(site, WILD), AssistEvent, core.on_assist_event)
        # streams (only the newest samples matter), subscribed while the trial's policy reads them
        # (`_follow_policy`): receiving the arms' 4 × 100 Hz would cost the process more than all else it does
        self._open_streams: dict[str, Closeable] = {}
        self._on_arm, self._on_target = bind(core.on_arm_state), bind(core.on_target)
        for service in core.lifecycle.needed:
            ctx.watch_liveliness(
                keys.liveliness(site, service),
                lambda _key, alive, s=service: self._apply(core.on_liveliness(s, alive, ctx.now_ns())),
            )
        # the affect policy's evidence: the estimator's outage is reported (it opens no episode by itself)
        self.estimator_alive = False
        ctx.watch_liveliness(
            keys.liveliness(site, "estimator"), lambda _k, alive: setattr(self, "estimator_alive", alive)
        )
        ctx.every(self.config.episode.tick_s, lambda now_ns: self._apply(core.on_tick(now_ns)))

    def _on_task(self, ev: TaskEvent, now_ns: int) -> list[Effect]:
        effects = self.core.on_task(ev, now_ns)
        self._follow_policy()
        return effects

    def _follow_policy(self) -> None:
        """Subscribes to the streams the running trial's policy reads, and closes those it no longer does."""
        wanted = self._wanted_streams()
        for key in [k for k in self._open_streams if k not in wanted]:
            self._open_streams.pop(key).close()
        for key, subscribe in wanted.items():
            if key not in self._open_streams:
                self._open_streams[key] = subscribe()

    def _wanted_streams(self) -> dict[str, Callable[[], Closeable]]:
        """Key expression → how to subscribe to it. "arms": the slave of the pending sub-goal's pair (a policy
        assists that pair only), thinned to a few states a second (its TCP over a dwell of seconds)."""
        policy, ctx, site = self.core.policy, self.ctx, self.ctx.site
        wanted: dict[str, Callable[[], Closeable]] = {}
        if policy is None:
            return wanted
        pending = self.core.progress.pending
        if "arms" in policy.streams and pending is not None and pending.pair in PAIRS:
            arms = keys.arm_state(site, pending.pair, "slave")
            rate = self.config.geometry.arm_rate_hz
            wanted[arms] = lambda: ctx.subscribe(arms, ArmState, self._on_arm, max_rate_hz=rate)
        if "targets" in policy.streams:
            targets = keys.object_target(site, WILD, WILD)
            wanted[targets] = lambda: ctx.subscribe(targets, ObjectTarget, self._on_target, capacity=32)
        return wanted

    @property
    def streams(self) -> frozenset[str]:
        """The key expressions of the policy streams subscribed now."""
        return frozenset(self._open_streams)

    def _apply(self, effects: list[Effect]) -> None:
        for effect in effects:
            if isinstance(effect, TargetQuery):
                self._apply(self._query(effect))
            elif isinstance(effect, AssistRequest):
                self.ctx.publish(keys.assist_request(self.ctx.site, effect.pair), effect)
            elif isinstance(effect, AssistEvent):
                self.ctx.log.info("episode %s %s: %s", effect.episode_id, effect.state, effect.reason)
                pair = effect.pair if effect.pair in PAIRS else NO_PAIR
                self.ctx.publish(keys.assist_episode(self.ctx.site, pair), effect)
            elif isinstance(effect, DisplayMessage):
                self.ctx.publish(self._display_key, effect)

    def _query(self, query: TargetQuery) -> list[Effect]:
        key = keys.target_query(self.ctx.site, query.object_name, query.pair)
        timeout = self.config.episode.target_query_timeout_s
        try:
            answers = self.ctx.query(key, query, TargetReply, timeout)
        except Exception:  # a failing session must not leave the episode waiting: no answer is a refusal
            self.ctx.log.exception("target query on %s failed", key)
            answers = []
        replies = [msg for _, msg in answers if isinstance(msg, TargetReply)]
        return self.core.on_target_reply(query, replies, self.ctx.now_ns())

    def health_extra(self) -> dict[str, float]:
        return {**self.core.health(), "estimator_alive": float(self.estimator_alive)}

    def health_status(self) -> str:
        status = self.core.status()
        policy = self.core.policy
        if not self.estimator_alive and policy is not None and policy.name == "affect":
            outage = "estimator not alive: no affect estimates"
            return outage if status == "ok" else f"{status}; {outage}"
        return status
