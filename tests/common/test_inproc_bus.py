import pytest

from common import keys
from common.bus import InProcNetwork, Mode
from common.messages import ArmState, OperatorStop, TargetQuery, TargetReply, TaskEvent

SITE = "sim"


def _event(t: int, kind: str = "progress") -> TaskEvent:
    return TaskEvent(t_ns=t, participant="p", group="C", task=1, trial=1, kind=kind)


def _arm_state(pair: str, t: int) -> ArmState:
    return ArmState(t_ns=t, pair=pair, role="slave", q=[0.0] * 6, dq=[0.0] * 6, gripper_m=0.0, mode="", enabled=True)


def test_messages_arrive_in_publish_order_when_time_advances():
    net = InProcNetwork(SITE)
    a, b = net.session(), net.session()
    got = []
    b.subscribe(keys.task_events(SITE), TaskEvent, lambda k, m: got.append(m.t_ns), mode=Mode.FIFO)
    for t in range(5):
        a.publish(keys.task_events(SITE), _event(t))
    assert got == []  # nothing is delivered until virtual time runs
    net.run_for(0.0)
    assert got == [0, 1, 2, 3, 4]


def test_delivery_follows_the_configured_latency_on_the_virtual_clock():
    net = InProcNetwork(SITE, latency_ns=2_000_000)
    a, b = net.session(), net.session()
    arrivals = []
    b.subscribe(keys.operator_stop(SITE), OperatorStop, lambda k, m: arrivals.append(net.clock.now_ns()))
    t0 = net.clock.now_ns()
    a.publish(keys.operator_stop(SITE), OperatorStop(t_ns=t0, source="test"))
    net.run_until(t0 + 1_000_000)
    assert arrivals == []
    net.run_until(t0 + 3_000_000)
    assert arrivals == [t0 + 2_000_000]


def test_handlers_that_publish_do_not_reenter_and_chains_resolve_in_one_run():
    net = InProcNetwork(SITE)
    a, b = net.session(), net.session()
    order = []

    def relay(_k, m):
        order.append(("b", m.t_ns))
        b.publish(keys.operator_display(SITE).replace("display", "x"), OperatorStop(t_ns=m.t_ns + 1, source="b"))

    b.subscribe(keys.operator_stop(SITE), OperatorStop, relay)
    a.subscribe(keys.root(SITE) + "/operator/x", OperatorStop, lambda k, m: order.append(("a", m.t_ns)))
    a.publish(keys.operator_stop(SITE), OperatorStop(t_ns=10, source="a"))
    net.run_for(0.0)
    assert order == [("b", 10), ("a", 11)]


def test_every_subscriber_gets_a_sample_before_anything_their_handlers_publish():
    net = InProcNetwork(SITE)
    a, b, c = net.session(), net.session(), net.session()
    order = []
    echo = keys.root(SITE) + "/operator/echo"

    def first(_k, m):
        order.append(("first", m.t_ns))
        b.publish(echo, OperatorStop(t_ns=m.t_ns + 1, source="first"))

    b.subscribe(keys.operator_stop(SITE), OperatorStop, first)
    c.subscribe(keys.operator_stop(SITE), OperatorStop, lambda k, m: order.append(("second", m.t_ns)))
    c.subscribe(echo, OperatorStop, lambda k, m: order.append(("echo", m.t_ns)))
    a.publish(keys.operator_stop(SITE), OperatorStop(t_ns=10, source="a"))
    a.publish(keys.operator_stop(SITE), OperatorStop(t_ns=20, source="a"))
    net.run_for(0.0)
    assert order == [("first", 10), ("second", 10), ("first", 20), ("second", 20), ("echo", 11), ("echo", 21)]


def test_latest_channel_keeps_only_the_newest_and_counts_drops():
    net = InProcNetwork(SITE)
    a, b = net.session(), net.session()
    chan = b.subscribe(keys.task_events(SITE), TaskEvent, mode=Mode.LATEST, capacity=3)
    for t in range(10):
        a.publish(keys.task_events(SITE), _event(t))
    net.run_for(0.0)
    assert [m.t_ns for _, m in chan.drain()] == [7, 8, 9]
    assert b.stats.snapshot()["drops"][keys.task_events(SITE)] == 7


def test_undecodable_payload_is_counted_and_the_subscriber_keeps_running():
    net = InProcNetwork(SITE)
    a, b = net.session(), net.session()
    got = []
    b.subscribe(keys.operator_stop(SITE), OperatorStop, lambda k, m: got.append(m.source))
    key = keys.operator_stop(SITE)
    a.publish_raw(key, "application/msgpack;OperatorStop/v1", b"\x93garbage")
    a.publish_raw(key, "application/msgpack;TaskEvent/v1", b"\x80")
    a.publish(key, OperatorStop(t_ns=1, source="after"))
    net.run_for(0.0)
    assert got == ["after"]
    assert b.stats.snapshot()["decode_errors"][key] == 2


def test_raw_subscription_delivers_bytes_and_encoding():
    net = InProcNetwork(SITE)
    a, b = net.session(), net.session()
    raw = []
    b.subscribe(keys.everything(SITE), None, raw.append)
    a.publish(keys.operator_stop(SITE), OperatorStop(t_ns=1, source="x"))
    net.run_for(0.0)
    assert raw[0].key == keys.operator_stop(SITE)
    assert raw[0].encoding == "application/msgpack;OperatorStop/v1"


def test_query_is_answered_by_the_matching_queryable_only():
    net = InProcNetwork(SITE)
    server, client = net.session(), net.session()

    def answer(key, req):
        return TargetReply(t_ns=1, object_name=req.object_name, pair=req.pair, ok=True, p_base=[1.0, 2.0, 3.0])

    server.queryable(keys.target_query(SITE, "*", "*"), TargetQuery, answer)
    replies = client.query(
        keys.target_query(SITE, "red_block", "left"),
        TargetQuery(t_ns=1, object_name="red_block", pair="left"),
        TargetReply,
    )
    assert [(r.object_name, r.p_base) for _, r in replies] == [("red_block", [1.0, 2.0, 3.0])]
    assert client.query(keys.operator_stop(SITE), None, TargetReply) == []


def test_liveliness_appears_and_vanishes_with_the_session():
    net = InProcNetwork(SITE)
    svc, watcher = net.session(), net.session()
    events = []
    watcher.watch_liveliness(keys.liveliness(SITE, "*"), lambda k, alive: events.append((k, alive)))
    svc.liveliness_token(keys.liveliness(SITE, "estimator"))
    net.run_for(0.0)
    assert watcher.alive(keys.liveliness(SITE, "*")) == [keys.liveliness(SITE, "estimator")]
    svc.close()
    net.run_for(0.0)
    assert events == [(keys.liveliness(SITE, "estimator"), True), (keys.liveliness(SITE, "estimator"), False)]
    assert watcher.alive(keys.liveliness(SITE, "*")) == []


def test_liveliness_history_reports_tokens_declared_before_the_watch():
    net = InProcNetwork(SITE)
    svc, watcher = net.session(), net.session()
    svc.liveliness_token(keys.liveliness(SITE, "router"))
    events = []
    watcher.watch_liveliness(keys.liveliness(SITE, "*"), lambda k, alive: events.append((k, alive)))
    net.run_for(0.0)
    assert events == [(keys.liveliness(SITE, "router"), True)]


def test_a_rate_limited_subscription_takes_each_key_at_most_at_its_rate_and_counts_the_rest_thinned():
    net = InProcNetwork(SITE)
    a, b = net.session(), net.session()
    got = []
    b.subscribe(keys.arm_state(SITE, "*", "slave"), ArmState, lambda k, m: got.append((m.pair, m.t_ns)), max_rate_hz=20)
    t0 = net.clock.now_ns()
    for i in range(30):  # 100 Hz on each of two keys for 0.3 s
        for pair in ("left", "right"):
            a.publish(keys.arm_state(SITE, pair, "slave"), _arm_state(pair, t0 + i * 10_000_000))
        net.run_for(0.01)
    for pair in ("left", "right"):  # one in five, per key: every 50 ms of arrival time
        assert [t - t0 for p, t in got if p == pair] == [i * 50_000_000 for i in range(6)]
    thinned = b.stats.snapshot()["thinned"]
    assert thinned == {keys.arm_state(SITE, p, "slave"): 24 for p in ("left", "right")}
    assert b.stats.snapshot()["drops"] == {}  # thinning is by design, not a loss


def test_a_closed_subscription_gets_nothing_more_not_even_what_was_in_flight():
    net = InProcNetwork(SITE)
    a, b = net.session(), net.session()
    got = []
    sub = b.subscribe(keys.task_events(SITE), TaskEvent, lambda k, m: got.append(m.t_ns))
    a.publish(keys.task_events(SITE), _event(1))
    net.run_for(0.0)
    a.publish(keys.task_events(SITE), _event(2))  # scheduled for delivery, then the subscription closes
    sub.close()
    a.publish(keys.task_events(SITE), _event(3))
    net.run_for(0.1)
    assert got == [1]
    assert sub.closed


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf")])
def test_a_rate_limit_that_is_not_a_positive_finite_rate_is_refused(rate):
    with pytest.raises(ValueError, match="max_rate_hz"):
        InProcNetwork(SITE).session().subscribe(keys.task_events(SITE), TaskEvent, max_rate_hz=rate)
