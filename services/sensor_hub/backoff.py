"""Exponential reconnect backoff shared by the Polar and radar drivers."""

from __future__ import annotations

import msgspec


class BackoffPolicy(msgspec.Struct, frozen=True, kw_only=True):
    """Delay before reconnect attempt k (k = 0, 1, …): min(max_s, initial_s · factor^k)."""

    initial_s: float = 1.0
    max_s: float = 30.0
    factor: float = 2.0

    def __post_init__(self) -> None:
        if not self.initial_s > 0:
            raise ValueError(f"backoff initial_s must be > 0 s, got {self.initial_s}")
        if self.max_s < self.initial_s:
            raise ValueError(f"backoff max_s ({self.max_s} s) must be >= initial_s ({self.initial_s} s)")
        if self.factor < 1:
            raise ValueError(f"backoff factor must be >= 1, got {self.factor}")


class Backoff:
    """Hands out successive reconnect delays; `reset()` after a connection that worked."""

    def __init__(self, policy: BackoffPolicy | None = None):
        self._policy = policy or BackoffPolicy()
        self._attempt = 0

    def next_delay(self) -> float:
        policy = self._policy
        delay = min(policy.max_s, policy.initial_s * policy.factor**self._attempt)
        if delay < policy.max_s:
            self._attempt += 1
        return delay

    def reset(self) -> None:
        self._attempt = 0
