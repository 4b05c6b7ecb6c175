"""`asa baselines --data STUDY_DIR`: the paper's comparison table on held-out participants — the fusion model
against a face-only baseline (the backbone's emotion read as states), a physiology-only model (the same network
and training with only the physiology token), and the prior (the training set's state distribution). Every
method is scored by the same code (`services.estimator.training.metrics.classification_metrics`) on the same
held-out windows, each labelled with its matched self-annotation.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from common.labels import AFFECT_STATES
from services.estimator.training.dataset import FusionDataset

HAPPY = AFFECT_STATES.index("happy")
NEUTRAL = AFFECT_STATES.index("neutral")


def face_only(ds: FusionDataset) -> np.ndarray:
    """The backbone's pooled happiness (the face token's last context entry) as happy vs neutral; windows with
    no face say neutral. A zero-shot reading of facial expression, like the paper's HSEmotion baseline."""
    happiness = np.where(ds.face_available, ds.face[:, -1], 0.0)
    return np.where(happiness > 0.5, HAPPY, NEUTRAL)


def prior(train_states: np.ndarray, n: int) -> np.ndarray:
    return np.full(n, int(np.bincount(train_states, minlength=len(AFFECT_STATES)).argmax()))


def physio_only(ds: FusionDataset) -> FusionDataset:
    """The windows with the face and motion tokens marked absent: only physiology reaches the fusion."""
    return replace(ds, face_available=np.zeros_like(ds.face_available), motion_mask=np.zeros_like(ds.motion_mask))


def compare(ds: FusionDataset, seed: int = 1, epochs: int = 25) -> dict:
    """Trains fusion and physiology-only on the training participants; scores every method on the held-out ones."""
    from services.estimator.training.metrics import classification_metrics
    from services.estimator.training.train import TrainConfig, predict, split_participants, train_fusion

    train_ids, held_ids = split_participants(ds.participants(), 0.2, seed)
    held = ds.of_participants(held_ids)
    held = held.subset(held.availability.any(axis=1))
    train_states = ds.of_participants(train_ids).state
    cfg = TrainConfig(seed=seed, epochs=epochs)
    fusion = train_fusion(ds, cfg)
    physio = train_fusion(physio_only(ds), cfg)
    physio_held = physio_only(held)
    usable = physio_held.physio_mask.any(axis=1)
    predictions = {
        "fusion": predict(fusion.net, held)[0].argmax(1),
        "physio_only": np.where(usable, predict(physio.net, physio_held)[0].argmax(1), NEUTRAL),
        "face_only": face_only(held),
        "prior": prior(train_states, len(held)),
    }
    methods = {m: classification_metrics(held.state, y, AFFECT_STATES) for m, y in predictions.items()}
    return {"held_out": held_ids, "windows": len(held), "methods": methods}


def format_table(result: dict) -> str:
    lines = ["| Method | Accuracy | Weighted-F1 | Macro-F1 |", "|---|---|---|---|"]
    for m, r in result["methods"].items():
        lines.append(f"| {m} | {r['accuracy']:.3f} | {r['weighted_f1']:.3f} | {r['macro_f1']:.3f} |")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, required=True, help="a study directory (annotations.csv, windows.npz)")
    parser.add_argument("--out", type=Path, default=None, help="write baselines.json and baselines.md here")
    parser.add_argument("--seed", type=int, default=1, help="the participant split and training seed")
    parser.add_argument("--epochs", type=int, default=25)


def run(args: argparse.Namespace) -> int:
    from services.estimator.training.study import load_study

    try:
        study = load_study(args.data)
    except (ValueError, OSError) as exc:
        print(f"asa baselines: {exc}", file=sys.stderr)
        return 2
    result = compare(study, args.seed, args.epochs)
    table = format_table(result)
    print(f"held-out participants {result['held_out']}, {result['windows']} windows\n{table}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "baselines.json").write_text(json.dumps(result, indent=2, default=float) + "\n")
        (args.out / "baselines.md").write_text(table + "\n")
    return 0
