"""Scripted peers of the coordinator on the in-process bus: they speak the real messages on the real keys.

`ScriptedPerception` answers TargetQuery on the perception queryable; `ScriptedArmController` answers
AssistRequest with the arm controller's AssistEvents; both hold the liveliness token of the service they play.
`CoordinatorRig` starts the real Coordinator service in batch next to them and records what it publishes.
"""

from __future__ import annotations

from collections.abc import Sequence

from common import keys
from common.bus import Closeable, InProcBus, InProcNetwork, Mode
from common.config import load_config
from common.labels import AFFECT_STATES
from common.messages import (
    AffectEstimate,
    ArmState,
    AssistEvent,
    AssistRequest,
    DisplayMessage,
    ModalityAvailability,
    ObjectTarget,
    OperatorStop,
    TargetQuery,
    TargetReply,
    TaskEvent,
)
from common.runtime import start_batch
from services.coordinator.config import CoordinatorConfig
from services.coordinator.node import Coordinator
from services.coordinator.policies import TcpSource

SITE = "sim"
PARTICIPANT = "P01"
OBJECT_XYZ = [0.25, 0.05, 0.02]


class ScriptedPerception:
    """The perception box's queryable: a fresh target by default; `age_s`, `refuse` or `silent` change that."""

    def __init__(self, bus: InProcBus):
        self.bus = bus
        self.queries: list[TargetQuery] = []
        self.position = list(OBJECT_XYZ)
        self.age_s = 0.05
        self.refuse = ""  # a reason: answer ok=False with it
        self.silent = False
        self.checks_age = True  # False: answers ok whatever the query's max_age_s
        self._token: Closeable | None = None
        bus.queryable(keys.target_query(SITE, "*", "*"), TargetQuery, self._answer)
        self.come_alive()

    def _answer(self, key: str, query: TargetQuery | None) -> TargetReply | None:
        assert query is not None
        self.queries.append(query)
        if self.silent:
            return None
        now = self.bus.clock.now_ns()
        base = {"t_ns": now, "object_name": query.object_name, "pair": query.pair}
        if self.refuse:
            return TargetReply(**base, ok=False, reason=self.refuse)
        if self.checks_age and query.max_age_s is not None and self.age_s > query.max_age_s:
            reason = f"target '{query.object_name}' is {self.age_s:.2f} s old (limit {query.max_age_s:g} s)"
            return TargetReply(**base, ok=False, age_s=self.age_s, reason=reason)
        t_target = now - round(self.age_s * 1e9)
        return TargetReply(
            **base, ok=True, p_base=self.position, target_t_ns=t_target, age_s=self.age_s, confidence=0.9
        )

    def come_alive(self) -> None:
        self._token = self.bus.liveliness_token(keys.liveliness(SITE, "perception"))

    def die(self) -> None:
        assert self._token is not None
        self._token.close()


class ScriptedArmController:
    """Answers each AssistRequest with `script`: (state, reason, delay_s) steps, published on the episode key."""

    def __init__(self, bus: InProcBus):
        self.bus = bus
        self.script: list[tuple[str, str, float]] = [("accepted", "", 0.0), ("running", "", 0.1)]
        self.requests: list[AssistRequest] = []
        self._token: Closeable | None = None
        bus.subscribe(keys.assist_request(SITE, "*"), AssistRequest, self._on_request, mode=Mode.FIFO)
        self.come_alive()

    def _on_request(self, key: str, req: AssistRequest) -> None:
        self.requests.append(req)
        delay = 0.0
        for state, reason, step_s in self.script:
            delay += step_s
            self.bus.scheduler.call_later(round(delay * 1e9), lambda s=state, r=reason: self._report(req, s, r))

    def _report(self, req: AssistRequest, state: str, reason: str) -> None:
        ev = AssistEvent(
            t_ns=self.bus.clock.now_ns(),
            episode_id=req.episode_id,
            pair=req.pair,
            state=state,  # type: ignore[arg-type]
            reason=reason,
            source="arm_controller",
            object_name=req.object_name,
            progress=1.0 if state == "completed" else 0.0,
        )
        self.bus.publish(keys.assist_episode(SITE, req.pair), ev)

    def report(self, state: str, reason: str = "") -> None:
        """Reports on the latest request now (a scripted answer outside the script)."""
        self._report(self.requests[-1], state, reason)

    def come_alive(self) -> None:
        self._token = self.bus.liveliness_token(keys.liveliness(SITE, "arm_controller"))

    def die(self) -> None:
        assert self._token is not None
        self._token.close()


def estimate(t_ns: int, p_adverse: float, available: bool = True) -> AffectEstimate:
    """An estimate whose seven-state distribution puts p_adverse on 'frustrated' and the rest on 'focused'."""
    p = [0.0] * len(AFFECT_STATES)
    p[AFFECT_STATES.index("frustrated")] = p_adverse
    p[AFFECT_STATES.index("focused")] = 1.0 - p_adverse
    return AffectEstimate(
        t_ns=t_ns,
        operator=PARTICIPANT,
        p_states=p,
        r_categories=[0.0, 1.0 - p_adverse, p_adverse],
        p_adverse=p_adverse,
        state="frustrated" if p_adverse > 0.5 else "focused",
        category="adverse" if p_adverse > 0.5 else "productive",
        availability=ModalityAvailability(
            face=available, physio=available, motion_left=available, motion_right=available
        ),
        available=available,
        model_id="scripted",
    )


class CoordinatorRig:
    """The real Coordinator in batch on an in-process network, with scripted peers and a probe session."""

    def __init__(self, config: CoordinatorConfig | None = None, tcp: TcpSource | None = None, group: str = "C"):
        self.net = InProcNetwork(SITE)
        self.probe = self.net.session()
        # the probe publishes the estimates, so it holds the estimator's token (the coordinator reports its absence)
        self._estimator_token = self.probe.liveliness_token(keys.liveliness(SITE, "estimator"))
        self.perception = ScriptedPerception(self.net.session())
        self.arm = ScriptedArmController(self.net.session())
        self.group = group
        self.task_id, self.trial = 1, 1
        self.events: list[AssistEvent] = []
        self.requests: list[AssistRequest] = []
        self.displays: list[DisplayMessage] = []
        self.probe.subscribe(keys.assist_episode(SITE, "*"), AssistEvent, self._on_event, mode=Mode.FIFO, capacity=4096)
        self.probe.subscribe(
            keys.assist_request(SITE, "*"), AssistRequest, lambda k, m: self.requests.append(m), mode=Mode.FIFO
        )
        self.probe.subscribe(
            keys.operator_display(SITE), DisplayMessage, lambda k, m: self.displays.append(m), mode=Mode.FIFO
        )
        cfg = config or load_config("deploy/config/coordinator.toml", CoordinatorConfig)

        class ScriptedCoordinator(Coordinator):
            def __init__(self, c: CoordinatorConfig):
                super().__init__(c, tcp)

        self.service = start_batch(ScriptedCoordinator, cfg, self.net)
        self.core = self.service.service.core
        self.run(0.0)

    def _on_event(self, key: str, ev: AssistEvent) -> None:
        if ev.source == "coordinator":
            self.events.append(ev)

    def now(self) -> int:
        return self.net.clock.now_ns()

    def run(self, seconds: float) -> None:
        self.net.run_for(seconds)

    def task(self, kind: str, **fields: object) -> None:
        ev = TaskEvent(
            t_ns=self.now(),
            participant=PARTICIPANT,
            group=self.group,
            task=self.task_id,
            trial=self.trial,
            kind=kind,
            **fields,  # type: ignore[arg-type]
        )
        self.probe.publish(keys.task_events(SITE), ev)
        self.run(0.0)

    def start_trial(self, object_name: str = "red_block", pair: str = "left") -> None:
        self.task("start")
        self.subgoal(object_name, pair)

    def subgoal(self, object_name: str, pair: str, name: str = "") -> None:
        self.task("subgoal", subgoal=name or f"pick {object_name}", object_name=object_name, pair=pair)

    def estimates(self, values: Sequence[float], available: bool = True, period_s: float = 0.1) -> None:
        """Publishes one estimate per value, `period_s` apart, running the network between them."""
        for p in values:
            self.probe.publish(keys.affect(SITE, PARTICIPANT), estimate(self.now(), p, available))
            self.run(period_s)

    def adverse(self, seconds: float = 1.0, p: float = 0.9) -> None:
        """Sustained adverse estimates at 10 Hz, enough to hold for `seconds` (H)."""
        self.estimates([p] * (round(seconds * 10) + 1))

    def stop(self, active: bool = True, source: str = "operator pedal", reason: str = "pressed") -> None:
        self.probe.publish(
            keys.operator_stop(SITE), OperatorStop(t_ns=self.now(), source=source, active=active, reason=reason)
        )
        self.run(0.0)

    def target(self, object_name: str, pair: str, p_base: Sequence[float]) -> None:
        msg = ObjectTarget(
            t_ns=self.now(),
            object_name=object_name,
            pair=pair,
            p_base=list(p_base),
            p_camera=[0.0, 0.0, 0.5],
            confidence=0.9,
            camera_id="overhead",
        )
        self.probe.publish(keys.object_target(SITE, object_name, pair), msg)

    def slave(self, pair: str, q: Sequence[float]) -> None:
        msg = ArmState(
            t_ns=self.now(),
            pair=pair,
            role="slave",
            q=list(q),
            dq=[0.0] * 6,
            gripper_m=0.04,  # type: ignore[arg-type]
            mode="manual",
            enabled=True,
        )
        self.probe.publish(keys.arm_state(SITE, pair, "slave"), msg)

    def states(self, episode_id: str | None = None) -> list[str]:
        """The coordinator's transitions of one episode (default: the latest)."""
        if not self.events:
            return []
        wanted = episode_id or self.events[-1].episode_id
        return [e.state for e in self.events if e.episode_id == wanted]

    def last(self, state: str) -> AssistEvent:
        return next(e for e in reversed(self.events) if e.state == state)

    def episode_ids(self) -> list[str]:
        return list(dict.fromkeys(e.episode_id for e in self.events))
