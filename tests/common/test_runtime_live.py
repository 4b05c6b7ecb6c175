"""The live service loop (LiveContext) over the in-process bus: buffered input, handlers on the loop's thread."""

import threading
import time

import pytest

from common import keys
from common.bus import InProcNetwork, Mode
from common.messages import OperatorStop, TaskEvent
from common.runtime import LiveContext

SITE = "sim"


def test_a_subscription_a_handler_closes_delivers_nothing_of_what_it_still_held():
    net = InProcNetwork(SITE)
    ctx = LiveContext(net.session(), "svc")
    got: list[tuple[str, object]] = []
    subs = {}

    def on_stop(_key: str, msg: OperatorStop) -> None:
        got.append(("stop", msg.reason))
        subs["events"].close()

    ctx.subscribe(keys.operator_stop(SITE), OperatorStop, on_stop, mode=Mode.FIFO)
    subs["events"] = ctx.subscribe(
        keys.task_events(SITE), TaskEvent, lambda _k, m: got.append(("event", m.trial)), mode=Mode.FIFO
    )
    peer = net.session()
    peer.publish(keys.operator_stop(SITE), OperatorStop(t_ns=1, source="test", reason="pressed"))
    for trial in range(3):
        peer.publish(keys.task_events(SITE), TaskEvent(t_ns=2, participant="p", group="C", task=1, trial=trial,
                                                       kind="progress"))  # fmt: skip
    net.run_for(0.0)  # all four buffered in the loop's channels before it runs
    thread = threading.Thread(target=ctx.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 5.0
    while not got and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)  # more loop passes
    ctx.stop()
    thread.join(5.0)
    assert got == [("stop", "pressed")]
    assert subs["events"].closed


def test_a_subscription_with_a_max_delay_is_taken_in_batches_by_the_loop_without_a_wake_per_arrival():
    net = InProcNetwork(SITE)
    ctx = LiveContext(net.session(), "svc")
    got: list[int] = []
    sub = ctx.subscribe(keys.task_events(SITE), TaskEvent, lambda _k, m: got.append(m.trial), mode=Mode.FIFO,
                        capacity=64, max_delay_s=0.05)  # fmt: skip
    assert sub.on_ready is None  # an arrival wakes nothing
    thread = threading.Thread(target=lambda: ctx.run(max_wait_s=10.0), daemon=True)  # only the timer wakes it
    thread.start()
    peer = net.session()
    for trial in range(10):
        peer.publish(keys.task_events(SITE), TaskEvent(t_ns=1, participant="p", group="C", task=1, trial=trial,
                                                       kind="progress"))  # fmt: skip
    net.run_for(0.0)
    deadline = time.monotonic() + 5.0
    while len(got) < 10 and time.monotonic() < deadline:
        time.sleep(0.01)
    ctx.stop()
    thread.join(5.0)
    assert got == list(range(10))


@pytest.mark.parametrize("delay", [0.0, -1.0, 2.0, float("nan")])
def test_a_max_delay_outside_0_to_1_s_is_refused(delay):
    ctx = LiveContext(InProcNetwork(SITE).session(), "svc")
    with pytest.raises(ValueError, match="max_delay_s"):
        ctx.subscribe(keys.task_events(SITE), TaskEvent, lambda _k, _m: None, max_delay_s=delay)


def test_the_batch_timer_of_a_subscription_ends_when_the_subscription_closes():
    net = InProcNetwork(SITE)
    ctx = LiveContext(net.session(), "svc")
    sub = ctx.subscribe(keys.task_events(SITE), TaskEvent, lambda _k, _m: None, max_delay_s=0.02)
    [(_, _, timer)] = ctx._timers
    sub.close()
    thread = threading.Thread(target=ctx.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 5.0
    while not timer.cancelled and time.monotonic() < deadline:
        time.sleep(0.01)
    ctx.stop()
    thread.join(5.0)
    assert timer.cancelled and ctx._timers == []
