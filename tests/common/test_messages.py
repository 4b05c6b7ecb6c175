import msgspec
import pytest

from common import codec
from common.messages import (
    AffectEstimate,
    ArmState,
    AssistRequest,
    Delivery,
    FaceFrame,
    ModalityAvailability,
    OperatorStop,
    PpgBatch,
    TaskEvent,
    message_type,
    message_types,
)


def _examples():
    avail = ModalityAvailability(face=True, physio=False, motion_left=True, motion_right=False, reasons={"physio": "x"})
    return [
        PpgBatch(t_ns=5, side="left", device_id="A1", rate_hz=55.0, sample_t_ns=[1, 2], samples=[[1, 2, 3, 4]] * 2),
        FaceFrame(t_ns=7, camera_id="face", width=2, height=2, jpeg=b"\xff\xd8\x00\xff\xd9"),
        AffectEstimate(
            t_ns=9,
            operator="p01",
            p_states=[1 / 7] * 7,
            r_categories=[1 / 3] * 3,
            p_adverse=4 / 7,
            state="neutral",
            category="neutral",
            availability=avail,
            available=True,
            model_id="m",
        ),
        AssistRequest(
            t_ns=11,
            episode_id="e1",
            pair="right",
            object_name="red_block",
            p_object=[0.3, 0.0, 0.02],
            target_t_ns=10,
            approach_offset=[0, 0, 0.08],
        ),
    ]


@pytest.mark.parametrize("msg", _examples(), ids=lambda m: type(m).__name__)
def test_every_example_message_round_trips_through_msgpack_with_its_schema(msg):
    payload = codec.encode(msg)
    enc = codec.encoding_of(type(msg))
    assert enc == f"application/msgpack;{type(msg).__name__}/v1"
    assert codec.decode(payload, type(msg), "k", enc) == msg
    assert codec.decode_any(payload, enc) == msg


def test_every_registered_message_has_a_source_timestamp_and_a_json_schema():
    for name, cls in message_types().items():
        assert "t_ns" in cls.__struct_fields__, name
        assert message_type(name) is cls
        msgspec.json.schema(cls)  # the recorder writes these for Foxglove


def test_commands_and_events_are_reliable_and_streams_are_not():
    assert OperatorStop.DELIVERY is Delivery.COMMAND and Delivery.COMMAND.reliable
    assert TaskEvent.DELIVERY is Delivery.EVENT and Delivery.EVENT.reliable
    assert ArmState.DELIVERY is Delivery.STREAM and not Delivery.STREAM.reliable


def test_messages_are_frozen():
    msg = OperatorStop(t_ns=1, source="console")
    with pytest.raises((AttributeError, TypeError)):
        msg.active = False  # type: ignore[misc]


def test_decode_error_names_key_schema_and_field():
    bad = msgspec.msgpack.encode({"t_ns": 1, "source": 3})
    with pytest.raises(codec.DecodeError, match=r"asa/x/operator/stop: invalid OperatorStop/v1: .*source"):
        codec.decode(bad, OperatorStop, "asa/x/operator/stop")


def test_decode_error_for_garbage_bytes_and_wrong_schema():
    with pytest.raises(codec.DecodeError, match="undecodable|invalid"):
        codec.decode(b"\xc1\xc1", OperatorStop, "k")
    payload = codec.encode(OperatorStop(t_ns=1, source="s"))
    with pytest.raises(codec.DecodeError, match="got schema TaskEvent/v1, expected OperatorStop/v1"):
        codec.decode(payload, OperatorStop, "k", "application/msgpack;TaskEvent/v1")
    with pytest.raises(codec.DecodeError, match="not application/msgpack"):
        codec.decode(payload, OperatorStop, "k", "text/plain")
    with pytest.raises(codec.DecodeError, match="unknown message schema 'Nope'"):
        codec.decode_any(payload, "application/msgpack;Nope/v1")


def test_missing_required_field_is_refused():
    with pytest.raises(codec.DecodeError, match="missing required field `source`"):
        codec.decode(msgspec.msgpack.encode({"t_ns": 1}), OperatorStop, "k")
