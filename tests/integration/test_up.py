"""`asa up`: starts the profile, waits for liveliness, stops cleanly with exit 0, leaves no process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tests.integration.harness import REPO, free_port


def _processes_mentioning(text: str) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmdline:
            pids.append(int(entry.name))
    return pids


def test_up_for_a_few_seconds_exits_zero_and_leaves_no_orphans(tmp_path):
    port = free_port()
    result = subprocess.run(
        [sys.executable, "-m", "services.cli", "up", "--for", "2", "--port", str(port), "--runs-dir", str(tmp_path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "up: router" in result.stdout
    (run_dir,) = list(tmp_path.iterdir())
    assert "router stopped" in (run_dir / "router.log").read_text()
    assert _processes_mentioning(f"127.0.0.1:{port}") == []


def test_up_refuses_a_router_port_in_use(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "services.cli",
                "up",
                "--for",
                "1",
                "--port",
                str(port),
                "--runs-dir",
                str(tmp_path),
            ],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=30,
        )
    assert result.returncode == 2
    assert f"tcp/127.0.0.1:{port} is in use" in result.stderr
