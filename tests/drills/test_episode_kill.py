"""Drill: the coordinator killed during an assist episode, on the full sim stack run by `asa up` (every service
its own process, Restart=on-failure). Measured: when the arm controller aborts the episode, what the assisted
pair does, when it is manual again, that the other pair kept relaying, and when the restarted coordinator is
back (it opens episodes again from the next trial start: it does not learn a trial already running)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common import keys
from common.bus import open_zenoh
from common.config import BusConfig
from tests.drills.test_drills import _pid_of
from tests.e2e.test_live_stack import _watch
from tests.integration.harness import REPO, free_port, wait_until

# also `slow`: the full stack; CI leaves it out (an episode can be refused for joint limits, see the closing note)
pytestmark = [pytest.mark.drill, pytest.mark.slow]
PROFILE = str(Path(__file__).with_name("profiles") / "episode.toml")


def test_the_coordinator_killed_mid_episode_is_restarted_and_the_arm_controller_hands_the_pair_back(tmp_path):
    port = free_port()
    argv = [sys.executable, "-m", "services.cli", "up", "--profile", PROFILE, "--for", "75", "--port", str(port),
            "--runs-dir", str(tmp_path)]  # fmt: skip
    up = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with open_zenoh(BusConfig(site="drill", connect=[f"tcp/127.0.0.1:{port}"], lease_ms=1000)) as bus:
            seen = _watch(bus, "drill")
            running = wait_until(
                lambda: [e for e in seen["events"] if e.state in ("accepted", "running")], 120, "an episode"
            )
            episode, pair = running[0].episode_id, running[0].pair
            other = "right" if pair == "left" else "left"
            relayed, n_kill = seen["relay"][other], len(seen["modes"])
            os.kill(_pid_of("services.cli coordinator"), signal.SIGKILL)
            t_kill = time.monotonic()
            aborted = wait_until(
                lambda: [e for e in seen["events"] if e.state == "aborted" and e.episode_id == episode
                         and e.source == "arm_controller"], 15, "the arm controller's abort",
            )  # fmt: skip
            t_abort = time.monotonic() - t_kill

            def after_kill() -> list[str]:
                return [m.mode for m in seen["modes"][n_kill:] if m.pair == pair]

            try:
                wait_until(lambda: "manual" in after_kill(), 20, "the assisted pair back in manual")
            except AssertionError as exc:
                raise AssertionError(f"{exc}; the pair went {after_kill()}") from None
            t_manual = time.monotonic() - t_kill
            modes_after = after_kill()
            token = keys.liveliness("drill", "coordinator")
            wait_until(lambda: token in bus.alive(keys.liveliness("drill", "*")), 30, "the restarted coordinator")
            t_back = time.monotonic() - t_kill
            health = wait_until(
                lambda: (h := seen["health"].get("coordinator")) is not None and h.t_ns > aborted[0].t_ns and h,
                10, "the restarted coordinator's health",
            )  # fmt: skip
            trial_active = health.extra.get("trial_active")
            assert seen["relay"][other] > relayed, "the other pair kept relaying"
    finally:
        out, _ = up.communicate(timeout=120)
    assert aborted[0].reason.startswith("coordinator_lost"), aborted[0].reason
    assert up.returncode == 0, out[-3000:]
    assert "restarted coordinator (exit code -9; restart 1 of 5)" in out
    summary = json.loads(next(tmp_path.glob("*/summary.json")).read_text())
    assert summary["restarts"] == {"coordinator": 1}
    path = " → ".join(dict.fromkeys(modes_after))
    print(f"drill: coordinator killed mid-episode → arm controller aborted after {t_abort:.2f} s "
          f"({aborted[0].reason!r}); assisted pair: {path}, manual after {t_manual:.2f} s; the other pair relayed "
          f"{seen['relay'][other] - relayed} slave commands meanwhile; coordinator restarted and alive after "
          f"{t_back:.1f} s; its trial_active = {trial_active} (it learns the trial at the next start)")  # fmt: skip
