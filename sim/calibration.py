"""`asa sim calibration`: the simulated overhead camera's camera → pair-base transforms as calibration files,
exactly as `asa calibrate camera` writes them for a real camera (the perception box loads either)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from common.labels import PAIRS
from services.perception.calibration import CameraCalibration, calibration_path, save_calibration
from sim.camera.config import load_camera_config
from sim.camera.rgbd import RgbdCamera
from sim.world.config import load_world_config
from sim.world.world import World

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DIR = REPO_ROOT / "deploy" / "calibration" / "sim"


def sim_calibrations() -> list[CameraCalibration]:
    world = World(load_world_config())
    camera = RgbdCamera(load_camera_config(), world.base_poses())
    out = []
    for pair in PAIRS:
        T = camera.T_base_cam(pair)
        out.append(
            CameraCalibration(
                camera_id=camera.config.camera_id,
                pair_id=pair,
                T_base_cam=tuple(tuple(round(float(v), 12) for v in row) for row in T),  # type: ignore[arg-type]
                rms_m=0.0,
                residuals_m=(),
                created="simulator ground truth (sim/config/world.toml, camera.toml)",
            )
        )
    return out


def write_sim_calibrations(directory: Path = DEFAULT_DIR) -> list[Path]:
    paths = []
    for cal in sim_calibrations():
        paths.append(save_calibration(cal, calibration_path(directory, cal.camera_id, cal.pair_id)))
    return paths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=DEFAULT_DIR, help="directory for <camera>.<pair>.json")


def run(args: argparse.Namespace) -> int:
    try:
        paths = write_sim_calibrations(args.out)
    except OSError as exc:  # a file in the way of the directory, no permission
        print(f"asa sim calibration: cannot write to {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    for path in paths:
        print(f"wrote {path}")
    return 0
