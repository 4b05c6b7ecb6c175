"""A lab-local TLS router (deploy/lab-local/router.toml) as a subprocess, and TLS clients by host role."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from common.bus import Bus, open_zenoh
from common.config import BusConfig, TlsConfig
from tests.integration.harness import REPO, free_port, wait_for_port

CERTS_SH = REPO / "deploy" / "certs.sh"
ACL_AUDIT_LOG = "warn,zenoh::net::routing::interceptor::access_control=trace"


def make_certs(out: Path) -> Path:
    subprocess.run(["bash", str(CERTS_SH), str(out)], check=True, capture_output=True, timeout=60)
    return out


def tls_for(certs: Path, role: str, ca: Path | None = None) -> TlsConfig:
    return TlsConfig(
        root_ca=str(ca or certs / "lab-ca.pem"), cert=str(certs / f"{role}.pem"), key=str(certs / f"{role}.key")
    )


@dataclass
class TlsRouter:
    site: str
    port: int
    certs: Path
    popen: subprocess.Popen
    log: Path

    @property
    def endpoint(self) -> str:
        return f"tls/127.0.0.1:{self.port}"

    def client(self, role: str, certs: Path | None = None, **bus: object) -> Bus:
        """A Zenoh client session holding `role`'s certificate (from `certs`, default the lab CA's)."""
        tls = tls_for(certs or self.certs, role, ca=self.certs / "lab-ca.pem")
        cfg = BusConfig(
            site=self.site, mode="client", connect=[self.endpoint], listen=[], lease_ms=1000, tls=tls, **bus
        )
        return open_zenoh(cfg)

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self) -> None:
        if self.popen.poll() is None:
            self.popen.terminate()
            try:
                self.popen.wait(5)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()


def start_tls_router(certs: Path, log: Path, site: str) -> TlsRouter:
    """The lab-local router config as shipped, on a free port, with the certificates in `certs`."""
    port = free_port()
    tls = f'{{ root_ca = "{certs}/lab-ca.pem", cert = "{certs}/router.pem", key = "{certs}/router.key" }}'
    argv = [sys.executable, "-m", "services.cli", "router", "--config", str(REPO / "deploy/lab-local/router.toml")]
    for pair in (f"bus.site={site!r}", f'bus.listen=["tls/127.0.0.1:{port}"]', f"bus.tls={tls}",
                 f"bus.zenoh_log={ACL_AUDIT_LOG!r}", "bus.lease_ms=1000"):  # fmt: skip
        argv += ["--set", pair]
    popen = subprocess.Popen(argv, cwd=REPO, stdout=log.open("wb"), stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    router = TlsRouter(site, port, certs, popen, log)
    try:
        wait_for_port(port)
    except TimeoutError:
        router.stop()
        raise AssertionError(f"the TLS router did not start:\n{router.log_text()[-3000:]}") from None
    return router


def put_until(put: Callable[[], None], done: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    """Repeats `put` until `done` (a new subscription takes a moment to reach the router)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        put()
        time.sleep(0.05)
        if done():
            return True
    return False
