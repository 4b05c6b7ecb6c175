"""One assist episode: what was decided, for which sub-goal, and where it stands."""

from __future__ import annotations

from dataclasses import dataclass

from common.messages import AssistEvent
from services.coordinator.trial import Subgoal

NO_PAIR = "none"  # the key segment of an episode refused before it had a valid pair
OPEN_STATES = ("triggered", "requested", "accepted", "running")
END_STATES = ("refused", "completed", "aborted")
STATE_CODES = {"idle": 0, **{s: i + 1 for i, s in enumerate(OPEN_STATES)}}  # health: current state per pair


@dataclass(slots=True)
class AssistEpisode:
    """An episode from its trigger to its end; `state` follows the AssistEvent states."""

    episode_id: str
    subgoal: Subgoal | None
    policy: str
    reason: str  # why it was triggered
    trigger_t_ns: int
    p_adverse: float | None = None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    min_tcp_z_m: float = 0.0  # a downward offset stops with the TCP this high (config.floored_offset)
    state: str = "triggered"
    requested_t_ns: int = 0
    accepted_t_ns: int = 0
    progress: float = 0.0  # trajectory progress the arm controller reported
    announced: bool = False  # the operator display was told it started

    @property
    def pair(self) -> str:
        return self.subgoal.pair if self.subgoal is not None else ""

    @property
    def object_name(self) -> str:
        return self.subgoal.object_name if self.subgoal is not None else ""

    def event(self, state: str, reason: str, t_ns: int) -> AssistEvent:
        """The coordinator's record of one transition."""
        return AssistEvent(
            t_ns=t_ns,
            episode_id=self.episode_id,
            pair=self.pair,
            state=state,  # type: ignore[arg-type]  # one of EpisodeState, checked by the callers' literals
            reason=reason,
            source="coordinator",
            object_name=self.object_name,
            policy=self.policy,
            p_adverse=self.p_adverse,
            progress=self.progress,
            trigger_t_ns=self.trigger_t_ns,
        )
