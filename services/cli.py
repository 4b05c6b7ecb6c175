"""The `asa` command: one subcommand per service and tool; each only parses arguments and calls library code."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    name: str
    help: str
    target: str  # "package.module:attr": a Service subclass, or a module with add_arguments() and run(args)


COMMANDS: tuple[Command, ...] = (
    Command("up", "run the router and every service of a deploy profile (default: the simulator)", "services.launcher"),
    Command("router", "the site's Zenoh router (router mode; zenohd is not packaged)", "services.router:Router"),
    Command(
        "sensor_hub",
        "the operator station's sensors: 2× Polar Verity Sense (BLE), LD6002 radar, face camera",
        "services.sensor_hub.node:SensorHub",
    ),
    Command(
        "perception",
        "the perception box: RGB-D object localization, target cache and queryable",
        "services.perception.node:Perception",
    ),
    Command(
        "calibrate",
        "calibration tools: `asa calibrate camera` (camera → arm-base transform)",
        "services.perception.calibrate_cli",
    ),
    Command(
        "record",
        "the recorder: every message of the site into MCAP (Foxglove-readable, replayable)",
        "services.recorder.node:Recorder",
    ),
    Command(
        "replay",
        "republish a recording on the bus with its original timing (--speed X | --fast)",
        "services.recorder.replay",
    ),
    Command(
        "coordinator",
        "the assist coordinator: assistance policy per group, trigger, assist episodes",
        "services.coordinator.node:Coordinator",
    ),
    Command(
        "trial",
        "experimenter console: publish a trial start/end/error/exit or an operator stop on the live bus",
        "services.coordinator.console",
    ),
    Command(
        "train",
        "train the fusion estimator (simulated data or a study folder) and export it to ONNX",
        "services.estimator.training.cli:TRAIN",
    ),
    Command("export", "export a fusion checkpoint to ONNX with its manifest", "services.estimator.training.cli:EXPORT"),
    Command(
        "train-face-heads",
        "train the face pooling and CORAL heads on DAiSEE-format labels",
        "services.estimator.training.cli:FACE_HEADS",
    ),
    Command(
        "estimator",
        "the estimator: causal physiology/motion features, face token, masked-attention fusion (ONNX)",
        "services.estimator.node:Estimator",
    ),
    Command(
        "arm_controller",
        "the arm controller: manual relay of both pairs, assist trajectories with handover, safety stops",
        "services.arm_controller.node:ArmController",
    ),
    Command(
        "analyze",
        "study metrics and figures: state proportions, surveys, estimator comparison, report",
        "services.study.cli",
    ),
    Command("sim", "the simulator: 'sim run' live, 'sim study' batch, 'sim calibration' files", "sim.cli"),
    Command(
        "dashboard",
        "the live dashboard: operator view (camera, assist banner, stop), experimenter view (timelines, health)",
        "services.dashboard.node:Dashboard",
    ),
    Command(
        "export-study",
        "build the study dataset layout (trials, annotations, predictions) from recordings",
        "services.study.export",
    ),
    Command(
        "annotate",
        "the participant's self-annotation of a recording's flagged moments (local web page)",
        "services.study.annotate.cli",
    ),
    Command(
        "eval",
        "rerun the estimator offline on a recording and score it against the recording's annotations",
        "services.estimator.eval",
    ),
    Command(
        "baselines",
        "the comparison table: fusion vs face-only, physiology-only and prior on held-out participants",
        "services.estimator.baselines",
    ),
    Command(
        "session",
        "a guided study session: consent, sensor checks, baseline, trials, self-annotation, adaptation, survey",
        "services.session.cli",
    ),
    Command("bench", "run the benchmarks and print their figures against targets and baselines", "services.bench"),
)


def _resolve(target: str) -> object:
    module, _, attr = target.partition(":")
    mod = importlib.import_module(module)
    return getattr(mod, attr) if attr else mod


def _service_runner(cls: type) -> tuple[Callable[[argparse.ArgumentParser], None], Callable[..., int]]:
    from common.config import ConfigError, load_config
    from common.runtime import add_service_arguments, run_live

    def run(args: argparse.Namespace) -> int:
        try:
            cfg = load_config(args.config, cls.Config, args.overrides)
        except ConfigError as exc:
            print(f"asa {cls.name}: {exc}", file=sys.stderr)
            return 2
        return run_live(cls, cfg)

    return add_service_arguments, run


def build_parser(argv: Sequence[str]) -> tuple[argparse.ArgumentParser, dict[str, Callable[..., int]]]:
    parser = argparse.ArgumentParser(
        prog="asa", description="ASA — Affective Shared Autonomy: services, simulator and study tools."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    runners: dict[str, Callable[..., int]] = {}
    wanted = next((a for a in argv if not a.startswith("-")), None)
    for cmd in COMMANDS:
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        if cmd.name != wanted:
            continue  # import only the chosen command's code: `asa --help` stays fast
        obj = _resolve(cmd.target)
        if isinstance(obj, type):
            add, run = _service_runner(obj)
        else:
            add, run = obj.add_arguments, obj.run
        add(p)
        runners[cmd.name] = run
    return parser, runners


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser, runners = build_parser(argv)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    return int(runners[args.command](args) or 0)


if __name__ == "__main__":
    sys.exit(main())
