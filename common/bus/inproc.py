"""The in-process bus: the same interface as Zenoh, driven by a virtual clock, deterministic.

An `InProcNetwork` is the shared medium (subscriptions, queryables, liveliness tokens, the scheduler);
each `InProcBus` is one session on it, with its own counters, like one Zenoh session per service.
Publishing schedules delivery at `now + latency`; `network.run_until(t)` advances virtual time and delivers
in (time, sequence) order, so handlers that publish never re-enter each other.
"""

from __future__ import annotations

import heapq
import itertools
import logging
from collections.abc import Callable
from functools import partial

from common.bus.base import Bus, Closeable, LivelinessHandler, Mode, Publisher, QueryHandler
from common.bus.channel import Subscription, decode_log
from common.bus.keyexpr import intersects
from common.codec import DecodeError, decode, encode, encoding_of
from common.messages import Message
from common.time import VirtualClock

log = logging.getLogger("asa.bus")


class Scheduler:
    """Timed callbacks on a virtual clock."""

    def __init__(self, clock: VirtualClock):
        self.clock = clock
        self._heap: list[tuple[int, int, Callable[[], None]]] = []
        self._seq = itertools.count()

    def call_at(self, t_ns: int, fn: Callable[[], None]) -> None:
        heapq.heappush(self._heap, (max(int(t_ns), self.clock.now_ns()), next(self._seq), fn))

    def call_later(self, delay_ns: int, fn: Callable[[], None]) -> None:
        self.call_at(self.clock.now_ns() + max(0, int(delay_ns)), fn)

    def next_time(self) -> int | None:
        return self._heap[0][0] if self._heap else None

    def run_until(self, t_ns: int) -> int:
        """Runs every callback due at or before t_ns, then sets the clock to t_ns; returns how many ran."""
        n = 0
        heap, pop, clock = self._heap, heapq.heappop, self.clock
        while heap and heap[0][0] <= t_ns:
            t, _, fn = pop(heap)
            if t != clock.now_ns():
                clock.advance_to(t)
            fn()
            n += 1
        clock.advance_to(max(t_ns, clock.now_ns()))
        return n

    def run_pending(self) -> int:
        return self.run_until(self.clock.now_ns())


class InProcNetwork:
    """The shared medium of in-process sessions."""

    def __init__(self, site: str = "sim", clock: VirtualClock | None = None, latency_ns: int = 0):
        self.site = site
        self.clock = clock or VirtualClock()
        self.scheduler = Scheduler(self.clock)
        self.latency_ns = latency_ns
        self.subscriptions: list[Subscription] = []
        self.queryables: list[tuple[str, type[Message] | None, QueryHandler]] = []
        self.tokens: dict[int, tuple[str, InProcBus]] = {}
        self.watchers: list[tuple[str, LivelinessHandler]] = []
        self._ids = itertools.count()
        self._match_cache: dict[str, list[Subscription]] = {}

    def run_until(self, t_ns: int) -> int:
        return self.scheduler.run_until(t_ns)

    def run_for(self, seconds: float) -> int:
        return self.scheduler.run_until(self.clock.now_ns() + round(seconds * 1e9))

    def session(self) -> InProcBus:
        return InProcBus(network=self)

    def deliver(self, key: str, encoding: str, payload: bytes) -> None:
        subs = self._match_cache.get(key)
        if subs is None:
            subs = self._match_cache[key] = [s for s in self.subscriptions if intersects(s.key_expr, key)]
        if not subs:
            return
        # one callback for every subscriber of the sample, in subscription order: as consecutive callbacks at
        # the same time they would run in that order too, before anything their handlers publish
        t = self.clock.now_ns() + self.latency_ns
        self.scheduler.call_at(t, partial(_fan_out, subs, key, encoding, payload, t))

    def add_subscription(self, sub: Subscription) -> None:
        self.subscriptions.append(sub)
        self._match_cache.clear()

    def remove_subscription(self, sub: Subscription) -> None:
        if sub in self.subscriptions:
            self.subscriptions.remove(sub)
            self._match_cache.clear()

    def notify_liveliness(self, key: str, alive: bool) -> None:
        for expr, handler in list(self.watchers):
            if intersects(expr, key):
                self.scheduler.call_later(self.latency_ns, lambda h=handler: h(key, alive))

    def next_id(self) -> int:
        return next(self._ids)


def _fan_out(subs: list[Subscription], key: str, encoding: str, payload: bytes, t_ns: int) -> None:
    for sub in subs:
        sub.deliver(key, encoding, payload, t_ns)


class _InProcPublisher(Publisher):
    def __init__(self, bus: InProcBus, key: str, schema: type[Message]):
        intersects(key, key)  # validates the key expression now, not at first put
        self.key = key
        self._bus = bus
        self._encoding = encoding_of(schema)

    def put(self, msg: Message) -> None:
        self._bus.network.deliver(self.key, self._encoding, encode(msg))
        self._bus.stats.count_tx(self.key)


class _Closer(Closeable):
    def __init__(self, fn: Callable[[], None]):
        self._fn: Callable[[], None] | None = fn

    def close(self) -> None:
        if self._fn is not None:
            fn, self._fn = self._fn, None
            fn()


class InProcBus(Bus):
    """One session on an InProcNetwork (a new network when none is given)."""

    def __init__(self, site: str = "sim", network: InProcNetwork | None = None):
        self.network = network or InProcNetwork(site)
        super().__init__(self.network.site, self.network.clock)
        self._closers: list[Closeable] = []

    @property
    def scheduler(self) -> Scheduler:
        return self.network.scheduler

    def publisher(self, key: str, schema: type[Message]) -> Publisher:
        return _InProcPublisher(self, key, schema)

    def publish_raw(self, key: str, encoding: str, payload: bytes, *, reliable: bool = True) -> None:
        self.network.deliver(key, encoding, bytes(payload))
        self.stats.count_tx(key)

    def subscribe(
        self, key_expr, schema, handler=None, *, mode=Mode.LATEST, capacity=16, on_ready=None, max_rate_hz=None
    ):
        intersects(key_expr, key_expr)
        sub = Subscription(key_expr, schema, handler, mode, capacity, self.stats, on_ready, max_rate_hz=max_rate_hz)
        self.network.add_subscription(sub)
        sub.bind(lambda: (self.network.remove_subscription(sub), self._forget(sub)))
        self._closers.append(sub)
        return sub

    def queryable(self, key_expr: str, schema: type[Message] | None, handler: QueryHandler) -> Closeable:
        entry = (key_expr, schema, handler)
        self.network.queryables.append(entry)
        closer = _Closer(lambda: self.network.queryables.remove(entry))
        self._closers.append(closer)
        return closer

    def query(self, key_expr, request, reply_schema, timeout_s=1.0):
        """Answered synchronously by the matching queryables (deterministic; no virtual time passes)."""
        payload = encode(request) if request is not None else None
        out: list[tuple[str, Message]] = []
        for expr, schema, handler in list(self.network.queryables):
            if not intersects(expr, key_expr):
                continue
            req = None
            if payload is not None and schema is not None:
                try:
                    req = decode(payload, schema, key_expr, encoding_of(type(request)))
                except DecodeError as exc:
                    decode_log.warning(key_expr, f"refused undecodable query: {exc}")
                    continue
            try:
                reply = handler(key_expr, req)
            except Exception:
                log.exception("queryable handler for %s raised", expr)
                continue
            if reply is not None:
                out.append((key_expr, decode(encode(reply), reply_schema, key_expr, encoding_of(type(reply)))))
        return out

    def liveliness_token(self, key: str) -> Closeable:
        intersects(key, key)
        token_id = self.network.next_id()
        self.network.tokens[token_id] = (key, self)
        self.network.notify_liveliness(key, True)

        def undeclare() -> None:
            if self.network.tokens.pop(token_id, None) is not None:
                self.network.notify_liveliness(key, False)

        closer = _Closer(undeclare)
        self._closers.append(closer)
        return closer

    def watch_liveliness(self, key_expr: str, handler: LivelinessHandler, *, history: bool = True) -> Closeable:
        entry = (key_expr, handler)
        self.network.watchers.append(entry)
        if history:
            for key, _ in list(self.network.tokens.values()):
                if intersects(key_expr, key):
                    self.network.scheduler.call_later(0, lambda k=key: handler(k, True))
        closer = _Closer(lambda: self.network.watchers.remove(entry))
        self._closers.append(closer)
        return closer

    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        return sorted(k for k, _ in self.network.tokens.values() if intersects(key_expr, k))

    def _forget(self, closeable: Closeable) -> None:
        if closeable in self._closers:
            self._closers.remove(closeable)

    def close(self) -> None:
        closers, self._closers = self._closers, []
        for c in reversed(closers):
            c.close()
