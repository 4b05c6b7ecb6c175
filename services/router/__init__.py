"""The site's Zenoh router: a Python process opening Zenoh in router mode (`zenohd` is not packaged)."""

from __future__ import annotations

import msgspec

from common.config import BusConfig, ServiceConfig
from common.runtime import Service, ServiceContext


def _router_bus() -> BusConfig:
    return BusConfig(mode="router")


class RouterConfig(ServiceConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    bus: BusConfig = msgspec.field(default_factory=_router_bus)


class Router(Service):
    """Routes every peer of the site; holds its own liveliness token and reports health like a service."""

    name = "router"
    Config = RouterConfig

    def start(self, ctx: ServiceContext) -> None:
        if self.config.bus.mode != "router":
            raise ValueError(f"the router needs bus.mode = 'router', configured {self.config.bus.mode!r}")
        ctx.log.info("routing on %s", ", ".join(self.config.bus.listen_endpoints()))
