"""The hub between the service thread and the browsers: latest view only, timeline points as deltas."""

from __future__ import annotations

import json
import threading
import time

import pytest

from common.config import load_config
from services.dashboard.config import DashboardConfig
from services.dashboard.core import DashboardCore
from services.dashboard.hub import Cursor, HubClosed, ViewHub
from tests.dashboard.samples import T0, S, estimate


def _setup() -> tuple[DashboardCore, ViewHub]:
    return DashboardCore(load_config(None, DashboardConfig), "sim", 0.5, "test"), ViewHub(max_clients=2)


def _publish(core: DashboardCore, hub: ViewHub) -> None:
    hub.publish(core.view(), core.points(), core.timeline.epoch)


def _seqs(frame: bytes) -> tuple[bool, list[int]]:
    tl = json.loads(frame)["timeline"]
    return tl["full"], [p[0] for p in tl["points"]]


def test_a_client_gets_all_points_first_then_only_new_ones():
    core, hub = _setup()
    for i in range(3):
        core.on_affect(estimate(T0 + i * S // 10, 0.2))
    _publish(core, hub)
    cursor = Cursor()
    assert _seqs(hub.next_frame(cursor, 1.0)) == (True, [1, 2, 3])
    core.on_affect(estimate(T0 + 3 * S // 10, 0.2))
    _publish(core, hub)
    assert _seqs(hub.next_frame(cursor, 1.0)) == (False, [4])
    assert hub.next_frame(cursor, 0.05) is None  # nothing newer: the stream sends a keepalive


def test_a_slow_client_skips_to_the_latest_view_without_losing_points():
    core, hub = _setup()
    cursor = Cursor()
    _publish(core, hub)
    hub.next_frame(cursor, 1.0)
    for i in range(20):  # twenty versions while the client was busy
        core.on_affect(estimate(T0 + i * S // 10, 0.2))
        _publish(core, hub)
    frame = hub.next_frame(cursor, 1.0)
    assert _seqs(frame) == (False, list(range(1, 21)))
    assert json.loads(frame)["v"] == 21 and hub.versions_skipped == 19


def test_a_cleared_timeline_is_sent_whole_again():
    core, hub = _setup()
    core.on_affect(estimate(T0 + 100 * S, 0.2))
    _publish(core, hub)
    cursor = Cursor()
    hub.next_frame(cursor, 1.0)
    core.on_affect(estimate(T0, 0.2))  # replay restarted
    _publish(core, hub)
    assert _seqs(hub.next_frame(cursor, 1.0)) == (True, [2])


def test_clients_are_bounded_and_closing_wakes_the_streams():
    _, hub = _setup()
    assert hub.join() and hub.join() and not hub.join()
    hub.leave()
    assert hub.join()
    errors: list[BaseException] = []

    def stream() -> None:
        try:
            hub.next_frame(Cursor(version=10**6), 30.0)
        except HubClosed as exc:
            errors.append(exc)

    t = threading.Thread(target=stream)
    t.start()
    time.sleep(0.05)
    t0 = time.monotonic()
    hub.close()
    t.join(2.0)
    assert not t.is_alive() and len(errors) == 1 and time.monotonic() - t0 < 1.0
    with pytest.raises(HubClosed):
        hub.next_frame(Cursor(), 0.1)
