"""Restart=on-failure in `asa up`: which exits restart a child, and how often (real child processes)."""

from __future__ import annotations

import sys
import time

import pytest

from common.config import ConfigError
from services.launcher.profile import Profile, ServiceEntry, load_profile
from services.launcher.supervisor import Child, Supervisor


def _supervisor(tmp_path, exit_code: int, **policy) -> tuple[Supervisor, Child]:
    profile = Profile(site="t", services=[ServiceEntry(name="router")], restart_delay_s=0.0, **policy)
    sup = Supervisor(profile, tmp_path, "tcp/127.0.0.1:1")
    child = Child(ServiceEntry(name="flaky"), [sys.executable, "-c", f"raise SystemExit({exit_code})"],
                  tmp_path / "flaky.log")  # fmt: skip
    sup.children = [child]
    return sup, child


def _wait_exit(sup: Supervisor) -> Child:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        ended = sup.exited()
        if ended:
            return ended[0]
        time.sleep(0.02)
    raise AssertionError("child did not exit")


def test_a_child_that_fails_is_restarted_up_to_the_limit_then_left_down(tmp_path):
    sup, child = _supervisor(tmp_path, 3, max_restarts=2)
    sup.start_all()
    restarted = [sup.restart(_wait_exit(sup)) for _ in range(3)]
    assert restarted == [True, True, False]
    assert child.exits == [3, 3, 3]
    assert child.restarts == 2


def test_a_clean_exit_or_restart_no_is_not_restarted(tmp_path):
    sup, child = _supervisor(tmp_path, 0)
    sup.start_all()
    assert sup.restart(_wait_exit(sup)) is False
    sup, child = _supervisor(tmp_path, 1, restart="no")
    sup.start_all()
    assert sup.restart(_wait_exit(sup)) is False
    assert child.restarts == 0


def test_an_unknown_restart_policy_is_refused_at_load(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('site = "x"\nrestart = "always"\n[[services]]\nname = "router"\n')
    with pytest.raises(ConfigError, match="restart"):
        load_profile(str(path))


def test_a_child_that_refuses_its_configuration_is_not_restarted(tmp_path):
    from common.config import EXIT_CONFIG

    sup, child = _supervisor(tmp_path, EXIT_CONFIG, max_restarts=5)
    sup.start_all()
    assert sup.restart(_wait_exit(sup)) is False
    assert child.restarts == 0


def test_a_service_whose_start_refuses_its_settings_exits_with_the_config_code_and_one_line(tmp_path):
    """The estimator checks its rate when it starts: a bad one is a log line and exit 2, not a traceback."""
    import subprocess

    from common.config import EXIT_CONFIG

    argv = [sys.executable, "-m", "services.cli", "estimator", "--set", "rate_hz=0", "--set", "bus.connect=[]"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert done.returncode == EXIT_CONFIG
    assert "estimator cannot start: estimator.rate_hz must be in (0, 100], got 0.0" in done.stderr
    assert "Traceback" not in done.stderr
