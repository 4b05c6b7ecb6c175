"""`asa trial start|end|error|stop|exit`: the experimenter console's task events, published on a live bus.

`start`, `end`, `error` and `exit` publish a TaskEvent for the named trial on keys.task_events; `stop` publishes
an OperatorStop on keys.operator_stop (and `stop --release` lifts it), so the coordinator aborts any episode and
opens none until the stop is released.
"""

from __future__ import annotations

import argparse
import sys
import time

import zenoh

from common import keys
from common.bus import Bus, open_zenoh
from common.config import DEFAULT_ROUTER_ENDPOINT, client_bus
from common.messages import Message, OperatorStop, TaskEvent
from common.time import wall_ns

ACTIONS = ("start", "end", "error", "stop", "exit")
STOP_SOURCE = "experimenter console"
CONNECT_TIMEOUT_S = 3.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=ACTIONS, help="the trial event to publish (stop: an operator stop)")
    parser.add_argument("--participant", help="participant id, e.g. P07")
    parser.add_argument("--group", help="study group: A (manual), B (geometry), C (affect)")
    parser.add_argument("--task", type=int, help="task number (1–3)")
    parser.add_argument("--trial", type=int, help="trial number (1–3)")
    parser.add_argument("--detail", default="", help="free text: the error, why the trial ended or stopped")
    parser.add_argument("--result", choices=("success", "failure"), help="end: whether the task was completed")
    parser.add_argument("--release", action="store_true", help="stop: release the console's stop")
    parser.add_argument("--site", default="sim", help="the bus site (default: sim)")
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"router endpoint to connect to (repeatable; default {DEFAULT_ROUTER_ENDPOINT}, or the --zenoh-config's)",
    )
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="this host's Zenoh config (deploy/hosts/coordinator-host.json5 on a TLS lab): its router and certificate",
    )
    parser.add_argument(
        "--linger-s", type=float, default=0.5, help="seconds to stay connected so the message is delivered"
    )


def trial_message(args: argparse.Namespace, t_ns: int) -> tuple[str, Message]:
    """The key and message an invocation publishes; ValueError names what is missing or wrong."""
    if args.action == "stop":
        reason = args.detail or ("released by the experimenter" if args.release else "stopped by the experimenter")
        return keys.operator_stop(args.site), OperatorStop(
            t_ns=t_ns, source=STOP_SOURCE, active=not args.release, reason=reason
        )
    if args.release:
        raise ValueError("--release applies to 'stop' only")
    missing = [f"--{name}" for name in ("participant", "group", "task", "trial") if getattr(args, name) is None]
    if missing:
        raise ValueError(f"'{args.action}' needs {', '.join(missing)}")
    if args.task < 1 or args.trial < 1:
        raise ValueError(f"--task and --trial count from 1, got task {args.task}, trial {args.trial}")
    if args.result is not None and args.action != "end":
        raise ValueError("--result applies to 'end' only")
    success = None if args.result is None else args.result == "success"
    event = TaskEvent(
        t_ns=t_ns,
        participant=args.participant,
        group=args.group,
        task=args.task,
        trial=args.trial,
        kind=args.action,
        success=success,
        detail=args.detail,
    )
    return keys.task_events(args.site), event


def _routing_ready(bus: Bus, site: str, timeout_s: float) -> list[str]:
    """Waits until the session sees the site's liveliness tokens (the router holds one): by then the router has
    told this fresh session who subscribes, and a put is no longer dropped for want of a known subscriber."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        seen = bus.alive(keys.liveliness(site, keys.WILD), timeout_s=0.5)
        if seen:
            return seen
        time.sleep(0.05)
    return []


def run(args: argparse.Namespace) -> int:
    try:
        key, msg = trial_message(args, wall_ns())
        # a client: everything goes through the router, with no peer links to set up for one message
        cfg = client_bus(args.site, args.connect, args.zenoh_config, connect_timeout_s=CONNECT_TIMEOUT_S)
    except ValueError as exc:
        print(f"asa trial: {exc}", file=sys.stderr)
        return 2
    router = ", ".join(cfg.connect) if cfg.connect else f"the router of {cfg.zenoh_config}"
    try:
        bus = open_zenoh(cfg)
    except zenoh.ZError as exc:
        print(f"asa trial: cannot reach {router} within {CONNECT_TIMEOUT_S:g} s: {exc}", file=sys.stderr)
        return 1
    try:
        seen = _routing_ready(bus, args.site, CONNECT_TIMEOUT_S)
        if not seen:
            print(
                f"asa trial: warning: no service is visible on site {args.site!r} via "
                f"{router} after {CONNECT_TIMEOUT_S:g} s; publishing anyway",
                file=sys.stderr,
            )
        elif keys.liveliness(args.site, "coordinator") not in seen:
            print(f"asa trial: warning: no coordinator is alive on site {args.site!r}", file=sys.stderr)
        bus.publish(key, msg)
        time.sleep(max(0.0, args.linger_s))
    finally:
        bus.close()
    print(f"published {type(msg).__name__} on {key}: {msg}")
    return 0
