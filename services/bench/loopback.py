"""Loopback helpers shared by the benchmarks and the integration tests: a free port, waiting for a listener or a
service's liveliness token, stopping a service's subprocess."""

from __future__ import annotations

import signal
import socket
import subprocess
import time

from common.runtime.health import peak_rss_bytes


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout_s: float = 15.0) -> None:
    """Returns once something accepts connections on 127.0.0.1:port; raises TimeoutError after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout_s} s")


def wait_alive(bus, key: str, timeout_s: float) -> bool:
    """Whether the liveliness token `key` appears on `bus` within `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if bus.alive(key, timeout_s=0.5):
            return True
        time.sleep(0.05)
    return False


def stop_child(proc: subprocess.Popen) -> int:
    """The child's peak RSS (its VmHWM), then SIGTERM, waiting for it to exit (SIGKILL after 10 s)."""
    peak = peak_rss_bytes(proc.pid)
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return peak
