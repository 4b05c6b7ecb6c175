"""`asa trial`: what each action publishes, what it refuses, and that it arrives over a live Zenoh router."""

import argparse
import signal
import subprocess
import sys
import time

import pytest

from common import keys
from common.bus import open_zenoh
from common.config import BusConfig
from common.messages import OperatorStop, TaskEvent
from services.coordinator import console
from tests.integration.harness import REPO, free_port, wait_for_port

TRIAL = ["--participant", "P07", "--group", "C", "--task", "2", "--trial", "3"]


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="asa trial")
    console.add_arguments(parser)
    return parser.parse_args(argv)


@pytest.mark.parametrize("action", ["start", "end", "error", "exit"])
def test_trial_actions_publish_a_task_event_for_the_trial(action):
    key, msg = console.trial_message(parse(action, *TRIAL, "--detail", "why", "--site", "lab"), 5)
    assert key == keys.task_events("lab")
    assert isinstance(msg, TaskEvent)
    assert (msg.participant, msg.group, msg.task, msg.trial, msg.kind) == ("P07", "C", 2, 3, action)
    assert (msg.t_ns, msg.detail, msg.success) == (5, "why", None)


def test_end_carries_the_result():
    _, msg = console.trial_message(parse("end", *TRIAL, "--result", "failure"), 1)
    assert msg.success is False
    _, msg = console.trial_message(parse("end", *TRIAL, "--result", "success"), 1)
    assert msg.success is True


def test_stop_publishes_an_operator_stop_and_release_lifts_it():
    key, msg = console.trial_message(parse("stop", "--detail", "participant asked"), 1)
    assert key == keys.operator_stop("sim")
    assert isinstance(msg, OperatorStop)
    assert (msg.source, msg.active, msg.reason) == ("experimenter console", True, "participant asked")
    _, release = console.trial_message(parse("stop", "--release"), 2)
    assert (release.source, release.active) == ("experimenter console", False)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["start", "--participant", "P07", "--task", "1"], "'start' needs --group, --trial"),
        (["error", *TRIAL, "--result", "success"], "--result applies to 'end' only"),
        (["exit", *TRIAL, "--release"], "--release applies to 'stop' only"),
        (["start", "--participant", "P07", "--group", "C", "--task", "0", "--trial", "1"], "count from 1"),
    ],
)
def test_incomplete_or_inconsistent_invocations_are_refused(argv, message, capsys):
    with pytest.raises(ValueError, match=message):
        console.trial_message(parse(*argv), 1)
    assert console.run(parse(*argv)) == 2
    assert message in capsys.readouterr().err


def test_trial_events_reach_a_subscriber_through_a_live_router():
    port = free_port()
    endpoint, site = f"tcp/127.0.0.1:{port}", f"console{port}"
    router = subprocess.Popen(
        [sys.executable, "-m", "services.cli", "router", "--set", f"bus.site={site!r}", "--set",
         f'bus.listen=["{endpoint}"]'],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        wait_for_port(port)
        bus = open_zenoh(BusConfig(site=site, connect=[endpoint], listen=["tcp/127.0.0.1:0"]))
        got: list[object] = []
        bus.subscribe(keys.task_events(site), TaskEvent, lambda k, m: got.append(m))
        bus.subscribe(keys.operator_stop(site), OperatorStop, lambda k, m: got.append(m))
        bus.liveliness_token(keys.liveliness(site, "coordinator"))
        link = ["--site", site, "--connect", endpoint, "--linger-s", "0.1"]
        assert console.run(parse("start", *TRIAL, *link)) == 0
        assert console.run(parse("stop", *link)) == 0
        deadline = time.monotonic() + 5.0
        while len(got) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        bus.close()
        assert [type(m).__name__ for m in got] == ["TaskEvent", "OperatorStop"]
        assert got[0].kind == "start" and got[0].participant == "P07"
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(10)


def test_no_router_is_one_line_and_exit_code_1(capsys):
    argv = ["start", *TRIAL, "--site", "nobody", "--connect", f"tcp/127.0.0.1:{free_port()}"]
    assert console.run(parse(*argv)) == 1
    assert "cannot reach tcp/127.0.0.1:" in capsys.readouterr().err
