"""Real Zenoh processes on a free loopback port: a router and services as subprocesses (test harness)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from common.bus import open_zenoh
from common.config import BusConfig
from services.bench.loopback import free_port, wait_for_port

__all__ = ["REPO", "Proc", "Site", "free_port", "wait_for_port", "wait_until"]

REPO = Path(__file__).resolve().parents[2]
ECHO = Path(__file__).with_name("echo_service.py")


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen
    log: Path

    def tail(self) -> str:
        return self.log.read_text(errors="replace")[-3000:]


@dataclass
class Site:
    name: str
    port: int
    tmp: Path
    procs: list[Proc]

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"

    def spawn(self, name: str, argv: list[str], env: dict[str, str] | None = None) -> Proc:
        log = self.tmp / f"{name}.log"
        popen = subprocess.Popen(
            argv,
            cwd=REPO,
            stdout=log.open("wb"),
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=dict(os.environ, PYTHONPATH=str(REPO), **(env or {})),
        )
        proc = Proc(name, popen, log)
        self.procs.append(proc)
        return proc

    def service_args(self, name: str | None = None) -> list[str]:
        args = ["--set", f"bus.site={self.name!r}", "--set", f'bus.connect=["{self.endpoint}"]']
        args += ["--set", "runtime.health_period_s=0.2", "--set", "bus.lease_ms=1000"]
        if name:
            args += ["--set", f"runtime.name={name!r}"]
        return args

    def start_router(self) -> Proc:
        proc = self.spawn(
            "router",
            [
                sys.executable,
                "-m",
                "services.cli",
                "router",
                "--set",
                f"bus.site={self.name!r}",
                "--set",
                f'bus.listen=["{self.endpoint}"]',
                "--set",
                "bus.lease_ms=1000",
            ],
        )
        wait_for_port(self.port)
        return proc

    def start_echo(self, role: str) -> Proc:
        return self.spawn(role, [sys.executable, str(ECHO), role, *self.service_args()])

    def bus(self):
        return open_zenoh(BusConfig(site=self.name, connect=[self.endpoint], listen=["tcp/127.0.0.1:0"], lease_ms=1000))


def wait_until(predicate, timeout_s: float = 10.0, what: str = "condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
