"""The dashboard next to the real coordinator (group C) on the in-process bus: the operator's banner follows a
whole affect-triggered episode with the coordinator's own reasons and texts."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from common.config import load_config
from common.runtime import BatchService, start_batch
from services.dashboard.config import DashboardConfig
from services.dashboard.core import DashboardCore
from services.dashboard.node import Dashboard
from tests.coordinator.peers import CoordinatorRig


@pytest.fixture
def rig() -> Iterator[tuple[CoordinatorRig, DashboardCore]]:
    coord = CoordinatorRig()
    dash: BatchService = start_batch(Dashboard, load_config(None, DashboardConfig, ["http.port=0"]), coord.net)
    coord.run(0.1)
    yield coord, dash.service.core  # type: ignore[attr-defined]
    dash.close()


def test_banner_follows_an_affect_triggered_episode_from_take_over_to_hand_back(rig):
    coord, core = rig
    coord.arm.script = [("accepted", "", 0.0), ("running", "", 0.1), ("completed", "approach reached", 1.0)]
    coord.start_trial("red_block", "left")
    coord.adverse()
    coord.run(0.3)
    (b,) = core.view().banners
    trigger = coord.events[0]
    assert (b.pair, b.phase, b.episode_id) == ("left", "active", trigger.episode_id)
    assert b.why == trigger.reason and "red_block" in b.what
    assert b.what == next(d.text for d in coord.displays if d.level == "assist") and b.cue == "vibrate"
    trial = core.view().trial
    assert trial.running and trial.estimates >= 10 and trial.participant == "P01"

    coord.run(1.0)
    (b,) = core.view().banners
    assert (b.phase, b.state) == ("ended", "completed")
    assert b.what.endswith("You have control.") and b.level == "info"
    (ep,) = core.view().episodes
    assert ep.policy == "affect" and ep.end_reason == "approach reached" and ep.t_end_ms is not None
    assert core.theta == coord.service.service.config.affect.theta
