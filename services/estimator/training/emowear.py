"""Physiology encoder pretraining on EmoWear's four valence–arousal quadrants (cross-entropy), as the paper does.

EmoWear-format CSV (one row per physiology window; columns in any order, extra columns ignored):
  participant   participant id
  sequence      stimulus / sequence id within the participant (optional; balancing unit below participant)
  valence       SAM valence rating, 1–9
  arousal       SAM arousal rating, 1–9
  <16 features> one column per PHYSIO_FEATURE_NAMES entry, computed by the estimator's PhysioExtractor over the
                E4 BVP (and BioHarness respiration) of the window; an empty cell or NaN means "not available"
Quadrants threshold both ratings at 5 (high = rating > 5), ordered as QUADRANTS.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from services.estimator.fusion.model import MaskedMLPEncoder, Standardizer
from services.estimator.physio import PHYSIO_FEATURE_NAMES
from services.estimator.training.objective import balance_weights

QUADRANTS: tuple[str, ...] = ("LVLA", "LVHA", "HVLA", "HVHA")  # low/high valence × low/high arousal
SAM_MIDPOINT = 5.0


@dataclass(frozen=True)
class EmoWearWindows:
    """Physiology windows with SAM ratings; `physio`/`physio_mask` are (N, 16) in `physio_names` order."""

    physio: np.ndarray
    physio_mask: np.ndarray
    valence: np.ndarray
    arousal: np.ndarray
    participant: np.ndarray
    sequence: np.ndarray
    physio_names: tuple[str, ...]
    description: str

    def __post_init__(self) -> None:
        for name in ("valence", "arousal"):
            r = np.asarray(getattr(self, name), dtype=np.float64)
            if r.size and (np.isnan(r).any() or r.min() < 1 or r.max() > 9):
                raise ValueError(f"EmoWear {name} ratings must lie in 1–9 (SAM), got {np.nanmin(r)}–{np.nanmax(r)}")

    def __len__(self) -> int:
        return len(self.valence)

    @property
    def quadrant(self) -> np.ndarray:
        """Quadrant index into QUADRANTS: 2·[valence > 5] + [arousal > 5]."""
        return 2 * (np.asarray(self.valence) > SAM_MIDPOINT) + (np.asarray(self.arousal) > SAM_MIDPOINT)


def load_emowear_csv(path: Path, physio_names: tuple[str, ...] = PHYSIO_FEATURE_NAMES) -> EmoWearWindows:
    """Read an EmoWear-format feature CSV (module docstring)."""
    with Path(path).open(newline="") as f:
        reader = csv.DictReader(f)
        header = [h.strip() for h in reader.fieldnames or []]
        missing = [c for c in ("participant", "valence", "arousal", *physio_names) if c not in header]
        if missing:
            raise ValueError(f"{path}: EmoWear CSV lacks columns {missing}")
        rows = [{k.strip(): (v or "").strip() for k, v in row.items()} for row in reader]
    if not rows:
        raise ValueError(f"{path}: EmoWear CSV has no rows")
    values = np.array([[_number(r[c], math.nan) for c in physio_names] for r in rows], dtype=np.float32)
    mask = np.isfinite(values)
    return EmoWearWindows(
        physio=np.where(mask, values, 0.0).astype(np.float32),
        physio_mask=mask,
        valence=np.array([_number(r["valence"], math.nan) for r in rows]),
        arousal=np.array([_number(r["arousal"], math.nan) for r in rows]),
        participant=np.array([r["participant"] for r in rows]),
        sequence=np.array([r.get("sequence", "") for r in rows]),
        physio_names=tuple(physio_names),
        description=f"EmoWear CSV {Path(path).name}: {len(rows)} windows",
    )


def _number(text: str, default: float) -> float:
    try:
        return float(text) if text else default
    except ValueError:
        raise ValueError(f"EmoWear CSV: {text!r} is not a number") from None


class QuadrantClassifier(nn.Module):
    """E_P followed by a linear 4-way quadrant head (the head is discarded after pretraining)."""

    def __init__(self, n_features: int, hidden: int = 256, out: int = 256) -> None:
        super().__init__()
        self.scale = Standardizer(n_features)
        self.encoder = MaskedMLPEncoder(n_features, hidden, out)
        self.head = nn.Linear(out, len(QUADRANTS))

    def forward(self, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(self.scale(x), m))


@dataclass(frozen=True)
class PhysioPretraining:
    """The pretrained E_P weights, what they were trained on, and the quadrant accuracy on those windows."""

    encoder_state: dict[str, torch.Tensor]
    description: str
    train_accuracy: float


def pretrain_physio_encoder(
    data: EmoWearWindows, seed: int = 0, epochs: int = 20, hidden: int = 256, out: int = 256, lr: float = 1e-3
) -> PhysioPretraining:
    """Train E_P on the quadrants with participant/sequence-balanced cross-entropy; deterministic for a seed."""
    x = torch.from_numpy(np.asarray(data.physio, np.float32))
    m = torch.from_numpy(np.asarray(data.physio_mask, np.float32))
    y = torch.from_numpy(data.quadrant.astype(np.int64))
    w = torch.from_numpy(balance_weights(data.participant, data.sequence, np.zeros(len(data))).astype(np.float32))
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        model = QuadrantClassifier(x.shape[1], hidden, out)
    model.scale.fit(x, m > 0.5)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for rows in torch.randperm(len(y), generator=gen).split(64):
            loss = (w[rows] * nn.functional.cross_entropy(model(x[rows], m[rows]), y[rows], reduction="none")).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        accuracy = float((model(x, m).argmax(1) == y).float().mean())
    state = {k: v.detach().clone() for k, v in model.encoder.state_dict().items()}
    return PhysioPretraining(state, data.description, accuracy)
