"""BusConfig.validate over real Zenoh: an out-of-limits joint command from another host is refused and counted."""

from __future__ import annotations

from common import keys
from common.messages import JointCommand
from models.piper import FIRMWARE_LOWER, FIRMWARE_UPPER
from tests.security.lab import TlsRouter, put_until

MID_Q = [(lo + hi) / 2 for lo, hi in zip(FIRMWARE_LOWER, FIRMWARE_UPPER, strict=True)]


def test_a_validating_bus_drops_an_out_of_limits_joint_command(tls_router: TlsRouter):
    key = keys.joint_command(tls_router.site, "left", "slave")
    got: list[JointCommand] = []
    with tls_router.client("robot-host", validate=True) as rx, tls_router.client("coordinator-host") as tx:
        rx.subscribe(key, JointCommand, lambda k, m: got.append(m))
        pub = tx.publisher(key, JointCommand)

        def put() -> None:
            now = rx.clock.now_ns()
            pub.put(JointCommand(t_ns=now, pair="left", role="slave", q=[*MID_Q[:2], 1.0, *MID_Q[3:]]))
            pub.put(JointCommand(t_ns=now, pair="left", role="slave", q=MID_Q))

        assert put_until(put, lambda: bool(got))
        invalid = rx.stats.snapshot()["invalid"]
    assert all(m.q == MID_Q for m in got)
    assert invalid.get(key, 0) >= 1


def test_a_validating_bus_drops_a_query_reply_that_is_not_a_valid_message(tls_router: TlsRouter):
    import time

    from common.messages import TargetQuery, TargetReply

    key = keys.target_query(tls_router.site, "red_block", "left")
    bad = {"p": [float("nan"), 0.0, 0.02]}

    def answer(_k, q):
        return TargetReply(t_ns=time.time_ns(), object_name=q.object_name, pair=q.pair, ok=True, p_base=bad["p"])

    with tls_router.client("perception-box") as box, tls_router.client("coordinator-host", validate=True) as rx:
        box.queryable(key, TargetQuery, answer)
        ask = TargetQuery(t_ns=time.time_ns(), object_name="red_block", pair="left")
        deadline = time.monotonic() + 10.0
        while not rx.stats.snapshot()["invalid"] and time.monotonic() < deadline:
            assert rx.query(key, ask, TargetReply, timeout_s=0.5) == []  # the NaN position never reaches the caller
        assert rx.stats.snapshot()["invalid"].get(key, 0) >= 1
        bad["p"] = [0.3, 0.0, 0.02]
        assert [r.p_base for _, r in rx.query(key, ask, TargetReply, timeout_s=2.0)] == [[0.3, 0.0, 0.02]]
