"""The dashboard core: messages in, the view model out (banner, timelines, trial shares, health, stops)."""

from __future__ import annotations

import pytest

from common.config import ConfigError, load_config
from common.messages import ControlMode, Health, OperatorStop, SensorStatus
from services.dashboard.config import DashboardConfig, resolve_theta
from services.dashboard.core import DashboardCore
from tests.dashboard.samples import T0, S, display, episode, estimate, task

START_TEXT = "Assist on the left arm (p_adverse > θ for 1 s): moving the gripper above red_block."
END_TEXT = "Assist on the left arm ended: assist trajectory completed. You have control."


def make_core(**view: object) -> DashboardCore:
    cfg = load_config(None, DashboardConfig, [f"view.{k}={v}" for k, v in view.items()])
    return DashboardCore(cfg, "sim", 0.5, "test")


def test_banner_says_which_pair_why_and_what_from_start_to_end():
    core = make_core()
    assert core.on_assist(episode(T0, "e1", "triggered", "p_adverse > θ for 1 s"))
    (b,) = core.view().banners
    assert (b.pair, b.phase, b.why) == ("left", "starting", "p_adverse > θ for 1 s")
    assert "red_block" in b.what  # before the coordinator's text arrives, it is said from the target

    assert core.on_display(display(T0 + S // 10, "e1", "assist", START_TEXT))
    assert core.view().banners[0].what == START_TEXT
    assert core.on_assist(episode(T0 + S // 5, "e1", "running", "assist trajectory running"))
    b = core.view().banners[0]
    assert (b.phase, b.what, b.why) == ("active", START_TEXT, "p_adverse > θ for 1 s")

    assert core.on_assist(episode(T0 + 3 * S, "e1", "completed", "assist trajectory completed"))
    b = core.view().banners[0]
    assert (b.phase, b.state, b.detail) == ("ended", "completed", "assist trajectory completed")
    assert b.until_ms == (T0 + 3 * S) / 1e6 + 6000
    assert core.on_display(display(T0 + 3 * S, "e1", "info", END_TEXT))
    assert core.view().banners[0].what == END_TEXT


def test_ended_banner_lingers_on_event_time_then_goes():
    core = make_core(banner_linger_s=2.0)
    core.on_assist(episode(T0, "e1", "triggered", "why"))
    core.on_assist(episode(T0 + S, "e1", "aborted", "stop from dashboard"))
    core.on_affect(estimate(T0 + 2 * S, 0.1))
    assert not core.on_tick() and core.view().banners[0].level == "warning"
    core.on_affect(estimate(T0 + 3 * S + 1, 0.1))
    assert core.on_tick()
    assert core.view().banners == []


def test_end_text_arriving_before_its_event_is_used_when_the_episode_ends():
    core = make_core()
    core.on_assist(episode(T0, "e1", "running", "running"))
    core.on_display(
        display(T0 + S, "e1", "warning", "Assist on the left arm ended: execution error. You have control.")
    )
    assert core.view().banners[0].phase == "active"  # the display alone does not end it
    core.on_assist(episode(T0 + S, "e1", "aborted", "execution error: joint limit"))
    b = core.view().banners[0]
    assert (b.phase, b.level) == ("ended", "warning") and b.what.endswith("You have control.")


def test_first_end_wins_and_an_old_end_does_not_hide_a_running_episode():
    core = make_core()
    core.on_assist(episode(T0, "e1", "running", "running"))
    core.on_assist(episode(T0 + S, "e1", "completed", "done", source="arm_controller"))
    assert not core.on_assist(episode(T0 + S, "e1", "aborted", "late", source="coordinator"))
    assert core.view().episodes[0].state == "completed"
    core.on_assist(episode(T0 + 2 * S, "e2", "running", "running"))
    assert not core.on_assist(episode(T0 + 2 * S, "e1", "aborted", "very late"))
    assert [(b.episode_id, b.phase) for b in core.view().banners] == [("e2", "active")]


def test_both_pairs_get_their_own_banner_and_a_pairless_refusal_none():
    core = make_core()
    core.on_assist(episode(T0, "e1", "running", "r", pair="left"))
    core.on_assist(episode(T0, "e2", "triggered", "t", pair="right"))
    assert not core.on_assist(episode(T0, "e3", "refused", "no pending sub-goal to assist with", pair=""))
    view = core.view()
    assert [(b.pair, b.phase) for b in view.banners] == [("left", "active"), ("right", "starting")]
    assert [e.episode_id for e in view.episodes] == ["e1", "e2", "e3"]
    assert view.episodes[2].end_reason == "no pending sub-goal to assist with"


def test_episode_list_is_bounded():
    core = make_core(episodes=3)
    for i in range(10):
        core.on_assist(episode(T0 + i * S, f"e{i}", "refused", "busy"))
    assert [e.episode_id for e in core.view().episodes] == ["e7", "e8", "e9"]


def test_timeline_keeps_the_window_on_event_time_as_compact_points():
    core = make_core(timeline_s=5.0)
    for i in range(100):  # 10 s at 10 Hz
        core.on_affect(estimate(T0 + i * S // 10, 0.3))
    points = core.points()
    assert len(points) == 51  # the newest at 9.9 s and 5 s before it
    seq, t_ms, p_adv, avail, *rest = points[-1]
    assert (seq, t_ms, p_adv, avail) == (100, (T0 + 99 * S // 10) / 1e6, 0.3, 1.0)
    assert len(rest) == 7 + 3 and rest[7:] == [0.0, 0.7, 0.3]


def test_a_replay_restart_clears_the_old_session():
    core = make_core()
    core.on_affect(estimate(T0 + 100 * S, 0.3))
    core.on_assist(episode(T0 + 100 * S, "e1", "running", "r"))
    epoch = core.timeline.epoch
    assert core.on_affect(estimate(T0, 0.2))  # 100 s back: a new session, pushed at once
    view = core.view()
    assert core.timeline.epoch == epoch + 1 and len(core.points()) == 1
    assert view.banners == [] and view.episodes == [] and view.clock_ms == T0 / 1e6


def test_small_reordering_between_publishers_is_not_a_rewind():
    core = make_core()
    core.on_affect(estimate(T0 + 10 * S, 0.3))
    assert not core.on_task(task(T0 + 9 * S, "progress", progress=0.2))
    assert core.clock_ns == T0 + 10 * S and len(core.points()) == 1


def test_state_shares_count_available_estimates_of_the_running_trial():
    core = make_core()
    core.on_affect(estimate(T0, 0.9))  # before the trial: counted until a start arrives
    core.on_task(task(T0 + S, "start"))
    for i, p in enumerate([0.9, 0.1, 0.1, 0.1]):
        core.on_affect(estimate(T0 + (2 + i) * S, p))
    core.on_affect(estimate(T0 + 6 * S, 0.9, available=False))  # placeholders do not count
    core.on_task(task(T0 + 7 * S, "progress", progress=0.4, subgoal="tube 1"))
    core.on_task(task(T0 + 8 * S, "error", detail="drop"))
    t = core.view().trial
    assert t.running and t.estimates == 4
    assert t.shares == {"neutral": 0.0, "productive": 0.75, "adverse": 0.25}
    assert (t.progress, t.subgoal, t.errors, t.last_detail, t.elapsed_s) == (0.4, "tube 1", 1, "drop", 7.0)
    core.on_task(task(T0 + 10 * S, "end", success=True))
    core.on_affect(estimate(T0 + 11 * S, 0.9))  # after the end: the trial's shares are final
    t = core.view().trial
    assert not t.running and t.success is True and t.estimates == 4 and t.elapsed_s == 9.0
    core.on_task(task(T0 + 12 * S, "start"))
    assert core.view().trial.estimates == 0 and core.view().trial.errors == 0


def test_modality_availability_is_the_newest_estimates():
    core = make_core()
    core.on_affect(estimate(T0, 0.2, face=False))
    a = core.view().affect
    assert a.modalities == {"face": False, "physio": True, "motion_left": True, "motion_right": False}
    assert a.reasons["face"] == "no face in view" and a.model_id == "fusion-test"


def _health(service: str, t_ns: int, **kw: object) -> Health:
    return Health(
        t_ns=t_ns, service=service, host="h", pid=1, uptime_s=3.0, rss_bytes=50 * 2**20, cpu_percent=4.0,
        loop_lag_p99_ms=0.5, loop_lag_max_ms=1.0, **kw,
    )  # fmt: skip


def test_service_health_joins_liveliness_reports_and_staleness():
    core = make_core(health_stale_s=3.0)
    core.on_liveliness("asa/sim/health/estimator", True)
    core.on_liveliness("asa/sim/health/perception", True)
    core.on_liveliness("asa/sim/health/perception", False)
    core.on_health(_health("estimator", T0 + 10 * S, rx_rate_hz={"a": 10.0, "b": 2.5}, drops={"a": 3, "b": 1},
                           decode_errors={"a": 2}))  # fmt: skip
    core.on_health(_health("perception", T0 + 5 * S))
    rows = {r.name: r for r in core.view().services}
    est, per = rows["estimator"], rows["perception"]
    assert (est.alive, est.stale, est.rx_hz, est.drops, est.decode_errors, est.rss_mb) == (
        True,
        False,
        12.5,
        4,
        2,
        50.0,
    )
    assert (per.alive, per.stale) == (False, True)
    core.on_sensor(SensorStatus(t_ns=T0, device_id="polar-left", kind="polar", side="left", available=False,
                                reason="disconnected"))  # fmt: skip
    (dev,) = core.view().devices
    assert (dev.device_id, dev.available, dev.reason) == ("polar-left", False, "disconnected")


def test_stops_are_shown_per_source_and_do_not_move_the_clock():
    core = make_core()
    core.on_affect(estimate(T0, 0.2))
    assert core.on_stop(OperatorStop(t_ns=T0 + 1000 * S, source="dashboard", reason="pressed"))
    assert core.on_stop(OperatorStop(t_ns=T0, source="console"))
    assert core.clock_ns == T0
    assert core.on_stop(OperatorStop(t_ns=T0, source="dashboard", active=False))
    stop = core.view().stop
    assert stop.active and stop.sources == {"console": "no reason given"}


def test_mode_changes_are_urgent_and_repeats_are_not():
    core = make_core()
    assert core.on_mode(ControlMode(t_ns=T0, pair="left", mode="assist", reason="episode e1", episode_id="e1"))
    assert not core.on_mode(ControlMode(t_ns=T0 + 1, pair="left", mode="assist", reason="still"))
    assert core.on_mode(ControlMode(t_ns=T0 + 2, pair="left", mode="manual", reason="handed back"))
    assert [(m.pair, m.mode) for m in core.view().modes] == [("left", "manual")]


def test_theta_comes_from_the_coordinator_file_unless_the_dashboard_sets_it(tmp_path):
    coord = tmp_path / "coordinator.toml"
    coord.write_text("[affect]\ntheta = 0.65\n")
    cfg = load_config(None, DashboardConfig, [f"coordinator_config={str(coord)!r}"])
    assert resolve_theta(cfg) == (0.65, str(coord))
    cfg = load_config(None, DashboardConfig, ["theta=0.4", "coordinator_config='/nonexistent.toml'"])
    assert resolve_theta(cfg) == (0.4, "dashboard config")
    with pytest.raises(ConfigError, match="does not exist"):
        resolve_theta(load_config(None, DashboardConfig, ["coordinator_config='/nonexistent.toml'"]))
    with pytest.raises(ConfigError, match="theta"):
        load_config(None, DashboardConfig, ["theta=1.5"])


def test_shipped_config_loads_and_binds_loopback():
    from pathlib import Path

    cfg = load_config(Path(__file__).resolve().parents[2] / "deploy/config/dashboard.toml", DashboardConfig)
    assert cfg.http.host == "127.0.0.1" and cfg.http.push_hz >= 10 and cfg.view.sound is False
