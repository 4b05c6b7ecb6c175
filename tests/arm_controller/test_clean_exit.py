"""A live arm controller stopped by SIGTERM exits 0 and destroys its Ruckig planners first: kept in the frozen
start-up heap, they outlived the interpreter and nanobind printed a page of "leaked instance" warnings into
every arm controller log."""

import os
import signal
import subprocess
import sys
import time

from tests.integration.harness import REPO


def test_sigterm_exits_cleanly_without_leaked_extension_objects():
    config = str(REPO / "deploy/config/arm_controller.toml")
    argv = [sys.executable, "-m", "services.cli", "arm_controller", "--config", config,
            "--set", "bus.connect=[]", "--set", "bus.listen=[]"]  # fmt: skip
    # as `asa up` starts it: ASA_PARENT_PID makes it watch its launcher (a thread that holds the service context)
    env = {**os.environ, "ASA_PARENT_PID": str(os.getpid())}
    proc = subprocess.Popen(argv, cwd=REPO, env=env, stderr=subprocess.PIPE, text=True)
    lines = []
    deadline = time.monotonic() + 60
    assert proc.stderr is not None
    for line in proc.stderr:  # the service logs to stderr
        lines.append(line)
        if "arm_controller running on site" in line or time.monotonic() > deadline:
            break
    assert any("running on site" in line for line in lines), "".join(lines)
    proc.send_signal(signal.SIGTERM)
    _, rest = proc.communicate(timeout=30)
    assert proc.returncode == 0, rest
    assert "arm_controller stopped" in rest
    assert "leaked" not in rest, rest[:2000]
