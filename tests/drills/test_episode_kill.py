"""Drill: the coordinator killed during an assist episode (full sim stack, every service its own process).
Measured: when the arm controller aborts the episode, what the assisted pair does, when it is manual again,
and that the other pair kept relaying."""

from __future__ import annotations

import signal
import time

import pytest

from common import keys
from tests.e2e.test_live_stack import _start, _watch
from tests.integration.harness import wait_until

# also `slow`: the full stack; CI leaves it out (an episode can be refused for joint limits, see the closing note)
pytestmark = [pytest.mark.drill, pytest.mark.slow]


def test_the_coordinator_killed_mid_episode_the_arm_controller_aborts_and_hands_the_pair_back(site):
    procs = _start(site)
    with site.bus() as bus:
        seen = _watch(bus, site.name)
        wait_until(lambda: len(bus.alive(keys.liveliness(site.name, "*"))) >= 7, 90, "every service's token")
        running = wait_until(
            lambda: [e for e in seen["events"] if e.state in ("accepted", "running")], 120, "an episode"
        )
        episode, pair = running[0].episode_id, running[0].pair
        other = "right" if pair == "left" else "left"
        relayed = seen["relay"][other]
        n_kill = len(seen["modes"])
        procs["coordinator"].popen.send_signal(signal.SIGKILL)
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
        assert aborted[0].reason.startswith("coordinator_lost"), aborted[0].reason
        assert seen["relay"][other] > relayed, "the other pair kept relaying"
        path = " → ".join(dict.fromkeys(modes_after))
        print(f"drill: coordinator killed mid-episode → arm controller aborted after {t_abort:.2f} s "
              f"({aborted[0].reason!r}); assisted pair: {path}, manual after {t_manual:.2f} s; "
              f"the other pair relayed {seen['relay'][other] - relayed} slave commands meanwhile")  # fmt: skip
