"""`asa up`: the router and every service of a deploy profile as child processes, stopped cleanly."""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from common import keys
from common.argtypes import positive_seconds
from common.bus import open_zenoh
from common.config import BusConfig, ConfigError, ServiceConfig, load_config
from common.labels import GROUPS
from services.bench.loopback import wait_for_port
from services.launcher.monitor import StackMonitor, format_summary
from services.launcher.profile import Profile, load_profile
from services.launcher.supervisor import REPO_ROOT, Supervisor

log = logging.getLogger("asa.up")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="sim", help="deploy profile name (deploy/profiles/NAME.toml) or path")
    parser.add_argument(
        "--for",
        dest="duration_s",
        type=positive_seconds,
        default=None,
        metavar="SECONDS",
        help="stop after this many seconds (default: run until Ctrl-C)",
    )
    parser.add_argument("--port", type=int, default=None, help="router TCP port on 127.0.0.1 (overrides the profile)")
    parser.add_argument("--runs-dir", default=str(REPO_ROOT / "runs"), help="where runs/<timestamp>/ goes")
    parser.add_argument("--group", choices=GROUPS, default=None, help="the simulated participant's group (A|B|C)")
    parser.add_argument("--seed", type=int, default=None, help="the simulation's seed")


def _endpoint(profile: Profile, port: int | None) -> str:
    if port is None:
        return profile.router_endpoint
    return f"tcp/127.0.0.1:{port}"


def _launcher_bus(profile: Profile, endpoint: str) -> BusConfig:
    """The launcher's own session: a peer on loopback, or what the profile says (a TLS client, say)."""
    base = [f"bus.site={profile.site!r}", f'bus.connect=["{endpoint}"]', 'bus.listen=["tcp/127.0.0.1:0"]']
    return load_config(None, ServiceConfig, [*base, *profile.launcher_bus]).bus


def _wait_for_router(endpoint: str, timeout_s: float) -> None:
    _, _, addr = endpoint.partition("/")
    host, _, port = addr.rpartition(":")
    if port.isdigit() and host in ("127.0.0.1", "localhost"):
        wait_for_port(int(port), timeout_s)


def _check_files(bus: BusConfig) -> None:
    if bus.tls is not None:
        for what, path in (("root CA", bus.tls.root_ca), ("certificate", bus.tls.cert), ("key", bus.tls.key)):
            if not (REPO_ROOT / path).exists() and not Path(path).exists():
                raise ConfigError(f"the profile's {what} {path} does not exist: run deploy/certs.sh runs/certs first")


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


def _watch(sup: Supervisor, monitor: StackMonitor, stop: threading.Event, duration_s: float | None) -> bool:
    """Until Ctrl-C or the duration: one refreshing status line on a terminal, a line every 10 s otherwise."""
    ok = True
    tty = sys.stdout.isatty()
    deadline = None if duration_s is None else time.monotonic() + duration_s
    last_line = 0.0
    while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
        for child in sup.exited():
            print(file=sys.stdout)
            log.error("%s exited with %s:\n%s", child.name, child.exits[-1], sup.log_tail(child))
            if not sup.restart(child):
                ok = False
        now = time.monotonic()
        if tty:
            line = monitor.status_line()
            width = shutil.get_terminal_size((120, 20)).columns - 1
            sys.stdout.write("\r" + line[:width].ljust(width))
            sys.stdout.flush()
        elif now - last_line >= 10.0:
            print(f"asa up: {monitor.status_line()}", flush=True)
            last_line = now
        stop.wait(0.5)
    if tty:
        sys.stdout.write("\n")
    return ok


def _write_summary(run_dir: Path, summary: dict) -> None:
    recordings = sorted(run_dir.glob("*.mcap"))
    summary["recording"] = str(recordings[0]) if len(recordings) == 1 else [str(p) for p in recordings] or None
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    text = format_summary(summary)
    (run_dir / "summary.txt").write_text(text + "\n")
    print(text)
    print(f"summary: {run_dir / 'summary.json'}")


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="asa up: %(message)s", stream=sys.stdout)
    try:
        profile = load_profile(args.profile)
        endpoint = _endpoint(profile, args.port)
        _check_port_free(endpoint)
        _check_files(_launcher_bus(profile, endpoint))
    except ConfigError as exc:
        print(f"asa up: {exc}", file=sys.stderr)
        return 2
    run_dir = Path(args.runs_dir) / time.strftime("%Y%m%d-%H%M%S")
    run_dir.mkdir(parents=True, exist_ok=True)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    sup = Supervisor(profile, run_dir, endpoint, {"group": args.group, "seed": args.seed})
    sup.start_all()  # before any Zenoh session exists in this process: never fork after opening one
    log.info("profile %s: %d services, router %s, logs in %s", args.profile, len(sup.children), endpoint, run_dir)
    ok = False
    bus = None
    summary: dict | None = None
    try:
        _wait_for_router(endpoint, profile.start_timeout_s)  # a client session does not retry its first connect
        bus = open_zenoh(_launcher_bus(profile, endpoint))
        ok = _wait_until_up(bus, sup, profile, stop)
        if ok:
            log.info("up: %s", ", ".join(c.name for c in sup.children))
            monitor = StackMonitor(bus, profile.site)
            t_up = time.monotonic()
            ok = _watch(sup, monitor, stop, args.duration_s)
            summary = monitor.summary(time.monotonic() - t_up)
    finally:
        if bus is not None:
            bus.close()
        codes = sup.stop_all()
    bad = {name: code for name, code in codes.items() if code not in (0, None)}
    if summary is not None:
        summary["restarts"] = {c.name: c.restarts for c in sup.children if c.restarts}
        _write_summary(run_dir, summary)
    log.info("stopped; exit codes %s; logs in %s", codes, run_dir)
    if bad:
        log.error("services that did not stop cleanly: %s", bad)
    return 0 if ok and not bad else 1
