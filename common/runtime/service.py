"""What a service is: a class with a typed config whose `start` declares its inputs, timers and outputs.

The same service code runs live (each handler on the service's own loop thread, over Zenoh) and in batch
(handlers called by the in-process bus's virtual-time scheduler). Handlers receive event time; they never
read the wall clock or sleep.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar

from common.bus import Bus, Closeable, Mode, Publisher, Subscription
from common.bus.base import Handler, LivelinessHandler, QueryHandler
from common.config import ServiceConfig
from common.messages import Message

TimerFn = Callable[[int], None]


class ServiceContext(ABC):
    """What a running service can do: everything goes through here, so cores stay testable."""

    def __init__(self, bus: Bus, name: str):
        self.bus = bus
        self.name = name
        self.site = bus.site
        self.log = logging.getLogger(f"asa.{name}")
        self.handler_errors = 0

    def now_ns(self) -> int:
        return self.bus.clock.now_ns()

    @abstractmethod
    def subscribe(
        self,
        key_expr: str,
        schema: type[Message] | None,
        handler: Handler,
        *,
        mode: Mode = Mode.LATEST,
        capacity: int = 16,
        max_rate_hz: float | None = None,
        max_delay_s: float | None = None,
    ) -> Subscription:
        """Calls handler(key, msg) on the service thread for each message on key_expr (with `max_rate_hz`, for at
        most that many per second per key: the rest are skipped as they arrive, never waking the service).

        `max_delay_s` is for a consumer that needs no low latency (the recorder): an arrival does not wake the
        service's loop, which takes what arrived at least every max_delay_s instead, in batches; the channel's
        `capacity` must hold that long's messages."""

    @abstractmethod
    def every(self, period_s: float, fn: TimerFn) -> Closeable:
        """Calls fn(now_ns) every period_s seconds on the service thread."""

    @abstractmethod
    def after(self, delay_s: float, fn: TimerFn) -> Closeable:
        """Calls fn(now_ns) once, delay_s seconds from now, on the service thread."""

    @abstractmethod
    def call_soon(self, fn: Callable[[], None]) -> None:
        """Runs fn on the service thread; safe to call from any thread (device drivers)."""

    @abstractmethod
    def watch_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Closeable:
        """Calls handler(key, alive) on the service thread when matching tokens appear or vanish."""

    def publisher(self, key: str, schema: type[Message]) -> Publisher:
        return self.bus.publisher(key, schema)

    def publish(self, key: str, msg: Message) -> None:
        self.bus.publish(key, msg)

    def queryable(self, key_expr: str, schema: type[Message] | None, handler: QueryHandler) -> Closeable:
        """Queries are answered on the bus thread: the handler must only read state (e.g. a cache)."""
        return self.bus.queryable(key_expr, schema, handler)

    def query(
        self, key_expr: str, request: Message | None, reply_schema: type[Message], timeout_s: float = 0.2
    ) -> list[tuple[str, Message]]:
        return self.bus.query(key_expr, request, reply_schema, timeout_s)

    def run_handler(self, fn: Callable[..., None], *args: object) -> None:
        try:
            fn(*args)
        except Exception:
            self.handler_errors += 1
            self.log.exception("handler %s raised; the service keeps running", getattr(fn, "__qualname__", fn))


class Service(ABC):
    """Base of every ASA service. Subclasses set `name` and `Config`, and implement `start`."""

    name: ClassVar[str] = ""
    Config: ClassVar[type[ServiceConfig]] = ServiceConfig

    def __init__(self, config: ServiceConfig):
        self.config = config

    @abstractmethod
    def start(self, ctx: ServiceContext) -> None:
        """Declares subscriptions, timers and publishers. Called once, before the loop runs."""

    def stop(self) -> None:  # noqa: B027 - optional hook, most services hold nothing to release
        """Releases devices and files. Called on the service thread after the loop ends."""

    def health_extra(self) -> dict[str, float]:
        """Service-specific figures for the health message (queue depths, stage timings, counts)."""
        return {}

    def health_info(self) -> dict[str, str]:
        """Service-specific facts for the health message that are not numbers (the model being served)."""
        return {}

    def health_status(self) -> str:
        return "ok"
