"""TOML configuration decoded into typed msgspec Structs, with one clear error per invalid file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

import msgspec

T = TypeVar("T")


EXIT_CONFIG = 2  # the exit code of a process that refuses its configuration: restarting it will not help


class ConfigError(ValueError):
    """An invalid configuration: names the file, the field and the reason."""


DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"


class TlsConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Paths for Zenoh TLS with mutual authentication (the `lab` profile)."""

    root_ca: str
    cert: str
    key: str
    verify_name_on_connect: bool = True


class BusConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """How a process joins the bus. Peers connect to the router; multicast scouting stays off."""

    site: str = "sim"
    mode: Literal["peer", "client", "router"] = "peer"
    # None = take the endpoints from `zenoh_config` when given, else the loopback defaults below
    connect: list[str] | None = None
    listen: list[str] | None = None
    lease_ms: int = 3000
    # a client keeps trying to reach its router this long before its session fails to open (a router that is
    # still starting, a TLS handshake lost under load); a peer retries in the background anyway
    connect_timeout_s: Annotated[float, msgspec.Meta(gt=0.0, le=3600.0)] = 10.0
    shared_memory: bool = False
    zenoh_config: str | None = None  # a per-host JSON5 file (deploy/hosts/), applied before the fields here
    tls: TlsConfig | None = None
    # range-check decoded messages (common.validation); off by default: in-host traffic is trusted
    validate: bool = False
    max_skew_s: float | None = None  # with `validate`: refuse t_ns further than this from now; None = no check
    # Zenoh's own log filter (RUST_LOG syntax, RUST_LOG wins when set), e.g. ACL denials:
    # "warn,zenoh::net::routing::interceptor::access_control=trace". None = Zenoh logs nothing.
    zenoh_log: str | None = None

    def connect_endpoints(self) -> list[str]:
        if self.connect is not None:
            return self.connect
        return [] if self.mode == "router" else [DEFAULT_ROUTER_ENDPOINT]

    def listen_endpoints(self) -> list[str]:
        if self.listen is not None:
            return self.listen
        return [DEFAULT_ROUTER_ENDPOINT] if self.mode == "router" else ["tcp/127.0.0.1:0"]


class RuntimeConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """What the service runner itself needs."""

    name: str = ""
    health_period_s: float = 1.0
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    log_format: Literal["text", "json"] = "text"
    shutdown_timeout_s: float = 2.0


class ServiceConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Base of every service's configuration: `[bus]` and `[runtime]` tables plus the service's own."""

    bus: BusConfig = msgspec.field(default_factory=BusConfig)
    runtime: RuntimeConfig = msgspec.field(default_factory=RuntimeConfig)


def client_bus(
    site: str, connect: list[str] | None, zenoh_config: str | None = None, connect_timeout_s: float = 10.0
) -> BusConfig:
    """A one-off tool's session (the experimenter console, the session runner): a client of the router. With
    `zenoh_config` (a host file of deploy/hosts/, e.g. coordinator-host.json5 on a TLS lab) its endpoints and
    TLS come from the file unless `connect` is given; without, `connect` or the loopback router."""
    if zenoh_config is not None and not Path(zenoh_config).is_file():
        raise ValueError(f"--zenoh-config {zenoh_config}: no such file")
    if zenoh_config is None:
        connect = connect or [DEFAULT_ROUTER_ENDPOINT]
    return BusConfig(
        site=site, mode="client", connect=connect or None, listen=[], zenoh_config=zenoh_config,
        connect_timeout_s=connect_timeout_s,
    )  # fmt: skip


def _format_validation(path: str, exc: msgspec.ValidationError) -> str:
    text = str(exc)
    reason, sep, where = text.rpartition(" - at `")
    if sep:
        field = where.rstrip("`").removeprefix("$.") or "(top level)"
        return f"{path}: field {field}: {reason}"
    return f"{path}: {text}"


def parse_overrides(pairs: list[str]) -> dict[str, Any]:
    """`['bus.connect=["tcp/127.0.0.1:7448"]', 'runtime.name=x']` → nested dict; values are TOML literals,
    or plain strings when they do not parse as TOML."""
    tree: dict[str, Any] = {}
    for pair in pairs:
        dotted, sep, raw = pair.partition("=")
        if not sep or not dotted:
            raise ConfigError(f"override {pair!r} is not of the form section.field=value")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        node = tree
        *parents, leaf = dotted.split(".")
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {pair!r} sets a field inside a value")
        node[leaf] = value
    return tree


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_config(path: str | Path | None, cls: type[T], overrides: list[str] | None = None) -> T:
    """Reads a TOML file (or nothing) into `cls`, applying `section.field=value` overrides."""
    name = str(path) if path is not None else "(defaults)"
    data: dict[str, Any] = {}
    if path is not None:
        try:
            data = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise ConfigError(f"{name}: no such configuration file") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{name}: not valid TOML: {exc}") from None
    try:  # a table given partly in the file keeps the class's own defaults for the rest of it
        data = _merge(msgspec.to_builtins(cls()), data)
    except TypeError:
        pass  # the class has required fields: nothing to start from
    if overrides:
        data = _merge(data, parse_overrides(overrides))
    try:
        return msgspec.convert(data, cls, strict=True)
    except msgspec.ValidationError as exc:
        raise ConfigError(_format_validation(name, exc)) from None


def config_hash(cfg: msgspec.Struct) -> str:
    """A short stable hash of a decoded configuration (recorded in session metadata)."""
    import hashlib

    return hashlib.sha256(msgspec.json.encode(cfg, order="sorted")).hexdigest()[:16]
