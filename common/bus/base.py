"""The one bus interface (DESIGN.md §3.2): publish, subscribe, query/queryable, liveliness.

Two implementations: `ZenohBus` (live, over Eclipse Zenoh) and `InProcBus` (batch simulation and unit
tests, driven by a virtual clock). Services see only this interface.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections.abc import Callable

from common.bus.channel import Subscription
from common.bus.stats import BusStats
from common.bus.types import Mode, RawMessage
from common.messages import Message
from common.time import Clock

log = logging.getLogger("asa.bus")


Handler = Callable[[str, Message], None]
QueryHandler = Callable[[str, Message | None], Message | None]
LivelinessHandler = Callable[[str, bool], None]


class Closeable(ABC):
    @abstractmethod
    def close(self) -> None: ...


class Publisher(ABC):
    """A declared publisher for one key and one message type."""

    key: str

    @abstractmethod
    def put(self, msg: Message) -> None: ...


class Bus(ABC):
    """Publish/subscribe/query/liveliness on key expressions built by `common.keys`."""

    def __init__(self, site: str, clock: Clock):
        self.site = site
        self.clock = clock
        self.stats = BusStats()
        self._publishers: dict[str, Publisher] = {}

    @abstractmethod
    def publisher(self, key: str, schema: type[Message]) -> Publisher:
        """Declares a publisher; congestion control and priority follow the schema's delivery class."""

    def publish(self, key: str, msg: Message) -> None:
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publishers[key] = self.publisher(key, type(msg))
        pub.put(msg)

    @abstractmethod
    def publish_raw(self, key: str, encoding: str, payload: bytes, *, reliable: bool = True) -> None:
        """Publishes already-encoded bytes (replay of a recording)."""

    @abstractmethod
    def subscribe(
        self,
        key_expr: str,
        schema: type[Message] | None,
        handler: Handler | Callable[[RawMessage], None] | None = None,
        *,
        mode: Mode = Mode.LATEST,
        capacity: int = 16,
        on_ready: Callable[[], None] | None = None,
        max_rate_hz: float | None = None,
    ) -> Subscription:
        """Subscribes to `key_expr`.

        With `handler`, each decoded message is passed to it (on the bus's delivery thread: keep it short).
        Without, the returned Subscription is a bounded channel (`recv`, `try_recv`, `drain`).
        `on_ready` is called after each buffered arrival (the service runtime wakes its loop with it).
        `schema=None` delivers RawMessage without decoding. A payload that fails to decode is counted in
        `stats` and logged with key and reason; the subscription keeps running. `max_rate_hz` takes at most
        that many samples per second per key, by arrival time, skipping the rest on arrival (see Subscription).
        """

    @abstractmethod
    def queryable(self, key_expr: str, schema: type[Message] | None, handler: QueryHandler) -> Closeable:
        """Answers queries on `key_expr`: handler(key, request or None) returns the reply message (or None)."""

    @abstractmethod
    def query(
        self, key_expr: str, request: Message | None, reply_schema: type[Message], timeout_s: float = 1.0
    ) -> list[tuple[str, Message]]:
        """Sends a query and returns the decoded replies that arrived within the timeout."""

    @abstractmethod
    def liveliness_token(self, key: str) -> Closeable:
        """Declares a token that stays alive while this session does."""

    @abstractmethod
    def watch_liveliness(self, key_expr: str, handler: LivelinessHandler, *, history: bool = True) -> Closeable:
        """Calls handler(key, alive) when tokens matching key_expr appear or vanish."""

    @abstractmethod
    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens currently matching key_expr."""

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
