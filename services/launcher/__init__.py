"""`asa up`: the router and every service of a deploy profile as child processes, stopped cleanly."""

from __future__ import annotations

import argparse
import logging
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from common import keys
from common.bus import open_zenoh
from common.config import BusConfig, ConfigError
from services.launcher.profile import Profile, load_profile
from services.launcher.supervisor import REPO_ROOT, Supervisor

log = logging.getLogger("asa.up")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="sim", help="deploy profile name (deploy/profiles/NAME.toml) or path")
    parser.add_argument("--for", dest="duration_s", type=float, default=None, metavar="SECONDS",
                        help="stop after this many seconds (default: run until Ctrl-C)")
    parser.add_argument("--port", type=int, default=None, help="router TCP port on 127.0.0.1 (overrides the profile)")
    parser.add_argument("--runs-dir", default=str(REPO_ROOT / "runs"), help="where runs/<timestamp>/ goes")


def _endpoint(profile: Profile, port: int | None) -> str:
    if port is None:
        return profile.router_endpoint
    return f"tcp/127.0.0.1:{port}"


def _check_port_free(endpoint: str) -> None:
    proto, _, addr = endpoint.partition("/")
    host, _, port = addr.rpartition(":")
    if proto != "tcp" or not port.isdigit():
        return
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, int(port)))
        except OSError as exc:
            raise ConfigError(f"router endpoint {endpoint} is in use ({exc.strerror}); pass --port N") from None


def _wait_until_up(bus, sup: Supervisor, profile: Profile, stop: threading.Event) -> bool:
    wanted = {keys.liveliness(profile.site, c.name) for c in sup.children if c.entry.required}
    deadline = time.monotonic() + profile.start_timeout_s
    while time.monotonic() < deadline and not stop.is_set():
        seen = set(bus.alive(keys.liveliness(profile.site, "*"), timeout_s=0.5))
        if wanted <= seen:
            return True
        for child in sup.exited():
            log.error("%s exited with %s while starting:\n%s", child.name, child.exits[-1], sup.log_tail(child))
            return False
        time.sleep(0.2)
    missing = sorted(k.rsplit("/", 1)[-1] for k in wanted - set(bus.alive(keys.liveliness(profile.site, "*"))))
    if missing:
        log.error("not up after %.0f s: %s", profile.start_timeout_s, ", ".join(missing))
    return not missing


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="asa up: %(message)s", stream=sys.stdout)
    try:
        profile = load_profile(args.profile)
        endpoint = _endpoint(profile, args.port)
        _check_port_free(endpoint)
    except ConfigError as exc:
        print(f"asa up: {exc}", file=sys.stderr)
        return 2
    run_dir = Path(args.runs_dir) / time.strftime("%Y%m%d-%H%M%S")
    run_dir.mkdir(parents=True, exist_ok=True)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    sup = Supervisor(profile, run_dir, endpoint)
    sup.start_all()  # before any Zenoh session exists in this process: never fork after opening one
    log.info("profile %s: %d services, router %s, logs in %s", args.profile, len(sup.children), endpoint, run_dir)
    ok = False
    bus = None
    try:
        bus = open_zenoh(BusConfig(site=profile.site, connect=[endpoint], listen=["tcp/127.0.0.1:0"]))
        ok = _wait_until_up(bus, sup, profile, stop)
        if ok:
            log.info("up: %s", ", ".join(c.name for c in sup.children))
            deadline = None if args.duration_s is None else time.monotonic() + args.duration_s
            while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
                for child in sup.exited():
                    log.error("%s exited with %s:\n%s", child.name, child.exits[-1], sup.log_tail(child))
                    ok = False
                stop.wait(0.2)
    finally:
        if bus is not None:
            bus.close()
        codes = sup.stop_all()
    bad = {name: code for name, code in codes.items() if code not in (0, None)}
    log.info("stopped; exit codes %s; logs in %s", codes, run_dir)
    if bad:
        log.error("services that did not stop cleanly: %s", bad)
    return 0 if ok and not bad else 1
