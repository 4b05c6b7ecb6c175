"""`asa replay FILE [--speed X | --fast]`: republishes a recording on the bus with its original timing (or as
fast as possible, event time preserved: every message keeps its t_ns), so any service can be rerun on it."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from common.bus import Bus, InProcNetwork
from common.bus.keyexpr import intersects
from common.codec import parse_encoding
from common.config import BusConfig
from common.messages import message_type
from services.recorder.reader import RecordedMessage, read_recording, recordings_problem


def _remap(key: str, site: str | None) -> str:
    if site is None:
        return key
    parts = key.split("/", 2)
    return f"asa/{site}/{parts[2]}" if len(parts) == 3 else key


def select(
    messages: Iterable[RecordedMessage], only: list[str], exclude: list[str], site: str | None
) -> Iterator[tuple[str, RecordedMessage]]:
    """Filters by key expressions relative to `asa/<site>/` (e.g. `raw/**`) and remaps the site."""
    for rec in messages:
        rel = rec.key.split("/", 2)[2] if rec.key.count("/") >= 2 else rec.key
        if only and not any(intersects(o, rel) for o in only):
            continue
        if any(intersects(e, rel) for e in exclude):
            continue
        yield _remap(rec.key, site), rec


def _reliable(encoding: str) -> bool:
    return message_type(parse_encoding(encoding)[0]).DELIVERY.reliable


def replay_live(
    bus: Bus,
    messages: Iterable[tuple[str, RecordedMessage]],
    speed: float | None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Publishes with the recorded inter-message timing divided by `speed` (None = as fast as possible)."""
    n = 0
    t0_wall = t0_log = None
    for key, rec in messages:
        if speed is not None:
            if t0_log is None:
                t0_wall, t0_log = clock(), rec.log_time_ns
            due = t0_wall + (rec.log_time_ns - t0_log) / 1e9 / speed
            delay = due - clock()
            if delay > 0:
                sleep(delay)
        bus.publish_raw(key, rec.encoding, rec.payload, reliable=_reliable(rec.encoding))
        n += 1
    return n


def schedule_batch(network: InProcNetwork, messages: Iterable[tuple[str, RecordedMessage]]) -> int:
    """Schedules every message on an in-process network at its recorded log time (virtual time); the caller
    runs the network. The network's clock must not be past the first message."""
    session = network.session()
    n = 0
    for key, rec in messages:
        network.scheduler.call_at(
            rec.log_time_ns,
            lambda k=key, r=rec: session.publish_raw(k, r.encoding, r.payload, reliable=_reliable(r.encoding)),
        )
        n += 1
    return n


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", type=Path, help="recording file(s) (.mcap), in order")
    timing = parser.add_mutually_exclusive_group()
    timing.add_argument("--speed", type=float, default=1.0, help="playback speed factor (default 1.0)")
    timing.add_argument("--fast", action="store_true", help="as fast as possible (event time is preserved)")
    parser.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="KEYEXPR",
        help="replay only these keys, relative to asa/<site>/ (e.g. 'raw/**'); repeatable",
    )
    parser.add_argument(
        "--exclude",
        action="append",
        default=[],
        metavar="KEYEXPR",
        help="skip these keys (e.g. 'affect/**' to let a new estimator publish); repeatable",
    )
    parser.add_argument("--site", default=None, help="republish under this site instead of the recorded one")
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447", help="router endpoint")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from common.bus import open_zenoh

    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0):
        print(f"asa replay: --speed must be a finite number > 0, got {args.speed}", file=sys.stderr)
        return 2
    problem = recordings_problem(list(args.files))
    if problem:
        print(f"asa replay: {problem}", file=sys.stderr)
        return 2
    bus = open_zenoh(BusConfig(site=args.site or "replay", connect=[args.connect]))
    try:
        time.sleep(0.5)  # let subscriptions propagate before the first message
        messages = select(read_recording(list(args.files)), args.only, args.exclude, args.site)
        n = replay_live(bus, messages, None if args.fast else args.speed)
    finally:
        bus.close()
    print(f"asa replay: {n} messages republished")
    return 0
