"""Bounded subscription channels: decode on receive, count what is dropped, undecodable or invalid."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import msgspec

from common.bus.types import Mode, RawMessage
from common.codec import DecodeError, decode, encoding_of
from common.messages import Message

if TYPE_CHECKING:
    from common.bus.stats import BusStats

log = logging.getLogger("asa.bus")

FIFO_BLOCK_S = 1.0  # how long a full FIFO holds back the delivering thread before it drops
MAX_THINNED_KEYS = 4096  # keys whose last taken sample a rate-limited subscription remembers

Validator = Callable[[Message], "str | None"]  # None = deliver, else the reason it is refused


class RateLimitedLog:
    """Logs the first few occurrences per key, then at most one line per second with a count."""

    def __init__(self, logger: logging.Logger, first: int = 5, every_s: float = 1.0):
        self._log = logger
        self._first = first
        self._every_s = every_s
        self._seen: dict[str, int] = {}
        self._last: dict[str, float] = {}
        self._lock = threading.Lock()

    def warning(self, key: str, text: str) -> None:
        with self._lock:
            n = self._seen[key] = self._seen.get(key, 0) + 1
            now = time.monotonic()
            if n > self._first and now - self._last.get(key, 0.0) < self._every_s:
                return
            self._last[key] = now
        self._log.warning("%s (occurrence %d on this key)", text, n)


decode_log = RateLimitedLog(log)


class Subscription:
    """One subscription: either calls a handler per message or buffers up to `capacity` samples.

    With `max_rate_hz`, each key is sampled at most that often by arrival time: a sample arriving sooner than
    1/max_rate_hz after the last one taken on its key is skipped before it is decoded, buffered or handed on
    (counted as `thinned`), for a consumer that needs a stream only at a fraction of its rate."""

    def __init__(
        self,
        key_expr: str,
        schema: type[Message] | None,
        handler: Callable[..., None] | None,
        mode: Mode,
        capacity: int,
        stats: BusStats,
        on_ready: Callable[[], None] | None = None,
        validator: Validator | None = None,
        max_rate_hz: float | None = None,
    ):
        if capacity < 1:
            raise ValueError(f"subscription capacity must be >= 1, got {capacity}")
        if max_rate_hz is not None and not (math.isfinite(max_rate_hz) and max_rate_hz > 0.0):
            raise ValueError(f"subscription max_rate_hz must be finite and > 0 (or None), got {max_rate_hz!r}")
        self.key_expr = key_expr
        self.schema = schema
        self.handler = handler
        self.mode = mode
        self.capacity = capacity
        self.on_ready = on_ready
        self._validator = validator
        self._counts = stats.part()
        self._expected_encoding = encoding_of(schema) if schema is not None else None
        self._decoder = msgspec.msgpack.Decoder(schema) if schema is not None else None
        self._buf: deque[RawMessage] = deque()
        self._cond = threading.Condition()
        self._closed = False
        self._undeclare: Callable[[], None] | None = None
        # max_rate_hz: per key, a sample is taken once this long after the last one taken (the rest are thinned)
        self._min_gap_ns = 0 if max_rate_hz is None else round(1e9 / max_rate_hz)
        self._taken_ns: dict[str, int] = {}

    def bind(self, undeclare: Callable[[], None]) -> None:
        self._undeclare = undeclare

    def deliver(self, key: str, encoding: str, payload: bytes, t_recv_ns: int) -> None:
        """Called by the bus for each arriving sample (the hot path: one writer, no lock in handler mode)."""
        if self._closed:  # in flight when the subscription closed
            return
        counts = self._counts
        counts.rx[key] = counts.rx.get(key, 0) + 1
        counts.rx_bytes[key] = counts.rx_bytes.get(key, 0) + len(payload)
        if self._min_gap_ns:
            last = self._taken_ns.get(key)
            if last is not None and t_recv_ns - last < self._min_gap_ns:
                counts.thinned[key] = counts.thinned.get(key, 0) + 1
                return
            if last is None and len(self._taken_ns) >= MAX_THINNED_KEYS:
                self._taken_ns.clear()  # a flood of new keys under a wildcard: bounded, at worst a sample more each
            self._taken_ns[key] = t_recv_ns
        if self.handler is None:
            self._buffer(RawMessage(key, encoding, payload, t_recv_ns))
            return
        if self._decoder is not None and encoding == self._expected_encoding:
            try:
                msg = self._decoder.decode(payload)
            except (msgspec.ValidationError, msgspec.DecodeError):
                msg = None
            if msg is not None:
                if self._refused(key, msg):
                    return
                try:
                    self.handler(key, msg)
                except Exception:
                    log.exception("handler for %s raised; the subscription keeps running", self.key_expr)
                return
        item = self._decode(RawMessage(key, encoding, payload, t_recv_ns))
        if item is not None:
            self._call_handler(item)

    def push(self, raw: RawMessage) -> None:
        self.deliver(raw.key, raw.encoding, raw.payload, raw.t_recv_ns)

    def _count(self, kind: str, key: str) -> None:
        table = getattr(self._counts, kind)
        table[key] = table.get(key, 0) + 1

    def _buffer(self, raw: RawMessage) -> None:
        with self._cond:
            if self._closed:
                return
            if len(self._buf) >= self.capacity:
                if self.mode is Mode.LATEST:
                    self._buf.popleft()
                    self._count("drops", raw.key)
                elif not self._cond.wait_for(lambda: len(self._buf) < self.capacity, FIFO_BLOCK_S):
                    self._count("drops", raw.key)
                    decode_log.warning(raw.key, f"{raw.key}: FIFO subscriber full for {FIFO_BLOCK_S} s, dropped")
                    return
            self._buf.append(raw)
            self._cond.notify_all()
        if self.on_ready is not None:
            self.on_ready()

    def _call_handler(self, item: Any) -> None:
        try:
            if isinstance(item, tuple):
                self.handler(*item)  # type: ignore[misc]
            else:
                self.handler(item)  # type: ignore[misc]
        except Exception:
            log.exception("handler for %s raised; the subscription keeps running", self.key_expr)

    def _decode(self, raw: RawMessage) -> tuple[str, Message] | RawMessage | None:
        if self.schema is None:
            return raw
        try:
            msg = decode(raw.payload, self.schema, raw.key, raw.encoding)
        except DecodeError as exc:
            self._count("decode_errors", raw.key)
            decode_log.warning(raw.key, f"dropped undecodable payload: {exc}")
            return None
        return None if self._refused(raw.key, msg) else (raw.key, msg)

    def _refused(self, key: str, msg: Message) -> bool:
        """Runs the bus's input validation (BusConfig.validate): a refused message is counted, never delivered."""
        if self._validator is None:
            return False
        reason = self._validator(msg)
        if reason is None:
            return False
        self._count("invalid", key)
        decode_log.warning(key, f"{key}: refused invalid {type(msg).__name__}: {reason}")
        return True

    def _pop(self) -> RawMessage | None:
        with self._cond:
            if not self._buf:
                return None
            raw = self._buf.popleft()
            self._cond.notify_all()
            return raw

    def try_recv(self) -> tuple[str, Message] | RawMessage | None:
        """The oldest buffered message, decoded; None when nothing (decodable) is waiting."""
        while (raw := self._pop()) is not None:
            item = self._decode(raw)
            if item is not None:
                return item
        return None

    def recv(self, timeout_s: float | None = None) -> tuple[str, Message] | RawMessage | None:
        """Waits up to `timeout_s` for a message; None on timeout or close."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            item = self.try_recv()
            if item is not None:
                return item
            with self._cond:
                if self._closed:
                    return None
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                if not self._buf:
                    self._cond.wait(remaining)

    def drain(self, limit: int | None = None) -> list[tuple[str, Message] | RawMessage]:
        out: list[tuple[str, Message] | RawMessage] = []
        while limit is None or len(out) < limit:
            item = self.try_recv()
            if item is None:
                break
            out.append(item)
        return out

    def __len__(self) -> int:
        return len(self._buf)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        with self._cond:
            if self._closed:
                return
            self._closed = True
            self._cond.notify_all()
        if self._undeclare is not None:
            self._undeclare()
