"""A recorder killed with SIGKILL leaves a readable file missing at most ~1 s; replay over Zenoh works."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from common import keys
from common.messages import TaskEvent
from services.recorder.reader import read_recording
from tests.integration.harness import wait_until


def test_sigkilled_recorder_leaves_a_readable_file_missing_at_most_one_second(site, tmp_path):
    site.start_router()
    rec_dir = tmp_path / "rec"
    rec = site.spawn(
        "recorder",
        [sys.executable, "-m", "services.cli", "record", *site.service_args(),
         "--set", f"directory={str(rec_dir)!r}", "--set", "name='killed'", "--set", "flush_s=0.5"],
    )  # fmt: skip
    with site.bus() as bus:
        wait_until(lambda: keys.liveliness(site.name, "recorder") in bus.alive(keys.liveliness(site.name, "*")), 20)
        time.sleep(0.3)
        sent_at: dict[int, float] = {}
        for i in range(250):  # 2.5 s at 100 Hz
            bus.publish(
                keys.task_events(site.name),
                TaskEvent(t_ns=i, participant="p", group="C", task=1, trial=i, kind="progress"),
            )
            sent_at[i] = time.monotonic()
            time.sleep(0.01)
        kill_at = time.monotonic()
        rec.popen.send_signal(signal.SIGKILL)
        rec.popen.wait(5)
    (path,) = sorted(rec_dir.glob("killed-*.mcap"))
    trials = [r.message.trial for r in read_recording(path) if isinstance(r.message, TaskEvent)]
    assert trials, "nothing readable in the killed recorder's file"
    assert trials == sorted(trials) and trials[0] <= 5
    lost_s = kill_at - sent_at[trials[-1]]
    assert lost_s <= 1.0, f"the last readable message was sent {lost_s:.2f} s before the kill"


def test_replay_republishes_a_recording_over_zenoh(site, tmp_path):
    from services.recorder.writer import RecordingWriter

    writer = RecordingWriter(tmp_path, "r", {})
    for i in range(20):
        msg = TaskEvent(t_ns=i, participant="p", group="C", task=1, trial=i, kind="progress")
        writer.write(keys.task_events("recsite"), msg, log_time_ns=1_000_000_000 + i * 10_000_000)
    writer.close()
    site.start_router()
    with site.bus() as bus:
        got = []
        bus.subscribe(keys.task_events(site.name), TaskEvent, lambda k, m: got.append(m.trial))
        result = subprocess.run(
            [sys.executable, "-m", "services.cli", "replay", str(writer.paths[0]), "--speed", "4",
             "--site", site.name, "--connect", site.endpoint],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        wait_until(lambda: len(got) == 20, 10, "replayed messages")
    assert got == list(range(20))
