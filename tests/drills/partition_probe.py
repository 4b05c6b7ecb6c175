"""The far "host" of the partition drill: runs inside its own network namespace, joins the router across the
veth link (listening on its own address, as a lab host does) and prints one line per event on stdout:
`estimate <t>`, `alive <t>`, `gone <t>` (CLOCK_MONOTONIC, which network namespaces share)."""

from __future__ import annotations

import sys
import time

from common import keys
from common.bus import open_zenoh
from common.config import BusConfig
from common.messages import AffectEstimate


def main(endpoint: str, listen: str, site: str, seconds: float) -> None:
    def say(event: str) -> None:
        print(f"{event} {time.monotonic():.4f}", flush=True)

    with open_zenoh(BusConfig(site=site, connect=[endpoint], listen=[listen], lease_ms=1000)) as bus:
        bus.subscribe(keys.affect(site, "*"), AffectEstimate, lambda k, m: say("estimate"))
        bus.watch_liveliness(keys.liveliness(site, "estimator"), lambda k, alive: say("alive" if alive else "gone"))
        say("ready")
        time.sleep(seconds)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]))
