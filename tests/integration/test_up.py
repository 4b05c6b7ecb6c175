"""`asa up`: starts the profile, waits for liveliness, stops cleanly with exit 0, leaves no process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tests.integration.harness import REPO, free_port

ROUTER_ONLY = str(Path(__file__).with_name("profiles") / "router_only.toml")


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
        [
            sys.executable,
            "-m",
            "services.cli",
            "up",
            "--profile",
            ROUTER_ONLY,
            "--for",
            "2",
            "--port",
            str(port),
            "--runs-dir",
            str(tmp_path),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "up: router" in result.stdout
    (run_dir,) = list(tmp_path.iterdir())
    assert "router stopped" in (run_dir / "router.log").read_text()
    import json

    summary = json.loads((run_dir / "summary.json").read_text())
    for field in ("episodes", "estimates", "latency_ms", "recording", "services"):
        assert field in summary
    assert summary["episodes"]["triggered"] == 0 and "rate_hz" in summary["estimates"]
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


def test_ctrl_c_stops_up_cleanly_with_exit_zero(tmp_path):
    import signal
    import time

    port = free_port()
    argv = [
        sys.executable,
        "-m",
        "services.cli",
        "up",
        "--profile",
        ROUTER_ONLY,
        "--port",
        str(port),
        "--runs-dir",
        str(tmp_path),
    ]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 60
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if "up: router" in line:
            break
    else:
        proc.kill()
        raise AssertionError("asa up did not come up:\n" + "".join(lines))
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, "".join(lines) + out
    assert "stopped; exit codes {'router': 0}" in out
    assert _processes_mentioning(f"127.0.0.1:{port}") == []
