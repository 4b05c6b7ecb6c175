"""End to end over real Zenoh: every service as its own process through a router, on the simulator.

Marked e2e (`deploy/test.sh -m e2e`): each starts seven processes and runs a simulated session for a minute.
"""

from __future__ import annotations

import signal
import sys
import time

import numpy as np
import pytest

from common import keys
from common.messages import AffectEstimate, AssistEvent, ControlMode, Health, JointCommand
from tests.integration.harness import REPO, wait_until

pytestmark = pytest.mark.e2e

SERVICES = ("arm_controller", "perception", "estimator", "coordinator", "sensor_hub")
SCRIPTED = "scripted_states=[{from_s = 6.0, to_s = 90.0, state = 'stressed'}]"


def _start(site, group: str = "C") -> dict:
    site.start_router()
    procs = {}
    for name in SERVICES:
        procs[name] = site.spawn(
            name, [sys.executable, "-m", "services.cli", name, "--config", str(REPO / f"deploy/config/{name}.toml"),
                   *site.service_args()],
        )  # fmt: skip
    procs["sim"] = site.spawn(
        "sim", [sys.executable, "-m", "services.cli", "sim", "run", "--config", str(REPO / "deploy/config/sim.toml"),
                *site.service_args(), "--set", f"group={group!r}", "--set", SCRIPTED, "--set", "tasks=[1]"],
    )  # fmt: skip
    return procs


def _watch(bus, site_name: str) -> dict:
    seen: dict = {
        "events": [],
        "modes": [],
        "estimates": 0,
        "assist_q": {},
        "relay": {"left": 0, "right": 0},
        "health": {},
    }
    bus.subscribe(keys.assist_episode(site_name, "*"), AssistEvent, lambda k, m: seen["events"].append(m))
    bus.subscribe(keys.control_mode(site_name, "*"), ControlMode, lambda k, m: seen["modes"].append(m))
    bus.subscribe(
        keys.affect(site_name, "*"), AffectEstimate, lambda k, m: seen.__setitem__("estimates", seen["estimates"] + 1)
    )
    bus.subscribe(keys.health(site_name, "*"), Health, lambda k, m: seen["health"].__setitem__(m.service, m))

    def on_cmd(_k: str, m: JointCommand) -> None:
        if m.role == "slave" and m.source == "relay":
            seen["relay"][m.pair] += 1
        if m.source == "assist":
            seen["assist_q"].setdefault(m.pair, []).append(m.q)

    bus.subscribe(keys.joint_command(site_name, "*", "*"), JointCommand, on_cmd, capacity=256)
    return seen


def test_a_scripted_adverse_spell_runs_an_assist_on_one_pair_while_the_other_relays(site):
    _start(site)
    with site.bus() as bus:
        seen = _watch(bus, site.name)
        wait_until(lambda: len(bus.alive(keys.liveliness(site.name, "*"))) >= 7, 90, "every service's token")
        done = wait_until(lambda: [e for e in seen["events"] if e.state == "completed"], 120, "a completed episode")
        episode = done[0]
        pair, other = episode.pair, "right" if episode.pair == "left" else "left"
        assert seen["assist_q"].get(pair), "the assisted pair received trajectory commands"
        relayed_before = seen["relay"][other]
        time.sleep(2.0)
        assert seen["relay"][other] > relayed_before, "the other pair kept relaying"
        wait_until(lambda: any(m.pair == pair and m.mode == "manual" for m in seen["modes"][-20:]), 20,
                   "the assisted pair back in manual")  # fmt: skip
        assert seen["estimates"] > 100


def test_killing_the_arm_controller_mid_episode_aborts_it_and_the_coordinator_says_why(site):
    procs = _start(site)
    with site.bus() as bus:
        seen = _watch(bus, site.name)
        wait_until(lambda: len(bus.alive(keys.liveliness(site.name, "*"))) >= 7, 90, "every service's token")
        running = wait_until(
            lambda: [e for e in seen["events"] if e.state in ("accepted", "running")], 120, "an episode"
        )
        procs["arm_controller"].popen.send_signal(signal.SIGKILL)
        aborted = wait_until(
            lambda: [e for e in seen["events"] if e.state == "aborted" and e.source == "coordinator"
                     and e.episode_id == running[0].episode_id], 15, "the coordinator's abort",
        )  # fmt: skip
        assert "arm_controller" in aborted[0].reason
        h = wait_until(lambda: seen["health"].get("coordinator"), 5, "coordinator health")
        assert h.extra.get("arm_controller_alive") == 0.0 or "arm_controller" in h.status
        assert np.isfinite(h.loop_lag_p99_ms)
