"""`asa eval --recording FILE [--model PATH]`: reruns the estimator offline on a recording's raw samples (the
same service code, batch, virtual time at the recorded log times) and scores the rerun and the recorded
estimates against the recording's self-annotations (match within the tolerance, accuracy, weighted F1, …)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common import keys
from common.argtypes import non_negative_seconds
from common.bus import InProcNetwork
from common.config import load_config
from common.messages import AffectEstimate
from common.runtime import start_batch
from services.recorder.reader import read_metadata, read_recording, recordings_problem
from services.recorder.replay import schedule_batch, select
from services.study.dataset import load_table
from services.study.estimation import estimation_json, evaluate_methods
from services.study.export import collect
from services.study.tables import Annotations, DatasetError

RERUN = "rerun"


def rerun_estimates(recordings: list[Path], model: Path | None, operator: str) -> list[AffectEstimate]:
    """The estimator's output on the recorded raw samples (raw/** and sensor status), in virtual time."""
    from services.estimator.node import Estimator, EstimatorConfig

    first = next(iter(read_recording(recordings)), None)
    if first is None:
        raise ValueError(f"{recordings[0]}: the recording holds no messages")
    site = first.key.split("/")[1]
    network = InProcNetwork(site)
    # start where the recorded session started, so the estimator's 10 Hz grid falls where it fell then
    start = int(read_metadata(recordings[0]).get("asa.session", {}).get("start_t_ns", first.log_time_ns - 1))
    network.clock.advance_to(min(start, first.log_time_ns - 1))
    overrides = [f"operator={operator!r}", "runtime.health_period_s=60.0"]
    if model is not None:
        overrides.append(f"model_path={str(model)!r}")
    svc = start_batch(Estimator, load_config(None, EstimatorConfig, overrides), network)
    out: list[AffectEstimate] = []
    network.session().subscribe(keys.affect(site, "*"), AffectEstimate, lambda k, m: out.append(m), capacity=1 << 16)
    # the samples, the sensors' status, and the operator's baseline (a session normalised live is rerun
    # normalised too)
    messages = select(read_recording(recordings), ["raw/**", "sensor/**", "study/baseline/**"], ["raw/rgbd/**"], None)
    last = 0
    for key, rec in messages:  # streamed: virtual time runs up to each message before the next is read
        network.run_until(max(network.clock.now_ns(), rec.log_time_ns - 1))
        last = max(last, rec.log_time_ns)
        schedule_batch(network, [(key, rec)])
    network.run_until(last + 1_000_000_000)
    svc.close()
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recording", type=Path, nargs="+", required=True, help="recording file(s) (.mcap)")
    parser.add_argument("--model", type=Path, default=None, help="fusion ONNX (default: the estimator's config)")
    parser.add_argument(
        "--operator",
        default=None,
        help="the operator id the estimates carry (default: the recording's participant, else p01)",
    )
    parser.add_argument(
        "--annotations", type=Path, default=None,
        help="an annotations.csv to score against (what `asa annotate --out DIR` writes), besides the "
        "recording's own self-annotations",
    )  # fmt: skip
    parser.add_argument("--tolerance-s", type=non_negative_seconds, default=3.0)
    parser.add_argument("--out", type=Path, default=None, help="write estimation.json here")


def run(args: argparse.Namespace) -> int:
    problem = recordings_problem(list(args.recording))
    if problem:
        print(f"asa eval: {problem}", file=sys.stderr)
        return 2
    rows = collect(r.message for r in read_recording(list(args.recording)))
    if args.annotations is not None:
        try:
            table, _ = load_table(args.annotations, Annotations)
        except (DatasetError, OSError) as exc:
            print(f"asa eval: {exc}", file=sys.stderr)
            return 2
        rows.annotations.extend(table.rows())
    if len(rows.dataset().annotations.t_s) == 0:  # said before the rerun, which takes a while
        where = "the recording" + (f" or {args.annotations}" if args.annotations is not None else "")
        print(f"asa eval: {where} has no self-annotations of a finished trial to score against "
              "(the participant's answers: --annotations DIR/annotations.csv)", file=sys.stderr)  # fmt: skip
        return 2
    operator = args.operator or read_metadata(args.recording[0]).get("asa.session", {}).get("participant") or "p01"
    try:
        estimates = rerun_estimates(list(args.recording), args.model, operator)
    except (FileNotFoundError, ValueError) as exc:
        print(f"asa eval: {exc}", file=sys.stderr)
        return 2
    for estimate in estimates:
        if estimate.available:
            rows.add_estimate(estimate, RERUN)
    ds = rows.dataset()
    doc = estimation_json(evaluate_methods(ds, tolerance_s=args.tolerance_s))
    for method, m in doc["methods"].items():
        scores = f"accuracy {m['accuracy']:.3f}, weighted F1 {m['weighted_f1']:.3f}, coverage {m['coverage']:.2f}"
        print(f"{method:>10}: {scores}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "estimation.json").write_text(json.dumps(doc, indent=2) + "\n")
    return 0
