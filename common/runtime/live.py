"""The live service loop: one thread runs every handler and timer of a service, fed by bounded channels."""

from __future__ import annotations

import heapq
import itertools
import math
import threading
import time
from collections import deque
from collections.abc import Callable

from common.bus import Bus, Closeable, Mode, Subscription
from common.bus.base import Handler, LivelinessHandler, RawMessage
from common.runtime.health import LoopLag
from common.runtime.service import ServiceContext, TimerFn

CALL_QUEUE_LIMIT = 10_000  # call_soon from device threads: beyond this the oldest calls are dropped


class _Timer(Closeable):
    def __init__(self, fn: TimerFn, period_ns: int | None):
        self.fn = fn
        self.period_ns = period_ns
        self.cancelled = False

    def close(self) -> None:
        self.cancelled = True


def _checked_delay(max_delay_s: float) -> float:
    if not (math.isfinite(max_delay_s) and 0.0 < max_delay_s <= 1.0):
        raise ValueError(f"subscription max_delay_s must be in (0, 1] s (or None), got {max_delay_s!r}")
    return max_delay_s


class LiveContext(ServiceContext):
    """Runs the service on the calling thread until `stop()`; wall-clock time is event time here."""

    def __init__(self, bus: Bus, name: str, lag: LoopLag | None = None):
        super().__init__(bus, name)
        self.lag = lag or LoopLag()
        self._cond = threading.Condition()
        self._woken = False
        self._stopping = False
        self._subs: list[tuple[Subscription, Handler]] = []
        self._timers: list[tuple[int, int, _Timer]] = []
        self._seq = itertools.count()
        self._calls: deque[Callable[[], None]] = deque(maxlen=CALL_QUEUE_LIMIT)

    def wake(self) -> None:
        with self._cond:
            self._woken = True
            self._cond.notify()

    def stop(self) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify()

    @property
    def stopping(self) -> bool:
        return self._stopping

    def subscribe(
        self, key_expr, schema, handler, *, mode=Mode.LATEST, capacity=16, max_rate_hz=None, max_delay_s=None
    ) -> Subscription:
        # with max_delay_s, an arrival does not wake the loop: a timer of that period has it drain the channel
        delay = None if max_delay_s is None else _checked_delay(max_delay_s)
        on_ready = self.wake if delay is None else None
        sub = self.bus.subscribe(
            key_expr, schema, None, mode=mode, capacity=capacity, on_ready=on_ready, max_rate_hz=max_rate_hz
        )
        if delay is not None:  # the loop drains its channels after its timers; this one ends with the subscription
            timer = self.every(delay, lambda _now_ns: timer.close() if sub.closed else None)
        self._subs.append((sub, handler))
        return sub

    def _schedule(self, due_ns: int, timer: _Timer) -> None:
        with self._cond:
            heapq.heappush(self._timers, (due_ns, next(self._seq), timer))
            self._cond.notify()

    def every(self, period_s: float, fn: TimerFn) -> Closeable:
        if period_s <= 0:
            raise ValueError(f"timer period must be > 0 s, got {period_s}")
        timer = _Timer(fn, round(period_s * 1e9))
        self._schedule(time.monotonic_ns() + timer.period_ns, timer)
        return timer

    def after(self, delay_s: float, fn: TimerFn) -> Closeable:
        timer = _Timer(fn, None)
        self._schedule(time.monotonic_ns() + round(max(0.0, delay_s) * 1e9), timer)
        return timer

    def call_soon(self, fn: Callable[[], None]) -> None:
        self._calls.append(fn)
        self.wake()

    def watch_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Closeable:
        return self.bus.watch_liveliness(key_expr, lambda k, alive: self.call_soon(lambda: handler(k, alive)))

    def _run_due_timers(self) -> None:
        while True:
            with self._cond:
                if not self._timers or self._timers[0][0] > time.monotonic_ns():
                    return
                due, _, timer = heapq.heappop(self._timers)
            if timer.cancelled:
                continue
            now = time.monotonic_ns()
            self.lag.add(now - due)
            self.run_handler(timer.fn, self.now_ns())
            if timer.period_ns is not None and not timer.cancelled:
                nxt = due + timer.period_ns
                if nxt <= now:  # fell behind by more than a period: skip missed ticks, keep the phase
                    nxt = now + timer.period_ns - (now - due) % timer.period_ns
                self._schedule(nxt, timer)

    def _drain_inputs(self) -> None:
        while self._calls:
            self.run_handler(self._calls.popleft())
        if any(sub.closed for sub, _ in self._subs):  # a service closed one: what it still held is not delivered
            self._subs = [(sub, handler) for sub, handler in self._subs if not sub.closed]
        for sub, handler in self._subs:
            if sub.closed:  # by a handler above
                continue
            for item in sub.drain(limit=sub.capacity):
                if isinstance(item, RawMessage):
                    self.run_handler(handler, item)
                else:
                    key, msg = item
                    self.run_handler(handler, key, msg)

    def run(self, max_wait_s: float = 0.1) -> None:
        """The loop: wait for input or the next timer, run what is due, until stop()."""
        while not self._stopping:
            with self._cond:
                if not self._woken and not self._stopping:
                    wait_s = max_wait_s
                    if self._timers:
                        wait_s = min(wait_s, max(0.0, (self._timers[0][0] - time.monotonic_ns()) / 1e9))
                    if wait_s > 0:
                        self._cond.wait(wait_s)
                self._woken = False
            if self._stopping:
                break
            self._run_due_timers()
            self._drain_inputs()
