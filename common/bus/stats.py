"""Per-key counters of a bus session: messages in/out, bytes, drops, decode errors, invalid messages
and the samples a rate-limited subscription skipped.

Each subscription and publisher counts into its own dicts (one writer each, so no lock on the hot path);
`snapshot()` sums them for the health message.
"""

from __future__ import annotations

import threading
from collections import Counter


class KeyCounters:
    """Counters written by one delivery thread."""

    __slots__ = ("decode_errors", "drops", "invalid", "rx", "rx_bytes", "thinned", "tx")

    def __init__(self) -> None:
        self.rx: dict[str, int] = {}
        self.rx_bytes: dict[str, int] = {}
        self.tx: dict[str, int] = {}
        self.drops: dict[str, int] = {}
        self.decode_errors: dict[str, int] = {}
        self.invalid: dict[str, int] = {}  # decoded but refused by common.validation (BusConfig.validate)
        self.thinned: dict[str, int] = {}  # skipped by a subscription's max_rate_hz, by design (not a loss)


_KINDS = ("rx", "tx", "rx_bytes", "drops", "decode_errors", "invalid", "thinned")


class BusStats:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._parts: list[KeyCounters] = []
        self._own = self.part()

    def part(self) -> KeyCounters:
        """A new set of counters (one per subscription or publisher) included in every snapshot."""
        counters = KeyCounters()
        with self._lock:
            self._parts.append(counters)
        return counters

    def count_tx(self, key: str) -> None:
        self._own.tx[key] = self._own.tx.get(key, 0) + 1

    def count_decode_error(self, key: str) -> None:
        with self._lock:
            self._own.decode_errors[key] = self._own.decode_errors.get(key, 0) + 1

    def count_invalid(self, key: str) -> None:
        with self._lock:
            self._own.invalid[key] = self._own.invalid.get(key, 0) + 1

    def count_drop(self, key: str, n: int = 1) -> None:
        with self._lock:
            self._own.drops[key] = self._own.drops.get(key, 0) + n

    def snapshot(self) -> dict[str, dict[str, int]]:
        with self._lock:
            parts = list(self._parts)
        out: dict[str, Counter[str]] = {kind: Counter() for kind in _KINDS}
        for part in parts:
            for kind in _KINDS:
                out[kind].update(dict(getattr(part, kind)))
        return {kind: dict(c) for kind, c in out.items()}
