"""Shared fixtures: `site` runs real Zenoh processes on a free loopback port (see tests/integration/harness.py)."""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.integration.harness import Site, free_port


@pytest.fixture
def site(tmp_path: Path) -> Iterator[Site]:
    s = Site(f"it{os.getpid()}", free_port(), tmp_path, [])
    yield s
    for proc in reversed(s.procs):
        if proc.popen.poll() is None:
            proc.popen.send_signal(signal.SIGTERM)
            try:
                proc.popen.wait(5)
            except subprocess.TimeoutExpired:
                proc.popen.kill()
                proc.popen.wait()
