"""The dashboard on a replayed recording: it only reads the bus, on whatever site it is configured for, and a
replay started again from the beginning starts a fresh session in the views."""

from __future__ import annotations

from common import keys
from common.bus import InProcNetwork
from common.config import load_config
from common.runtime import start_batch
from services.dashboard.config import DashboardConfig
from services.dashboard.node import Dashboard
from services.recorder.reader import read_recording
from services.recorder.replay import schedule_batch, select
from services.recorder.writer import RecordingWriter
from tests.dashboard.samples import T0, S, display, episode, estimate, task

RECORDED_SITE, REVIEW_SITE = "lab", "review"


def _record(tmp_path) -> list:
    writer = RecordingWriter(tmp_path, "session", {"participant": "P01"})
    msgs = [(keys.task_events(RECORDED_SITE), task(T0, "start"))]
    msgs += [(keys.affect(RECORDED_SITE, "P01"), estimate(T0 + i * S // 10, 0.8)) for i in range(1, 31)]
    msgs += [
        (keys.assist_episode(RECORDED_SITE, "left"), episode(T0 + 2 * S, "P01-t2r1-e1", "running", "adverse 1 s")),
        (keys.operator_display(RECORDED_SITE), display(T0 + 2 * S, "P01-t2r1-e1", "assist", "Moving the left arm.")),
    ]
    for key, msg in sorted(msgs, key=lambda km: km[1].t_ns):
        writer.write(key, msg, log_time_ns=msg.t_ns)
    writer.close()
    return writer.paths


def test_a_replay_on_another_site_drives_the_views_and_a_restart_clears_them(tmp_path):
    paths = _record(tmp_path)
    net = InProcNetwork(REVIEW_SITE)
    net.clock.advance_to(T0 - S)
    svc = start_batch(Dashboard, load_config(None, DashboardConfig, ["http.port=0"]), net)
    core = svc.service.core  # type: ignore[attr-defined]
    schedule_batch(net, select(read_recording(paths), [], [], REVIEW_SITE))
    net.run_until(T0 + 4 * S)
    view = core.view()
    assert [(b.pair, b.phase, b.what) for b in view.banners] == [("left", "active", "Moving the left arm.")]
    assert len(core.points()) == 30 and view.trial.participant == "P01" and view.trial.shares["adverse"] == 1.0
    assert view.clock_ms == (T0 + 3 * S) / 1e6  # event time of the recording, not the replaying machine's

    # the same recording again, 100 s of event time back: a new session, not a 100 s hole in the timeline
    replay = [(k, r) for k, r in select(read_recording(paths), [], [], REVIEW_SITE) if "affect" in k][:5]
    session = net.session()
    for key, rec in replay:
        net.scheduler.call_later(0, lambda k=key, r=rec: session.publish_raw(k, r.encoding, r.payload))
    net.run_for(0.1)
    view = core.view()
    assert len(core.points()) == 5 and view.banners == [] and core.sessions == 1
    svc.close()
