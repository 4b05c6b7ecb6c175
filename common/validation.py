"""Range checks after decode for messages that cross a host boundary (bad input stops at the bus).

msgspec already enforces types at decode; this adds what a type cannot say: finite numbers, lengths,
probability simplices, joint limits and clock skew. `validate` returns None when a message is fine, else
the reason, naming the field ("JointCommand.q[1] = 3.3 is above the firmware limit 3.14").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import msgspec

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES
from common.messages import AffectEstimate, ArmState, AssistRequest, JointCommand, Message, ObjectTarget
from models.piper import FIRMWARE_LOWER, FIRMWARE_UPPER

SIMPLEX_TOLERANCE = 1e-3  # a distribution's sum may differ from 1 by this (float32 fusion, rounding)

Check = Callable[[Any], str | None]
_CHECKS: dict[type[Message], list[Check]] = {}


def check(cls: type[Message]) -> Callable[[Check], Check]:
    """Registers a per-type check (run after the generic ones, in registration order)."""

    def register(fn: Check) -> Check:
        _CHECKS.setdefault(cls, []).append(fn)
        return fn

    return register


def _floats(value: object, path: str) -> Iterator[tuple[str, float]]:
    """Every float inside a message: struct fields, list items and dict values, recursively."""
    if isinstance(value, float):
        yield path, value
    elif isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            yield from _floats(getattr(value, name), f"{path}.{name}")
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            yield from _floats(item, f"{path}[{i}]")
    elif isinstance(value, dict):
        for k, item in value.items():
            yield from _floats(item, f"{path}[{k!r}]")


def all_finite(values: Any) -> bool:
    """Whether every entry of a small array is finite: a joint vector checked at every servo step, where
    Python's floats answer in a quarter of the time numpy's reduction takes on six entries (~0.5 µs, ~2 µs)."""
    return all(map(math.isfinite, values.tolist()))


def non_finite(msg: Message) -> str | None:
    for path, x in _floats(msg, type(msg).__name__):
        if not math.isfinite(x):
            return f"{path} = {x} is not finite"
    return None


def length(values: list, n: int, what: str) -> str | None:
    return None if len(values) == n else f"{what} has {len(values)} values, need {n}"


def distribution(values: list[float], n: int, what: str) -> str | None:
    """A probability vector: n entries in [0, 1] summing to 1 ± SIMPLEX_TOLERANCE."""
    if (reason := length(values, n, what)) is not None:
        return reason
    for i, p in enumerate(values):
        if (reason := probability(p, f"{what}[{i}]")) is not None:
            return reason
    total = math.fsum(values)
    if abs(total - 1.0) > SIMPLEX_TOLERANCE:
        return f"{what} sums to {total:.6f}, need 1 ± {SIMPLEX_TOLERANCE}"
    return None


def probability(p: float, what: str) -> str | None:
    # the tolerance admits fusion's rounding (p_adverse = 1.0000000000122813 seen from the estimator)
    ok = -SIMPLEX_TOLERANCE <= p <= 1.0 + SIMPLEX_TOLERANCE
    return None if ok else f"{what} = {p} is outside [0, 1]"


def skew(msg: Message, now_ns: int, max_skew_ns: int) -> str | None:
    dt_ns = msg.t_ns - now_ns
    if abs(dt_ns) <= max_skew_ns:
        return None
    side = "ahead of" if dt_ns > 0 else "behind"
    return (
        f"{type(msg).__name__}.t_ns is {abs(dt_ns) / 1e9:.3f} s {side} this host's clock (limit {max_skew_ns / 1e9} s)"
    )


@check(AffectEstimate)
def _affect(msg: AffectEstimate) -> str | None:
    return (
        distribution(msg.p_states, len(AFFECT_STATES), "AffectEstimate.p_states")
        or distribution(msg.r_categories, len(AFFECT_CATEGORIES), "AffectEstimate.r_categories")
        or probability(msg.p_adverse, "AffectEstimate.p_adverse")
    )


@check(JointCommand)
def _joint_command(msg: JointCommand) -> str | None:
    if not msg.q and msg.gripper_m is not None:
        return None  # a gripper-only command (the sim arm driver's _send_gripper)
    if (reason := length(msg.q, len(FIRMWARE_LOWER), "JointCommand.q")) is not None:
        return reason
    for i, (q, lo, hi) in enumerate(zip(msg.q, FIRMWARE_LOWER, FIRMWARE_UPPER, strict=True)):
        if q < lo:
            return f"JointCommand.q[{i}] = {q} is below the firmware limit {lo}"
        if q > hi:
            return f"JointCommand.q[{i}] = {q} is above the firmware limit {hi}"
    return None


@check(ArmState)
def _arm_state(msg: ArmState) -> str | None:
    n = len(FIRMWARE_LOWER)
    return length(msg.q, n, "ArmState.q") or length(msg.dq, n, "ArmState.dq")


@check(AssistRequest)
def _assist_request(msg: AssistRequest) -> str | None:
    return length(msg.p_object, 3, "AssistRequest.p_object") or length(
        msg.approach_offset, 3, "AssistRequest.approach_offset"
    )


@check(ObjectTarget)
def _object_target(msg: ObjectTarget) -> str | None:
    return (
        length(msg.p_base, 3, "ObjectTarget.p_base")
        or length(msg.p_camera, 3, "ObjectTarget.p_camera")
        or probability(msg.confidence, "ObjectTarget.confidence")
    )


def validate(msg: Message, now_ns: int, max_skew_ns: int | None = None) -> str | None:
    """None when `msg` passes every check, else why not. `max_skew_ns=None` skips the clock check
    (replays carry old timestamps)."""
    if (reason := non_finite(msg)) is not None:
        return reason
    if max_skew_ns is not None and (reason := skew(msg, now_ns, max_skew_ns)) is not None:
        return reason
    for fn in _CHECKS.get(type(msg), ()):
        if (reason := fn(msg)) is not None:
            return reason
    return None
