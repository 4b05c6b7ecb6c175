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
