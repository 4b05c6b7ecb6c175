"""The bus: one interface, a Zenoh implementation and an in-process one (DESIGN.md §3.2)."""

from common.bus.base import Bus, Closeable, Mode, Publisher, RawMessage
from common.bus.channel import Subscription
from common.bus.inproc import InProcBus, InProcNetwork, Scheduler
from common.config import BusConfig

__all__ = [
    "Bus",
    "Closeable",
    "InProcBus",
    "InProcNetwork",
    "Mode",
    "Publisher",
    "RawMessage",
    "Scheduler",
    "Subscription",
    "open_zenoh",
]


def open_zenoh(cfg: BusConfig) -> Bus:
    """Opens a ZenohBus from a BusConfig (imported lazily, so batch runs never load zenoh)."""
    from common.bus.zenoh_bus import ZenohBus

    return ZenohBus(cfg)
