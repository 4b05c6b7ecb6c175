"""The periodic health message: rates, drops, decode errors, loop lag, RSS and CPU of the process."""

from __future__ import annotations

import hashlib
import os
import resource
import socket
from collections import deque

import msgspec

from common import keys
from common.messages import Health
from common.runtime.service import Service, ServiceContext
from common.time import NS_PER_S

_PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_bytes() -> int:
    """Current resident set size of this process."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * _PAGE
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def peak_rss_bytes(pid: int | None = None) -> int:
    """Peak resident set size (VmHWM) of this process, or of process `pid`, since its program started.

    getrusage's ru_maxrss is not that for a process started by another: it keeps the high-water mark across
    exec, so a child forked from a 300 MB parent reports 300 MB whatever it uses itself."""
    try:
        with open(f"/proc/{'self' if pid is None else pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    if pid is not None:
        raise ProcessLookupError(f"no peak RSS for process {pid}: it has exited or /proc is not there")
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def cpu_seconds(pid: int | None = None) -> float:
    """User + system CPU seconds of this process, or of process `pid` (/proc/PID/stat, fields 14 and 15)."""
    if pid is None:
        t = os.times()
        return t.user + t.system
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class LoopLag:
    """How late timers ran, over a bounded window of recent samples."""

    def __init__(self, window: int = 1000):
        self._lags_ms: deque[float] = deque(maxlen=window)

    def add(self, lag_ns: int) -> None:
        self._lags_ms.append(max(0, lag_ns) / 1e6)

    def p99_and_max(self) -> tuple[float, float]:
        if not self._lags_ms:
            return 0.0, 0.0
        ordered = sorted(self._lags_ms)
        return ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))], ordered[-1]


class HealthReporter:
    """Publishes `Health` every period on `asa/<site>/health/<service>/report`."""

    def __init__(self, ctx: ServiceContext, service: Service, lag: LoopLag, period_s: float):
        self._ctx = ctx
        self._service = service
        self._lag = lag
        self._key = keys.health(ctx.site, ctx.name)
        self._pub = ctx.publisher(self._key, Health)
        self._t0_ns = ctx.now_ns()
        self._last_ns = self._t0_ns
        self._last_cpu = cpu_seconds()
        self._last = ctx.bus.stats.snapshot()
        self._host = socket.gethostname()
        self._config_sha = hashlib.sha256(msgspec.json.encode(service.config)).hexdigest()[:16]
        self.last: Health | None = None
        ctx.every(period_s, self.report)

    def report(self, now_ns: int) -> None:
        stats = self._ctx.bus.stats.snapshot()
        dt = max(1e-9, (now_ns - self._last_ns) / NS_PER_S)
        cpu = cpu_seconds()
        p99, worst = self._lag.p99_and_max()

        def rates(kind: str) -> dict[str, float]:
            prev = self._last[kind]
            return {k: round((v - prev.get(k, 0)) / dt, 3) for k, v in stats[kind].items() if k != self._key}

        extra = dict(self._service.health_extra())
        extra["handler_errors"] = float(self._ctx.handler_errors)
        if stats["invalid"]:  # messages refused by input validation (BusConfig.validate), all keys together
            extra["invalid_messages"] = float(sum(stats["invalid"].values()))
        if stats["thinned"]:  # samples skipped by rate-limited subscriptions (max_rate_hz), by design
            extra["thinned_messages"] = float(sum(stats["thinned"].values()))
        msg = Health(
            t_ns=now_ns,
            service=self._ctx.name,
            host=self._host,
            pid=os.getpid(),
            uptime_s=(now_ns - self._t0_ns) / NS_PER_S,
            rss_bytes=rss_bytes(),
            cpu_percent=round(100.0 * (cpu - self._last_cpu) / dt, 2),
            loop_lag_p99_ms=round(p99, 3),
            loop_lag_max_ms=round(worst, 3),
            rx_rate_hz=rates("rx"),
            tx_rate_hz=rates("tx"),
            drops=stats["drops"],
            decode_errors=stats["decode_errors"],
            extra=extra,
            status=self._service.health_status(),
            config_sha256=self._config_sha,
            info=dict(self._service.health_info()),
        )
        self._pub.put(msg)
        self.last = msg
        self._last, self._last_ns, self._last_cpu = stats, now_ns, cpu
