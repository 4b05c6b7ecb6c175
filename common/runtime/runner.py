"""Runs a service: live over Zenoh from the command line, or in batch on an in-process network."""

from __future__ import annotations

import argparse
import gc
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from common import keys
from common.bus import InProcBus, InProcNetwork, open_zenoh
from common.config import EXIT_CONFIG, ConfigError, ServiceConfig, load_config
from common.runtime.batch import BatchContext
from common.runtime.health import HealthReporter, LoopLag
from common.runtime.live import LiveContext
from common.runtime.logs import setup_logging
from common.runtime.service import Service

log = logging.getLogger("asa.runtime")


def service_name(cls: type[Service], cfg: ServiceConfig) -> str:
    return cfg.runtime.name or cls.name


def add_service_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="TOML configuration file (defaults are used when omitted)")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help="override a configuration field (TOML value), e.g. --set 'bus.connect=[\"tcp/10.0.0.2:7447\"]'",
    )


def _watchdog(timeout_s: float) -> None:
    """Guarantees the process ends within the shutdown budget even if a device or session hangs."""

    def force_exit() -> None:
        log.error("shutdown took longer than %.1f s; exiting hard", timeout_s)
        logging.shutdown()
        os._exit(3)

    t = threading.Timer(timeout_s, force_exit)
    t.daemon = True
    t.start()


def _stop_with_parent(ctx: LiveContext, timeout_s: float) -> Callable[[], None]:
    """Under `asa up` (ASA_PARENT_PID set), a child stops when its launcher is gone: no orphans. Returns what
    ends the watch (the watching thread holds the context, and through it the service, until it returns)."""
    parent = os.environ.get("ASA_PARENT_PID")
    if not parent or not parent.isdigit():
        return lambda: None
    done = threading.Event()

    def watch() -> None:
        while not ctx.stopping and not done.is_set():
            if os.getppid() != int(parent):
                log.warning("launcher (pid %s) is gone; stopping", parent)
                _watchdog(timeout_s)
                ctx.stop()
                return
            done.wait(0.5)

    thread = threading.Thread(target=watch, name="parent-watch", daemon=True)
    thread.start()

    def end() -> None:
        done.set()
        thread.join(timeout=1.0)

    return end


def run_live(cls: type[Service], cfg: ServiceConfig) -> int:
    """Opens the session, declares the liveliness token, runs until SIGTERM/SIGINT, closes within budget.

    A ValueError or FileNotFoundError while the service is built or started is its configuration (a rate out of
    range, a model file missing): logged as one line, and the exit code is EXIT_CONFIG, which neither `asa up`
    nor the systemd units restart."""
    try:
        return _serve(cls, cfg)
    finally:
        _release_frozen()


def _serve(cls: type[Service], cfg: ServiceConfig) -> int:
    name = service_name(cls, cfg)
    setup_logging(name, cfg.runtime.log_level, cfg.runtime.log_format)
    bus = open_zenoh(cfg.bus)
    lag = LoopLag()
    ctx = LiveContext(bus, name, lag)

    def on_signal(signum: int, _frame: object) -> None:
        if not ctx.stopping:
            log.info("received %s, stopping", signal.Signals(signum).name)
            _watchdog(cfg.runtime.shutdown_timeout_s)
        ctx.stop()

    handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
    end_watch = _stop_with_parent(ctx, cfg.runtime.shutdown_timeout_s)
    try:
        service: Service | None = None
        try:
            service = cls(cfg)
            service.start(ctx)
        except (ValueError, FileNotFoundError) as exc:
            log.error("%s cannot start: %s", name, exc)
            log.debug("%s start-up failure", name, exc_info=True)
            try:
                if service is not None:
                    service.stop()
            finally:
                bus.close()
            return EXIT_CONFIG
        try:
            HealthReporter(ctx, service, lag, cfg.runtime.health_period_s)
            bus.liveliness_token(keys.liveliness(bus.site, name))
            # the start-up heap (models, tables, imports) never dies: keep it out of every later collection, whose
            # pauses would otherwise land in the control loops and the estimate latency
            gc.collect()
            gc.freeze()
            log.info(
                "%s running on site %r (connect=%s listen=%s)",
                name,
                bus.site,
                cfg.bus.connect_endpoints(),
                cfg.bus.listen_endpoints(),
            )
            ctx.run()
        finally:
            try:
                service.stop()
            finally:
                bus.close()
        log.info("%s stopped", name)
        return 0
    finally:  # nothing that outlives this call may hold the context (see `_release_frozen`)
        end_watch()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def _release_frozen() -> None:
    """Collects what `gc.freeze()` kept once the service is gone, so that extension objects (the arm
    controller's Ruckig planners) are destroyed before the interpreter shuts down, not leaked at exit (nanobind
    prints a page of "leaked instance" warnings for each one)."""
    gc.unfreeze()
    gc.collect()


def main_for(cls: type[Service], argv: Sequence[str] | None = None) -> int:
    """The `__main__` of a service: parse --config/--set, load the typed config, run live."""
    parser = argparse.ArgumentParser(prog=f"asa {cls.name}", description=(cls.__doc__ or "").strip().split("\n")[0])
    add_service_arguments(parser)
    args = parser.parse_args(argv)
    try:
        cfg = load_config(args.config, cls.Config, args.overrides)
    except ConfigError as exc:
        print(f"asa {cls.name}: {exc}", file=sys.stderr)
        return 2
    return run_live(cls, cfg)


@dataclass
class BatchService:
    """A service started on an in-process network, with its context and bus session."""

    service: Service
    ctx: BatchContext
    bus: InProcBus
    health: HealthReporter

    def close(self) -> None:
        self.service.stop()
        self.bus.close()


def start_batch(cls: type[Service], cfg: ServiceConfig, network: InProcNetwork) -> BatchService:
    """Starts a service on `network` (virtual time); the caller drives `network.run_until`."""
    bus = network.session()
    name = service_name(cls, cfg)
    ctx = BatchContext(bus, name)
    service = cls(cfg)
    service.start(ctx)
    health = HealthReporter(ctx, service, LoopLag(), cfg.runtime.health_period_s)
    bus.liveliness_token(keys.liveliness(bus.site, name))
    return BatchService(service, ctx, bus, health)
