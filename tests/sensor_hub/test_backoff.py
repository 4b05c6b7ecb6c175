"""Reconnect backoff: doubling delays up to the cap, reset after a connection that worked."""

from __future__ import annotations

import pytest

from services.sensor_hub.backoff import Backoff, BackoffPolicy


def test_delays_double_up_to_the_cap_and_reset() -> None:
    backoff = Backoff(BackoffPolicy(initial_s=0.5, max_s=3.0, factor=2.0))
    assert [backoff.next_delay() for _ in range(6)] == [0.5, 1.0, 2.0, 3.0, 3.0, 3.0]
    backoff.reset()
    assert backoff.next_delay() == 0.5


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"initial_s": 0}, "initial_s must be > 0"), ({"max_s": 0.1}, "max_s"), ({"factor": 0.5}, "factor must be >= 1")],
)
def test_policy_refuses_bad_values(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        BackoffPolicy(**kwargs)
