"""Argument parsers and runners for `asa train`, `asa export` and `asa train-face-heads`.

Each pair only parses arguments and calls library code. `TRAIN`, `EXPORT` and `FACE_HEADS` bundle them as
objects with `add_arguments` and `run`, the shape `services.cli.Command` targets expect
("services.estimator.training.cli:TRAIN").
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from services.estimator.training.emowear import PhysioPretraining, load_emowear_csv, pretrain_physio_encoder
from services.estimator.training.export import export_onnx
from services.estimator.training.face_heads import (
    face_heads_accuracy,
    load_daisee_labels,
    load_face_clips,
    train_face_heads,
)
from services.estimator.training.study import load_study
from services.estimator.training.synthetic import synthetic_dataset, synthetic_emowear
from services.estimator.training.train import TrainConfig, TrainedModel, train_fusion

DEFAULT_OUT = Path("models/estimator")
SIM_PARTICIPANTS = 30  # the paper's study size


@dataclass(frozen=True)
class Subcommand:
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    parser.add_argument("--data", required=True, help="'sim' (synthetic windows) or a STUDY_DIR (see training.study)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--epochs", type=int, default=d.epochs)
    parser.add_argument("--participants", type=int, default=SIM_PARTICIPANTS, help="synthetic participants (sim)")
    parser.add_argument("--val-fraction", type=float, default=d.val_fraction, help="participants held out")
    parser.add_argument(
        "--emowear",
        default=None,
        help="pretrain E_P on EmoWear quadrants: an EmoWear-format CSV, 'sim' or 'none' (default: sim for --data sim)",
    )
    parser.add_argument("--physio-encoder", choices=("finetune", "frozen"), default=d.physio_encoder)


def _pretraining(args: argparse.Namespace) -> PhysioPretraining | None:
    source = args.emowear or ("sim" if args.data == "sim" else "none")
    if source == "none":
        return None
    rng = np.random.default_rng(args.seed + 1)
    data = synthetic_emowear(12, rng) if source == "sim" else load_emowear_csv(Path(source))
    return pretrain_physio_encoder(data, seed=args.seed)


def run_train(args: argparse.Namespace) -> int:
    """Train, save OUT/fusion.pt and export OUT/fusion.onnx with its manifest OUT/fusion.json."""
    try:
        config = TrainConfig(
            seed=args.seed, epochs=args.epochs, val_fraction=args.val_fraction, physio_encoder=args.physio_encoder
        )
        if args.data == "sim":
            dataset = synthetic_dataset(args.participants, np.random.default_rng(args.seed))
        else:
            dataset = load_study(Path(args.data))
        model = train_fusion(dataset, config, _pretraining(args))
        args.out.mkdir(parents=True, exist_ok=True)
        model.save(args.out / "fusion.pt")
        manifest = export_onnx(model, args.out / "fusion.onnx")
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"asa train: {exc}", file=sys.stderr)
        return 2
    print(f"{dataset.description}; model {manifest['model_id']} → {args.out / 'fusion.onnx'}")
    held = model.metrics.get("held_out")
    if held:
        f1, prior = held["states"]["weighted_f1"], held["prior_baseline"]["states"]["weighted_f1"]
        print(
            f"held-out participants {model.split['held_out']}: 7-state weighted F1 {f1:.3f} (prior {prior:.3f}), "
            f"accuracy {held['states']['accuracy']:.3f}, 3-category weighted F1 {held['categories']['weighted_f1']:.3f}"
        )
    return 0


def add_export_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoint", type=Path, help="a fusion.pt written by `asa train`")
    parser.add_argument("--out", type=Path, required=True, help="FILE.onnx (the manifest goes beside it as FILE.json)")


def run_export(args: argparse.Namespace) -> int:
    """Export a checkpoint to ONNX with its manifest."""
    try:
        manifest = export_onnx(TrainedModel.load(args.checkpoint), args.out)
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"asa export: {exc}", file=sys.stderr)
        return 2
    print(
        f"{manifest['model_id']} → {args.out} ({manifest['exporter']} exporter, opset {manifest['opset']}, "
        f"ONNX vs torch max |Δ| {manifest['parity_max_abs']:.2g})"
    )
    return 0


def add_face_heads_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("labels", type=Path, help="DAiSEE label CSV (e.g. TrainLabels.csv)")
    parser.add_argument("--embeddings", type=Path, required=True, help="folder of <ClipID>.npz frame embeddings")
    parser.add_argument("--out", type=Path, required=True, help="face heads weights FILE.npz")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--epochs", type=int, default=30)


def run_face_heads(args: argparse.Namespace) -> int:
    """Train the face pooling and CORAL heads and save their weights for `FaceHeadWeights.load`."""
    try:
        clips, absent = load_face_clips(load_daisee_labels(args.labels), args.embeddings)
        weights = train_face_heads(clips, seed=args.seed, epochs=args.epochs)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        weights.save(args.out)
    except (OSError, ValueError) as exc:
        print(f"asa train-face-heads: {exc}", file=sys.stderr)
        return 2
    summary = {"clips": len(clips), "labelled_without_embeddings": len(absent)}
    print(json.dumps(summary | {"train_accuracy": face_heads_accuracy(weights, clips), "out": str(args.out)}))
    return 0


TRAIN = Subcommand(add_train_arguments, run_train)
EXPORT = Subcommand(add_export_arguments, run_export)
FACE_HEADS = Subcommand(add_face_heads_arguments, run_face_heads)
