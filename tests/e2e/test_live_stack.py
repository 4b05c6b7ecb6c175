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
        # within two trials: once in four runs the estimator did not hold p_adverse above θ for a second in
        # the whole first trial (74 s) of the spell, and the second trial's first episode was refused
        done = wait_until(lambda: [e for e in seen["events"] if e.state == "completed"], 200, "a completed episode")
        episode = done[0]
        pair, other = episode.pair, "right" if episode.pair == "left" else "left"
        assert seen["assist_q"].get(pair), "the assisted pair received trajectory commands"
        relayed_before = seen["relay"][other]
        time.sleep(2.0)
        assert seen["relay"][other] > relayed_before, "the other pair kept relaying"
        wait_until(lambda: any(m.pair == pair and m.mode == "manual" for m in seen["modes"][-20:]), 20,
                   "the assisted pair back in manual")  # fmt: skip
        # the estimates keep coming at 10 Hz (the episode may be over in well under 10 s of them)
        wait_until(lambda: seen["estimates"] > 100, 30, "100 estimates")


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
        after = aborted[0].t_ns

        def reported() -> Health | None:
            h = seen["health"].get("coordinator")
            return h if h is not None and h.t_ns > after and h.extra.get("arm_controller_alive") == 0.0 else None

        h = wait_until(reported, 5, "the coordinator's health reporting the arm controller gone")
        assert np.isfinite(h.loop_lag_p99_ms)


def test_killing_the_estimator_leaves_the_arms_manual_the_coordinator_reports_it_and_a_restart_resumes(site):
    procs = _start(site, group="C")
    with site.bus() as bus:
        seen = _watch(bus, site.name)
        wait_until(lambda: len(bus.alive(keys.liveliness(site.name, "*"))) >= 7, 90, "every service's token")
        wait_until(lambda: seen["estimates"] > 20, 30, "estimates")
        procs["estimator"].popen.send_signal(signal.SIGKILL)
        t_kill = time.time_ns()

        def outage() -> Health | None:
            h = seen["health"].get("coordinator")
            return h if h is not None and h.t_ns > t_kill and "estimator not alive" in h.status else None

        reported = wait_until(outage, 10, "the coordinator reporting the estimator's outage")

        # an episode already under way at the kill (the scripted stress triggers them early) runs to its end; then
        # both pairs are manual (or aligning) and stay so: no estimates, no new episode
        def manual() -> Health | None:
            h = seen["health"].get("arm_controller")
            ok = h is not None and h.t_ns > t_kill
            return h if ok and h.extra["mode_left"] in (0.0, 1.0) and h.extra["mode_right"] in (0.0, 1.0) else None

        wait_until(manual, 40, "both pairs back in manual after the kill")
        triggered = [e for e in seen["events"] if e.state == "triggered" and e.t_ns > reported.t_ns]
        assert triggered == [], "the coordinator opened an episode with the estimator gone"
        before = seen["estimates"]
        site.spawn("estimator2", [sys.executable, "-m", "services.cli", "estimator", "--config",
                                  str(REPO / "deploy/config/estimator.toml"), *site.service_args()])  # fmt: skip
        wait_until(lambda: seen["estimates"] > before + 20, 60, "estimates after the restart")


def test_restarting_the_router_does_not_lose_the_services(site):
    _start(site, group="A")
    with site.bus() as bus:
        seen = _watch(bus, site.name)
        wait_until(lambda: len(bus.alive(keys.liveliness(site.name, "*"))) >= 7, 90, "every service's token")
        router = site.procs[0]
        router.popen.send_signal(signal.SIGTERM)
        router.popen.wait(10)
        site.procs.remove(router)
        site.start_router()
        before = seen["estimates"]
        wait_until(lambda: seen["estimates"] > before + 30, 60, "estimates flowing again through the new router")
        wait_until(lambda: len(bus.alive(keys.liveliness(site.name, "*"))) >= 7, 30, "every token back")
