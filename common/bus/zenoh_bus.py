"""The Zenoh implementation of the bus: the only module of ASA that imports `zenoh`."""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable
from pathlib import Path

import zenoh

from common.bus.base import Bus, Closeable, LivelinessHandler, Mode, Publisher, QueryHandler
from common.bus.channel import Subscription, decode_log
from common.codec import DecodeError, decode, encode, encoding_of
from common.config import BusConfig, ConfigError, TlsConfig
from common.messages import Message
from common.time import RealClock
from common.validation import validate

log = logging.getLogger("asa.bus")

_zenoh_log_started = False  # Zenoh's logger is process-wide and starts once


def _start_zenoh_log(level: str) -> None:
    global _zenoh_log_started
    if not _zenoh_log_started:
        _zenoh_log_started = True
        zenoh.init_log_from_env_or(level)


def _check_tls_files(tls: TlsConfig) -> None:
    """Zenoh reports a missing certificate only as a failed listen/connect; name the file instead."""
    for what, path in (("root_ca", tls.root_ca), ("cert", tls.cert), ("key", tls.key)):
        if not Path(path).is_file():
            raise ConfigError(
                f"bus.tls.{what}: {path} does not exist (create the lab certificates: deploy/certs.sh "
                f"{Path(path).parent})"
            )


def zenoh_config(cfg: BusConfig) -> zenoh.Config:
    """Builds the session config: per-host file first, then the typed fields (REFERENCE.md §Zenoh)."""
    conf = zenoh.Config.from_file(cfg.zenoh_config) if cfg.zenoh_config else zenoh.Config()

    def put(path: str, value: object) -> None:
        conf.insert_json5(path, json.dumps(value))

    put("mode", cfg.mode)
    if cfg.mode == "client":
        put("connect/timeout_ms", round(cfg.connect_timeout_s * 1000))
    if cfg.connect is not None or not cfg.zenoh_config:
        put("connect/endpoints", cfg.connect_endpoints())
    if cfg.listen is not None or not cfg.zenoh_config:
        put("listen/endpoints", cfg.listen_endpoints())
    put("scouting/multicast/enabled", False)
    put("scouting/gossip/enabled", True)
    put("transport/link/tx/lease", cfg.lease_ms)
    put("transport/shared_memory/enabled", cfg.shared_memory)
    if cfg.tls is not None:
        _check_tls_files(cfg.tls)
        put("transport/link/tls/root_ca_certificate", cfg.tls.root_ca)
        put("transport/link/tls/listen_certificate", cfg.tls.cert)
        put("transport/link/tls/listen_private_key", cfg.tls.key)
        put("transport/link/tls/connect_certificate", cfg.tls.cert)
        put("transport/link/tls/connect_private_key", cfg.tls.key)
        put("transport/link/tls/enable_mtls", True)
        put("transport/link/tls/verify_name_on_connect", cfg.tls.verify_name_on_connect)
    return conf


class _ZenohPublisher(Publisher):
    def __init__(self, bus: ZenohBus, key: str, schema: type[Message]):
        self.key = key
        self._counts = bus.stats.part()
        reliable = schema.DELIVERY.reliable
        self._pub = bus.session.declare_publisher(
            key,
            encoding=zenoh.Encoding(encoding_of(schema)),
            congestion_control=zenoh.CongestionControl.BLOCK if reliable else zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.INTERACTIVE_HIGH if reliable else zenoh.Priority.DATA,
            express=reliable,
        )

    def put(self, msg: Message) -> None:
        self._pub.put(encode(msg))
        tx = self._counts.tx
        tx[self.key] = tx.get(self.key, 0) + 1


class _Undeclarer(Closeable):
    def __init__(self, close: Callable[[], None]):
        self._close = close
        self._done = False

    def close(self) -> None:
        if not self._done:
            self._done = True
            self._close()


class ZenohBus(Bus):
    """A Zenoh session behind the Bus interface. Close it (or use `with`): open sessions hold threads."""

    def __init__(self, cfg: BusConfig):
        super().__init__(cfg.site, RealClock())
        self.config = cfg
        if cfg.zenoh_log is not None:
            _start_zenoh_log(cfg.zenoh_log)
        self.session = zenoh.open(zenoh_config(cfg))
        self._closers: list[Closeable] = []
        self._lock = threading.Lock()
        self._closed = False

    def _keep(self, closeable: Closeable) -> Closeable:
        with self._lock:
            self._closers.append(closeable)
        return closeable

    def _forget(self, closeable: Closeable) -> None:
        """Drops a closed subscription from what close() closes (one opened and closed per trial: no growth)."""
        with self._lock:
            if closeable in self._closers:
                self._closers.remove(closeable)

    def _validator(self) -> Callable[[Message], str | None] | None:
        """Input hardening for messages from other hosts (BusConfig.validate); None = off."""
        if not self.config.validate:
            return None
        skew_s = self.config.max_skew_s
        max_skew_ns = None if skew_s is None else int(skew_s * 1e9)
        clock = self.clock
        return lambda msg: validate(msg, clock.now_ns(), max_skew_ns)

    def publisher(self, key: str, schema: type[Message]) -> Publisher:
        return _ZenohPublisher(self, key, schema)

    def publish_raw(self, key: str, encoding: str, payload: bytes, *, reliable: bool = True) -> None:
        self.session.put(
            key,
            payload,
            encoding=zenoh.Encoding(encoding),
            congestion_control=zenoh.CongestionControl.BLOCK if reliable else zenoh.CongestionControl.DROP,
        )
        self.stats.count_tx(key)

    def subscribe(
        self, key_expr, schema, handler=None, *, mode=Mode.LATEST, capacity=16, on_ready=None, max_rate_hz=None
    ):
        sub = Subscription(
            key_expr, schema, handler, mode, capacity, self.stats, on_ready, self._validator(), max_rate_hz
        )
        now_ns, deliver = self.clock.now_ns, sub.deliver

        def on_sample(sample: zenoh.Sample) -> None:  # the hot path: straight to the subscription
            deliver(str(sample.key_expr), str(sample.encoding), sample.payload.to_bytes(), now_ns())

        zsub = self.session.declare_subscriber(key_expr, on_sample)
        sub.bind(lambda: (zsub.undeclare(), self._forget(sub)))
        self._keep(sub)
        return sub

    def queryable(self, key_expr: str, schema: type[Message] | None, handler: QueryHandler) -> Closeable:
        check = self._validator()  # queries come from other hosts too

        def on_query(query: zenoh.Query) -> None:
            key = str(query.key_expr)
            request = None
            if query.payload is not None and schema is not None:
                try:
                    enc = str(query.encoding) if query.encoding is not None else None
                    request = decode(query.payload.to_bytes(), schema, key, enc)
                except DecodeError as exc:
                    self.stats.count_decode_error(key)
                    decode_log.warning(key, f"refused undecodable query: {exc}")
                    query.reply_err(str(exc).encode())
                    return
                if check is not None and (why := check(request)) is not None:
                    self.stats.count_invalid(key)
                    decode_log.warning(key, f"{key}: refused invalid {type(request).__name__}: {why}")
                    query.reply_err(f"invalid query: {why}".encode())
                    return
            try:
                reply = handler(key, request)
            except Exception:
                log.exception("queryable handler for %s raised", key_expr)
                query.reply_err(b"internal error in queryable")
                return
            if reply is not None:
                query.reply(key, encode(reply), encoding=zenoh.Encoding(encoding_of(type(reply))))

        zq = self.session.declare_queryable(key_expr, on_query)
        return self._keep(_Undeclarer(zq.undeclare))

    def query(self, key_expr, request, reply_schema, timeout_s=1.0):
        kwargs: dict[str, object] = {"timeout": timeout_s}
        if request is not None:
            kwargs["payload"] = encode(request)
            kwargs["encoding"] = zenoh.Encoding(encoding_of(type(request)))
        out: list[tuple[str, Message]] = []
        check = self._validator()  # a reply comes from whoever answers: checked like any input
        for reply in self.session.get(key_expr, **kwargs):
            if reply.ok is None:
                log.warning("query %s got an error reply: %r", key_expr, reply.err.payload.to_bytes()[:200])
                continue
            sample = reply.ok
            key = str(sample.key_expr)
            try:
                msg = decode(sample.payload.to_bytes(), reply_schema, key, str(sample.encoding))
            except DecodeError as exc:
                self.stats.count_decode_error(key)
                decode_log.warning(key, f"dropped undecodable reply: {exc}")
                continue
            if check is not None and (why := check(msg)) is not None:
                self.stats.count_invalid(key)
                decode_log.warning(key, f"{key}: dropped invalid {type(msg).__name__} reply: {why}")
                continue
            out.append((key, msg))
        return out

    def liveliness_token(self, key: str) -> Closeable:
        token = self.session.liveliness().declare_token(key)
        return self._keep(_Undeclarer(token.undeclare))

    def watch_liveliness(self, key_expr: str, handler: LivelinessHandler, *, history: bool = True) -> Closeable:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                handler(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            except Exception:
                log.exception("liveliness handler for %s raised", key_expr)

        zsub = self.session.liveliness().declare_subscriber(key_expr, on_sample, history=history)
        return self._keep(_Undeclarer(zsub.undeclare))

    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        replies = self.session.liveliness().get(key_expr, timeout=timeout_s)
        return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            closers, self._closers = self._closers, []
        for c in reversed(closers):
            try:
                c.close()
            except Exception:
                log.debug("undeclare failed during close", exc_info=True)
        self.session.close()
