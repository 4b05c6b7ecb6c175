"""The session's adaptation step: the participant's windows and self-annotations of the tasks done so far
→ a fine-tuned fusion model, adopted only if it beats the base model on the held-back part
(services.estimator.training.adapt). With normalisation on, adaptation trains on what the model sees live:
the features normalised against the participant's baseline.
"""

from __future__ import annotations

import csv
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from services.estimator.baseline import FeatureNormalizer, NeutralReference, load_baseline
from services.estimator.training.dataset import FusionDataset

REPO_ROOT = Path(__file__).resolve().parents[2]
REFERENCE = REPO_ROOT / "models" / "estimator" / "neutral_reference.json"


def normalized(ds: FusionDataset, normalizer: FeatureNormalizer) -> FusionDataset:
    """The dataset's features as the estimator feeds them to the fusion after calibration."""
    return replace(
        ds,
        physio=normalizer.physio(ds.physio),
        motion=normalizer.motion(ds.motion),
        face=np.where(ds.face_available[:, None], normalizer.face(ds.face), ds.face).astype(np.float32),
    )


def session_dataset(session_dir: Path, tasks: list[int], annotations: list[dict]) -> FusionDataset:
    """The labelled windows of the given tasks (the training layout: annotations.csv + windows.npz)."""
    from services.estimator.training.study import ANNOTATION_COLUMNS, WINDOW_ARRAYS, load_study

    arrays = [dict(np.load(session_dir / f"task{t}" / "windows.npz")) for t in tasks]
    merged = {k: np.concatenate([a[k] for a in arrays]) for k in WINDOW_ARRAYS[:-3]}
    merged |= {k: arrays[0][k] for k in WINDOW_ARRAYS[-3:]}
    with tempfile.TemporaryDirectory() as tmp:
        np.savez(Path(tmp) / "windows.npz", **merged)
        with (Path(tmp) / "annotations.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(ANNOTATION_COLUMNS), extrasaction="ignore")
            writer.writeheader()
            writer.writerows(annotations)
        return load_study(Path(tmp))


def adapt_after(session_dir: Path, tasks: list[int], annotations: list[dict], base_model: Path,
                normalize: bool) -> dict:  # fmt: skip
    """Adapts the base model to this participant on `tasks`; returns the decision (and the model if adopted)."""
    from services.estimator.training.adapt import adapt_fusion, net_from_onnx, save_adaptation

    base_model = base_model if base_model.is_absolute() else REPO_ROOT / base_model
    ds = session_dataset(session_dir, tasks, annotations)
    baseline_path = session_dir / "baseline.json"
    if normalize and baseline_path.exists() and REFERENCE.exists():
        ds = normalized(ds, FeatureNormalizer(load_baseline(baseline_path), NeutralReference.load(REFERENCE)))
    participant = str(ds.participant[0])
    result = adapt_fusion(net_from_onnx(base_model), ds, participant)
    path = save_adaptation(result, base_model, ds, session_dir / "models")
    return result.record() | {"model": str(path) if path else None, "tasks": tasks}
