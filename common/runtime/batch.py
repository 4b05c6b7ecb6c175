"""The batch context: a service on the in-process bus, its handlers and timers run by virtual time."""

from __future__ import annotations

from collections.abc import Callable

from common.bus import Closeable, InProcBus, Mode, Subscription
from common.bus.base import LivelinessHandler
from common.runtime.service import ServiceContext, TimerFn


class _BatchTimer(Closeable):
    def __init__(self) -> None:
        self.cancelled = False

    def close(self) -> None:
        self.cancelled = True


class BatchContext(ServiceContext):
    """Handlers run when the network's scheduler delivers; timers are scheduler callbacks."""

    def __init__(self, bus: InProcBus, name: str):
        super().__init__(bus, name)
        self._bus = bus

    def subscribe(
        self, key_expr, schema, handler, *, mode=Mode.LATEST, capacity=16, max_rate_hz=None, max_delay_s=None
    ) -> Subscription:  # max_delay_s: every delivery runs at once in batch
        def deliver(*args: object) -> None:
            self.run_handler(handler, *args)

        return self._bus.subscribe(key_expr, schema, deliver, mode=mode, capacity=capacity, max_rate_hz=max_rate_hz)

    def every(self, period_s: float, fn: TimerFn) -> Closeable:
        if period_s <= 0:
            raise ValueError(f"timer period must be > 0 s, got {period_s}")
        period_ns = round(period_s * 1e9)
        timer = _BatchTimer()
        sched = self._bus.scheduler

        def tick() -> None:
            if timer.cancelled:
                return
            self.run_handler(fn, self.now_ns())
            sched.call_later(period_ns, tick)

        sched.call_later(period_ns, tick)
        return timer

    def after(self, delay_s: float, fn: TimerFn) -> Closeable:
        timer = _BatchTimer()

        def once() -> None:
            if not timer.cancelled:
                self.run_handler(fn, self.now_ns())

        self._bus.scheduler.call_later(round(max(0.0, delay_s) * 1e9), once)
        return timer

    def call_soon(self, fn: Callable[[], None]) -> None:
        self._bus.scheduler.call_later(0, lambda: self.run_handler(fn))

    def watch_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Closeable:
        return self._bus.watch_liveliness(key_expr, lambda k, alive: self.run_handler(handler, k, alive))
