"""Control-plane messages: task events, assist requests and episodes, arm states and commands, stops."""

from __future__ import annotations

from typing import ClassVar, Literal

import msgspec

from common.messages.base import Delivery, Message

Pair = Literal["left", "right"]
ArmRole = Literal["master", "slave"]
TaskEventKind = Literal["start", "end", "error", "stop", "progress", "subgoal", "exit"]
EpisodeState = Literal["triggered", "requested", "accepted", "refused", "running", "completed", "aborted"]
PairMode = Literal["manual", "aligning", "assist", "holding", "stopped"]


class TaskEvent(Message, frozen=True, kw_only=True):
    """Trial lifecycle and task progress, from the simulator or the experimenter console."""

    DELIVERY: ClassVar[Delivery] = Delivery.EVENT

    participant: str
    group: str
    task: int
    trial: int
    kind: TaskEventKind
    progress: float = 0.0  # task progress in [0, 1] from sub-goals
    subgoal: str = ""
    object_name: str = ""
    pair: str = ""
    success: bool | None = None
    detail: str = ""


class AssistRequest(Message, frozen=True, kw_only=True):
    """The coordinator asks the arm controller to run an approach for one pair (eq. tcp_target_position)."""

    DELIVERY: ClassVar[Delivery] = Delivery.COMMAND

    episode_id: str
    pair: Pair
    object_name: str
    p_object: list[float]  # object position in the pair's base frame, metres
    target_t_ns: int  # when the perception box localized it
    approach_offset: list[float]  # d_A in the pair's base frame, metres
    level: str = "medium"
    policy: str = ""


class AssistEvent(Message, frozen=True, kw_only=True):
    """One transition of an assist episode, with its reason."""

    DELIVERY: ClassVar[Delivery] = Delivery.EVENT

    episode_id: str
    pair: str
    state: EpisodeState
    reason: str = ""
    source: str = ""  # the service that made the transition
    object_name: str = ""
    policy: str = ""
    p_adverse: float | None = None
    progress: float = 0.0  # trajectory progress in [0, 1] while running
    trigger_t_ns: int = 0


class ArmState(Message, frozen=True, kw_only=True):
    """Measured state of one arm."""

    pair: Pair
    role: ArmRole
    q: list[float]
    dq: list[float]
    gripper_m: float
    mode: str
    enabled: bool
    errors: list[str] = msgspec.field(default_factory=list)


class JointCommand(Message, frozen=True, kw_only=True):
    """A checked joint target for one arm, sent by the arm controller to its driver."""

    DELIVERY: ClassVar[Delivery] = Delivery.COMMAND

    pair: Pair
    role: ArmRole
    q: list[float]
    gripper_m: float | None = None
    source: Literal["relay", "assist", "stop", "align"] = "relay"
    episode_id: str = ""


class ControlMode(Message, frozen=True, kw_only=True):
    """The control mode of one pair; published on every change with its reason."""

    DELIVERY: ClassVar[Delivery] = Delivery.EVENT

    pair: Pair
    mode: PairMode
    reason: str = ""
    episode_id: str = ""


class OperatorStop(Message, frozen=True, kw_only=True):
    """An operator or safety stop (active=True) or its release (active=False)."""

    DELIVERY: ClassVar[Delivery] = Delivery.COMMAND

    source: str
    active: bool = True
    reason: str = ""


class DisplayMessage(Message, frozen=True, kw_only=True):
    """A message for the operator display; `cue` asks for a physical cue (master-arm vibration)."""

    DELIVERY: ClassVar[Delivery] = Delivery.EVENT

    level: Literal["info", "assist", "warning"]
    text: str
    pair: str = ""
    episode_id: str = ""
    cue: Literal["none", "vibrate"] = "none"


class ObjectTarget(Message, frozen=True, kw_only=True):
    """The latest valid localized position of one object in one pair's base frame (eq. object_position_transform)."""

    object_name: str
    pair: str
    p_base: list[float]
    p_camera: list[float]
    confidence: float
    camera_id: str


class TargetQuery(Message, frozen=True, kw_only=True):
    """Asks the perception box for the latest target of an object in a pair's frame."""

    object_name: str
    pair: str
    max_age_s: float | None = None


class TargetReply(Message, frozen=True, kw_only=True):
    """The answer to a TargetQuery: a position with its age, or a refusal with the reason."""

    object_name: str
    pair: str
    ok: bool
    p_base: list[float] = msgspec.field(default_factory=list)
    target_t_ns: int = 0
    age_s: float = 0.0
    confidence: float = 0.0
    reason: str = ""
    covered_s: float = 0.0  # how long its place has been covered (an arm over it): the position is from before
