"""Child processes of `asa up`: spawn with logs under runs/<timestamp>/, stop in reverse order, no orphans."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from common.config import EXIT_CONFIG
from services.launcher.profile import Profile, ServiceEntry

log = logging.getLogger("asa.up")

REPO_ROOT = Path(__file__).resolve().parents[2]


@dataclass
class Child:
    entry: ServiceEntry
    argv: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    log_file: IO[bytes] | None = None
    exits: list[int] = field(default_factory=list)
    restarts: int = 0
    reported: bool = False

    @property
    def name(self) -> str:
        return self.entry.name

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None


def child_argv(
    entry: ServiceEntry, profile: Profile, router_endpoint: str, up_values: dict[str, object] | None = None
) -> list[str]:
    argv = [sys.executable, "-m", "services.cli", *(entry.command or [entry.name])]
    if entry.config:
        argv += ["--config", str(REPO_ROOT / entry.config)]
    argv += ["--set", f"bus.site={profile.site!r}"]
    if entry.name == "router":
        argv += ["--set", f'bus.listen=["{router_endpoint}"]']
    else:
        argv += ["--set", f'bus.connect=["{router_endpoint}"]']
    for field_name, option in entry.from_up.items():
        value = (up_values or {}).get(option)
        if value is not None:
            argv += ["--set", f"{field_name}={value!r}" if isinstance(value, str) else f"{field_name}={value}"]
    return argv + list(entry.args)


class Supervisor:
    """Owns the children: a child notices its parent's death (ASA_PARENT_PID) and stops itself."""

    def __init__(
        self, profile: Profile, run_dir: Path, router_endpoint: str, up_values: dict[str, object] | None = None
    ):
        self.profile = profile
        self.run_dir = run_dir
        values = {"run_dir": str(run_dir), **(up_values or {})}
        self.children = [
            Child(e, child_argv(e, profile, router_endpoint, values), run_dir / f"{e.name}.log")
            for e in profile.services
        ]

    def spawn(self, child: Child) -> None:
        env = dict(os.environ, ASA_PARENT_PID=str(os.getpid()), PYTHONUNBUFFERED="1")
        child.log_file = open(child.log_path, "ab")  # noqa: SIM115 - kept open for the child's lifetime
        child.proc = subprocess.Popen(
            child.argv,
            cwd=REPO_ROOT,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=child.log_file,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops children in order
        )
        log.debug("started %s (pid %d): %s", child.name, child.proc.pid, " ".join(child.argv))

    def start_all(self) -> None:
        for child in self.children:
            self.spawn(child)

    def exited(self) -> list[Child]:
        """Children that ended since the last call (their exit codes are appended to `exits`)."""
        out = []
        for child in self.children:
            if child.proc is not None and child.proc.poll() is not None and not child.reported:
                child.reported = True
                child.exits.append(child.proc.returncode)
                out.append(child)
        return out

    def restart(self, child: Child) -> bool:
        """Restart=on-failure: starts a child that died with a non-zero code again, within the profile's limit."""
        code = child.exits[-1] if child.exits else 0
        if code == EXIT_CONFIG:
            log.error("%s refused its configuration (exit code %d; its log says why): not restarted", child.name, code)
            return False
        if self.profile.restart != "on-failure" or code == 0 or child.restarts >= self.profile.max_restarts:
            return False
        if child.log_file is not None:
            child.log_file.close()
        time.sleep(self.profile.restart_delay_s)
        child.restarts += 1
        child.reported = False
        self.spawn(child)
        log.warning("restarted %s (exit code %s; restart %d of %d)", child.name, code, child.restarts,
                    self.profile.max_restarts)  # fmt: skip
        return True

    def stop_all(self) -> dict[str, int | None]:
        """SIGTERM services in reverse start order (router last), SIGKILL whatever outlives the timeout."""
        codes: dict[str, int | None] = {}
        order = sorted(self.children, key=lambda c: c.name == "router")
        for group in ([c for c in order if c.name != "router"], [c for c in order if c.name == "router"]):
            for child in group:
                if child.running():
                    child.proc.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + self.profile.stop_timeout_s
            for child in group:
                if child.proc is None:
                    continue
                try:
                    child.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    log.warning("%s did not stop within %.1f s; killing it", child.name, self.profile.stop_timeout_s)
                    os.killpg(child.proc.pid, signal.SIGKILL)
                    child.proc.wait()
                codes[child.name] = child.proc.returncode
                if child.log_file is not None:
                    child.log_file.close()
        return codes

    def log_tail(self, child: Child, lines: int = 15) -> str:
        try:
            return "\n".join(child.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return "(no log)"
