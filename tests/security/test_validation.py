"""Input hardening (common.validation): each rule, and the counted, logged, undelivered drop at the bus."""

from __future__ import annotations

import logging

import msgspec
import pytest

from common.bus import Mode, Subscription
from common.bus.stats import BusStats
from common.codec import encode, encoding_of
from common.messages import AffectEstimate, ArmState, AssistRequest, JointCommand, ObjectTarget
from common.messages.derived import ModalityAvailability
from common.validation import validate
from models.piper import FIRMWARE_LOWER, FIRMWARE_UPPER

NOW = 1_000_000_000_000
MID_Q = [(lo + hi) / 2 for lo, hi in zip(FIRMWARE_LOWER, FIRMWARE_UPPER, strict=True)]


ALL_AVAILABLE = ModalityAvailability(face=True, physio=True, motion_left=True, motion_right=True)


def _affect(**kw) -> AffectEstimate:
    fields = dict(
        t_ns=NOW,
        operator="P01",
        p_states=[1 / 7] * 7,
        r_categories=[0.5, 0.3, 0.2],
        p_adverse=0.2,
        availability=ALL_AVAILABLE,
        state="neutral",
        category="neutral",
        model_id="m",
        available=True,
    )
    return AffectEstimate(**{**fields, **kw})


def _command(q: list[float], t_ns: int = NOW) -> JointCommand:
    return JointCommand(t_ns=t_ns, pair="left", role="slave", q=q)


def test_well_formed_messages_pass():
    assert validate(_affect(), NOW) is None
    assert validate(_command(MID_Q), NOW) is None
    assert validate(_command(list(FIRMWARE_UPPER)), NOW) is None


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_numbers_are_refused_even_inside_lists(bad: float):
    assert validate(_affect(p_adverse=bad), NOW) == f"AffectEstimate.p_adverse = {bad} is not finite"
    q = [*MID_Q[:3], bad, *MID_Q[4:]]
    assert validate(_command(q), NOW) == f"JointCommand.q[3] = {bad} is not finite"


@pytest.mark.parametrize(
    ("kw", "reason"),
    [
        ({"p_states": [1 / 6] * 6}, "AffectEstimate.p_states has 6 values, need 7"),
        ({"r_categories": [0.5, 0.5]}, "AffectEstimate.r_categories has 2 values, need 3"),
        ({"r_categories": [1.2, -0.1, -0.1]}, "AffectEstimate.r_categories[0] = 1.2 is outside [0, 1]"),
        ({"r_categories": [0.5, 0.3, 0.3]}, "AffectEstimate.r_categories sums to 1.100000, need 1 ± 0.001"),
        ({"p_adverse": 1.5}, "AffectEstimate.p_adverse = 1.5 is outside [0, 1]"),
    ],
)
def test_affect_distributions_must_be_probability_vectors(kw: dict, reason: str):
    assert validate(_affect(**kw), NOW) == reason


def test_rounding_within_the_tolerance_passes():
    assert validate(_affect(r_categories=[0.5, 0.3, 0.2005]), NOW) is None
    assert validate(_affect(p_adverse=1.0000000000122813), NOW) is None  # seen from the estimator's fusion
    assert validate(_affect(p_adverse=1.002), NOW) == "AffectEstimate.p_adverse = 1.002 is outside [0, 1]"


def test_a_gripper_only_command_carries_no_joint_targets():
    gripper_only = JointCommand(t_ns=NOW, pair="left", role="slave", q=[], gripper_m=0.03)
    assert validate(gripper_only, NOW) is None


def test_joint_targets_outside_the_firmware_limits_are_refused():
    above = [*MID_Q[:1], FIRMWARE_UPPER[1] + 0.01, *MID_Q[2:]]
    assert validate(_command(above), NOW) == f"JointCommand.q[1] = {above[1]} is above the firmware limit 3.14"
    below = [*MID_Q[:5], FIRMWARE_LOWER[5] - 0.01]
    assert validate(_command(below), NOW) == f"JointCommand.q[5] = {below[5]} is below the firmware limit -2.094"
    assert validate(_command(MID_Q[:5]), NOW) == "JointCommand.q has 5 values, need 6"


def test_vector_lengths_of_states_requests_and_targets():
    state = ArmState(t_ns=NOW, pair="left", role="slave", q=MID_Q, dq=[0.0] * 5, gripper_m=0.0, mode="m", enabled=True)
    assert validate(state, NOW) == "ArmState.dq has 5 values, need 6"
    request = AssistRequest(t_ns=NOW, episode_id="e", pair="left", object_name="o", p_object=[0.1, 0.2],
                            target_t_ns=NOW, approach_offset=[0.0, 0.0, 0.1])  # fmt: skip
    assert validate(request, NOW) == "AssistRequest.p_object has 2 values, need 3"
    target = ObjectTarget(t_ns=NOW, object_name="o", pair="left", p_base=[0.0] * 3, p_camera=[0.0] * 3,
                          confidence=1.2, camera_id="c")  # fmt: skip
    assert validate(target, NOW) == "ObjectTarget.confidence = 1.2 is outside [0, 1]"


def test_clock_skew_is_checked_only_when_bounded():
    old = _command(MID_Q, t_ns=NOW - 5_000_000_000)
    assert validate(old, NOW) is None  # replays carry old timestamps
    assert validate(old, NOW, max_skew_ns=1_000_000_000) == (
        "JointCommand.t_ns is 5.000 s behind this host's clock (limit 1.0 s)"
    )
    ahead = _command(MID_Q, t_ns=NOW + 2_000_000_000)
    assert "2.000 s ahead of" in validate(ahead, NOW, max_skew_ns=1_000_000_000)
    assert validate(_command(MID_Q, t_ns=NOW + 500_000_000), NOW, max_skew_ns=1_000_000_000) is None


@pytest.mark.parametrize("handler_mode", [True, False])
def test_a_refused_message_is_counted_logged_and_never_delivered(handler_mode: bool, caplog):
    stats = BusStats()
    got: list = []
    handler = (lambda k, m: got.append(m)) if handler_mode else None
    sub = Subscription("asa/s/arm/left/slave/command", JointCommand, handler, Mode.FIFO, 8, stats,
                       validator=lambda m: validate(m, NOW))  # fmt: skip
    key = "asa/s/arm/left/slave/command"
    bad = _command([*MID_Q[:1], 9.0, *MID_Q[2:]])
    with caplog.at_level(logging.WARNING, logger="asa.bus"):
        for msg in (bad, _command(MID_Q)):
            sub.deliver(key, encoding_of(JointCommand), encode(msg), NOW)
        if not handler_mode:
            got = [m for _, m in sub.drain()]
    assert got == [_command(MID_Q)]
    assert stats.snapshot()["invalid"] == {key: 1}
    assert "refused invalid JointCommand: JointCommand.q[1] = 9.0 is above the firmware limit 3.14" in caplog.text


def test_without_a_validator_the_subscription_delivers_as_before():
    stats = BusStats()
    got: list = []
    sub = Subscription("k", JointCommand, lambda k, m: got.append(m), Mode.FIFO, 8, stats)
    sub.deliver("k", encoding_of(JointCommand), msgspec.msgpack.encode(_command([9.0] * 6)), NOW)
    assert len(got) == 1 and stats.snapshot()["invalid"] == {}
