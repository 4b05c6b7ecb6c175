"""What `asa up` watches while the stack runs: a one-line status and, at the end, the run's summary.

Everything is measured from the bus at the launcher's own session (arrival times on this host):
raw sample → estimate (estimate t_ns − its newest source sample), estimate → trigger, trigger → first
trajectory command, estimate rate, episodes by outcome, relay rate per pair, drops and decode errors per
service, and the share of estimates per category.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, OrderedDict, deque
from dataclasses import dataclass, field

import numpy as np

from common import keys
from common.bus import Bus, Mode
from common.messages import AffectEstimate, AssistEvent, ControlMode, Health, JointCommand, TaskEvent

_MODE_NAMES = ("manual", "aligning", "assist", "holding", "stopped")  # the arm controller's mode_<pair> codes
_MAX_SAMPLES = 20_000  # latency samples kept per stage (bounded: a long run keeps the newest)
SETTLE_S = 5.0  # a service's health reports from its first seconds (model loads, connecting) are not its usage


def percentiles(values: list[float] | deque[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "n": 0}
    arr = np.asarray(values, dtype=np.float64)
    return {
        "p50": round(float(np.percentile(arr, 50)), 3),
        "p99": round(float(np.percentile(arr, 99)), 3),
        "n": len(arr),
    }


@dataclass
class _Usage:
    """A service's CPU and memory over the run, from its health reports once it has settled. Each report's
    cpu_percent covers the time since the one before, so their mean is the run's mean."""

    reports: int = 0
    cpu_sum: float = 0.0
    cpu_max: float = 0.0
    rss_peak_bytes: int = 0

    def add(self, m: Health) -> None:
        self.rss_peak_bytes = max(self.rss_peak_bytes, m.rss_bytes)
        if m.uptime_s < SETTLE_S:
            return
        self.reports += 1
        self.cpu_sum += m.cpu_percent
        self.cpu_max = max(self.cpu_max, m.cpu_percent)

    def mean_cpu(self, fallback: float) -> float:
        return round(self.cpu_sum / self.reports, 1) if self.reports else fallback


@dataclass
class _Episode:
    pair: str
    trigger_arrival: float
    states: list[str] = field(default_factory=list)
    first_command_ms: float | None = None


class StackMonitor:
    """Subscribes on the launcher's bus session; thread-safe reads for the status line and the summary."""

    def __init__(self, bus: Bus, site: str):
        self.site = site
        self._lock = threading.Lock()
        self.t0 = time.monotonic()
        self.task = "—"
        self.progress = 0.0
        self.category = "—"
        self.p_adverse: float | None = None
        self.estimates = 0
        self.unavailable_estimates = 0
        self.category_counts: Counter[str] = Counter()
        self.lat: dict[str, deque[float]] = {
            s: deque(maxlen=_MAX_SAMPLES)
            for s in ("raw_to_estimate", "estimate_to_trigger", "trigger_to_first_command")
        }
        self._estimate_arrivals: OrderedDict[int, float] = OrderedDict()
        self.episodes: dict[str, _Episode] = {}
        self.refusals: Counter[str] = Counter()
        self.aborts: Counter[str] = Counter()
        self.modes: dict[str, str] = {}
        self.health: dict[str, Health] = {}
        self.usage: dict[str, _Usage] = {}
        self.alive: dict[str, bool] = {}
        self.trials_done = 0
        sub = bus.subscribe
        sub(keys.affect(site, "*"), AffectEstimate, self._on_estimate, mode=Mode.FIFO, capacity=256)
        sub(keys.assist_episode(site, "*"), AssistEvent, self._on_episode, mode=Mode.FIFO, capacity=256)
        sub(keys.joint_command(site, "*", "*"), JointCommand, self._on_command, capacity=64)
        sub(keys.control_mode(site, "*"), ControlMode, self._on_mode, mode=Mode.FIFO, capacity=64)
        sub(keys.task_events(site), TaskEvent, self._on_task, mode=Mode.FIFO, capacity=256)
        sub(keys.health(site, "*"), Health, self._on_health, capacity=64)
        bus.watch_liveliness(keys.liveliness(site, "*"), self._on_liveliness)

    def _on_estimate(self, _k: str, m: AffectEstimate) -> None:
        now = time.monotonic()
        with self._lock:
            self.estimates += 1
            if not m.available:
                self.unavailable_estimates += 1
                return
            self.category, self.p_adverse = m.category, m.p_adverse
            self.category_counts[m.category] += 1
            if m.source_t_ns:
                self.lat["raw_to_estimate"].append((m.t_ns - m.source_t_ns) / 1e6)
            self._estimate_arrivals[m.t_ns] = now
            while len(self._estimate_arrivals) > 2000:
                self._estimate_arrivals.popitem(last=False)

    def _on_episode(self, _k: str, m: AssistEvent) -> None:
        now = time.monotonic()
        with self._lock:
            ep = self.episodes.get(m.episode_id)
            if m.state == "triggered":
                ep = self.episodes[m.episode_id] = _Episode(m.pair, now)
                arrival = self._estimate_arrivals.get(m.trigger_t_ns)
                if arrival is not None:
                    self.lat["estimate_to_trigger"].append((now - arrival) * 1e3)
            if ep is None:
                return
            if m.state not in ep.states:
                ep.states.append(m.state)
            if m.state == "refused":
                self.refusals[m.reason or "unspecified"] += 1
            elif m.state == "aborted":
                self.aborts[m.reason or "unspecified"] += 1

    def _on_command(self, _k: str, m: JointCommand) -> None:
        if m.source != "assist" or not m.episode_id:
            return
        now = time.monotonic()
        with self._lock:
            ep = self.episodes.get(m.episode_id)
            if ep is not None and ep.first_command_ms is None:
                ep.first_command_ms = (now - ep.trigger_arrival) * 1e3
                self.lat["trigger_to_first_command"].append(ep.first_command_ms)

    def _on_mode(self, _k: str, m: ControlMode) -> None:
        with self._lock:
            self.modes[m.pair] = m.mode

    def _on_task(self, _k: str, m: TaskEvent) -> None:
        with self._lock:
            self.task = f"T{m.task} trial {m.trial}"
            self.progress = m.progress
            if m.kind == "end":
                self.trials_done += 1

    def _on_health(self, _k: str, m: Health) -> None:
        with self._lock:
            self.health[m.service] = m
            self.usage.setdefault(m.service, _Usage()).add(m)
            if m.service == "arm_controller":  # modes change rarely: the health report carries the current one
                for pair in ("left", "right"):
                    code = m.extra.get(f"mode_{pair}")
                    if code is not None and 0 <= int(code) < len(_MODE_NAMES):
                        self.modes[pair] = _MODE_NAMES[int(code)]

    def _on_liveliness(self, key: str, alive: bool) -> None:
        with self._lock:
            self.alive[key.rsplit("/", 1)[-1]] = alive

    def episode_counts(self) -> dict[str, int]:
        with self._lock:
            eps = list(self.episodes.values())
        return {
            "triggered": len(eps),
            "accepted": sum("accepted" in e.states for e in eps),
            "completed": sum("completed" in e.states for e in eps),
            "refused": sum("refused" in e.states for e in eps),
            "aborted": sum("aborted" in e.states for e in eps),
        }

    def status_line(self) -> str:
        with self._lock:
            pa = "—" if self.p_adverse is None else f"{self.p_adverse:.2f}"
            modes = " ".join(f"{p[0].upper()}:{m}" for p, m in sorted(self.modes.items())) or "—"
            down = [s for s, a in self.alive.items() if not a]
            health = f"{sum(self.alive.values())}/{len(self.alive)} up" + (f" (down: {','.join(down)})" if down else "")
        eps = self.episode_counts()
        return (
            f"{self.task} {100 * self.progress:5.1f}% | affect {self.category} p_adv {pa} | "
            f"episodes {eps['completed']}/{eps['triggered']} done, {eps['refused']} refused | arms {modes} | {health}"
        )

    def summary(self, elapsed_s: float) -> dict:
        eps = self.episode_counts()
        with self._lock:
            total = sum(self.category_counts.values())
            proportions = {c: round(100 * n / total, 1) for c, n in self.category_counts.items()} if total else {}
            services = {
                name: {
                    "rss_mb": round(h.rss_bytes / 1e6, 1),
                    "rss_mb_peak": round(max(self.usage[name].rss_peak_bytes, h.rss_bytes) / 1e6, 1),
                    "cpu_percent": self.usage[name].mean_cpu(h.cpu_percent),  # the run's mean (DESIGN §7)
                    "cpu_percent_max": max(self.usage[name].cpu_max, h.cpu_percent),
                    "drops": sum(h.drops.values()),
                    "decode_errors": sum(h.decode_errors.values()),
                    "loop_lag_p99_ms": h.loop_lag_p99_ms,
                }
                for name, h in sorted(self.health.items())
            }
            arm = self.health.get("arm_controller")
            relay = {
                k.removeprefix("relay_hz_"): v
                for k, v in (arm.extra.items() if arm else ())
                if k.startswith("relay_hz_")
            }
            return {
                "duration_s": round(elapsed_s, 1),
                "trials_completed": self.trials_done,
                "episodes": {**eps, "refusal_reasons": dict(self.refusals), "abort_reasons": dict(self.aborts)},
                "estimates": {
                    "published": self.estimates,
                    "unavailable": self.unavailable_estimates,
                    "rate_hz": round(self.estimates / elapsed_s, 2) if elapsed_s > 0 else 0.0,
                },
                "latency_ms": {stage: percentiles(v) for stage, v in self.lat.items()},
                "relay_hz": relay,
                "services": services,
                "state_proportions_percent": proportions,
            }


def format_summary(s: dict) -> str:
    eps = s["episodes"]
    lines = [
        f"ran {s['duration_s']} s, {s['trials_completed']} trials completed",
        f"episodes: {eps['triggered']} triggered, {eps['completed']} completed, "
        f"{eps['refused']} refused, {eps['aborted']} aborted",
    ]
    for kind in ("refusal_reasons", "abort_reasons"):
        for reason, n in eps[kind].items():
            lines.append(f"  {kind.split('_')[0]}: {n}× {reason}")
    e = s["estimates"]
    lines.append(f"estimates: {e['published']} published ({e['unavailable']} flagged unavailable), {e['rate_hz']} Hz")
    for stage, p in s["latency_ms"].items():
        lines.append(f"latency {stage}: p50 {p['p50']} ms, p99 {p['p99']} ms (n={p['n']})")
    if s["relay_hz"]:
        lines.append("relay: " + ", ".join(f"{pair} {hz:.0f} Hz" for pair, hz in s["relay_hz"].items()))
    for name, h in s["services"].items():
        lines.append(
            f"  {name}: {h['rss_mb']} MB (peak {h['rss_mb_peak']}), {h['cpu_percent']}% CPU mean "
            f"(max {h['cpu_percent_max']}% in a report), {h['drops']} dropped, {h['decode_errors']} undecodable"
        )
    if s.get("recording"):
        lines.append(f"recording: {s['recording']}")
    if s["state_proportions_percent"]:
        lines.append(
            "estimated state proportions: " + ", ".join(f"{c} {v}%" for c, v in s["state_proportions_percent"].items())
        )
    return "\n".join(lines)
