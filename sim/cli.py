"""`asa sim …`: the simulator live (`run`), the batch study (`study`), its calibration files, its benchmark."""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from common.runtime import add_service_arguments
    from sim import calibration

    sub = parser.add_subparsers(dest="sim_command", metavar="WHAT", required=True)
    run = sub.add_parser("run", help="the simulator live over Zenoh: world, operator, simulated devices")
    add_service_arguments(run)
    cal = sub.add_parser("calibration", help="write the simulated camera's calibration files")
    calibration.add_arguments(cal)
    try:
        from sim import study
    except ImportError:  # the batch study lands with the study tooling
        return
    st = sub.add_parser("study", help="the whole study in batch: participants × groups × tasks × trials")
    study.add_arguments(st)


def run(args: argparse.Namespace) -> int:
    if args.sim_command == "run":
        from common.config import ConfigError, load_config
        from common.runtime import run_live
        from sim.node import Simulator

        try:
            cfg = load_config(args.config, Simulator.Config, args.overrides)
        except ConfigError as exc:
            print(f"asa sim run: {exc}", file=sys.stderr)
            return 2
        return run_live(Simulator, cfg)
    if args.sim_command == "calibration":
        from sim import calibration

        return calibration.run(args)
    from sim import study

    return study.run(args)
