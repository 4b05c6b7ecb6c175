"""`asa calibrate camera …`: the calibration tools grouped under one subcommand."""

from __future__ import annotations

import argparse

from services.perception import calibration


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="what", metavar="WHAT", required=True)
    camera = sub.add_parser("camera", help="camera → pair-base transform from ≥ 4 point correspondences (Kabsch)")
    calibration.add_arguments(camera)


def run(args: argparse.Namespace) -> int:
    return calibration.run(args)
