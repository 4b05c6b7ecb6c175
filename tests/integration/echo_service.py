"""Two small services built on the real runtime, for the integration tests: `ponger` echoes typed pings,
`pinger` publishes a ping every 50 ms and counts the pongs it gets back (reported in its health)."""

from __future__ import annotations

import sys

from common import keys
from common.bus import Mode
from common.config import ServiceConfig
from common.messages import TaskEvent
from common.runtime import Service, ServiceContext, main_for


def ping_key(site: str) -> str:
    return keys.root(site) + "/test/ping"


def pong_key(site: str) -> str:
    return keys.root(site) + "/test/pong"


class Ponger(Service):
    name = "ponger"
    Config = ServiceConfig

    def start(self, ctx: ServiceContext) -> None:
        self.ctx = ctx
        self.echoed = 0
        ctx.subscribe(ping_key(ctx.site), TaskEvent, self.on_ping, mode=Mode.FIFO, capacity=256)

    def on_ping(self, key: str, msg: TaskEvent) -> None:
        self.echoed += 1
        self.ctx.publish(pong_key(self.ctx.site), msg)

    def health_extra(self) -> dict[str, float]:
        return {"echoed": float(self.echoed)}


class Pinger(Service):
    name = "pinger"
    Config = ServiceConfig

    def start(self, ctx: ServiceContext) -> None:
        self.ctx = ctx
        self.sent = 0
        self.pongs = 0
        ctx.subscribe(pong_key(ctx.site), TaskEvent, self.on_pong, mode=Mode.FIFO, capacity=256)
        ctx.every(0.05, self.ping)

    def ping(self, now_ns: int) -> None:
        self.sent += 1
        msg = TaskEvent(t_ns=now_ns, participant="p", group="C", task=1, trial=self.sent, kind="progress")
        self.ctx.publish(ping_key(self.ctx.site), msg)

    def on_pong(self, key: str, msg: TaskEvent) -> None:
        if msg.participant == "p":
            self.pongs += 1

    def health_extra(self) -> dict[str, float]:
        return {"sent": float(self.sent), "pongs": float(self.pongs)}


if __name__ == "__main__":
    role = sys.argv.pop(1)
    sys.exit(main_for({"ponger": Ponger, "pinger": Pinger}[role]))
