"""Training the face pooling and CORAL heads (engagement, frustration, confusion) on DAiSEE-format labels.

Labels: DAiSEE's TrainLabels.csv / ValidationLabels.csv / TestLabels.csv: `ClipID,Boredom,Engagement,Confusion,
Frustration` with padded header names (stripped here), ClipID with its `.avi` suffix (dropped here), levels 0–3.
DAiSEE's own splits are already disjoint in users; keep them.
Embeddings: one `<ClipID>.npz` per clip (ClipID without `.avi`) holding `embedding` (T, D) float32, the frozen
backbone's per-frame embeddings of the clip's face crops (FaceEncoder.observe on sampled frames), and
`happiness` (T,) float32, the backbone's P(happy) per frame. The heads trained here are
`face.heads_torch.FaceHeadsModule`; the result is the `FaceHeadWeights` the runtime `FaceHeads` loads.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from services.estimator.face.heads import LEVELS, STATES, FaceHeads, FaceHeadWeights
from services.estimator.face.heads_torch import FaceHeadsModule, coral_loss

DAISEE_STATES: tuple[str, ...] = ("boredom", "engagement", "confusion", "frustration")


@dataclass(frozen=True)
class FaceClip:
    """One clip's frame embeddings (T, D), per-frame P(happy) (T,), and its levels in heads STATES order."""

    clip_id: str
    embedding: np.ndarray
    happiness: np.ndarray
    levels: np.ndarray


def load_daisee_labels(path: Path) -> dict[str, np.ndarray]:
    """ClipID (no `.avi`) → levels (3,) int64 in heads STATES order (engagement, frustration, confusion)."""
    with Path(path).open(newline="") as f:
        reader = csv.reader(f)
        header = [h.strip().lower() for h in next(reader, [])]
        missing = [c for c in ("clipid", *DAISEE_STATES) if c not in header]
        if missing:
            raise ValueError(f"{path}: DAiSEE label CSV lacks columns {missing} (header {header})")
        col = {name: header.index(name) for name in ("clipid", *STATES)}
        labels: dict[str, np.ndarray] = {}
        for line, row in enumerate(reader, start=2):
            if not any(cell.strip() for cell in row):
                continue
            clip = row[col["clipid"]].strip().removesuffix(".avi")
            try:
                levels = np.array([int(row[col[s]]) for s in STATES], np.int64)
            except (ValueError, IndexError):
                raise ValueError(f"{path}:{line}: levels must be integers 0–{LEVELS - 1}, got {row}") from None
            if levels.min() < 0 or levels.max() >= LEVELS:
                raise ValueError(f"{path}:{line}: levels must lie in 0–{LEVELS - 1}, got {levels.tolist()}")
            labels[clip] = levels
    return labels


def load_face_clips(labels: dict[str, np.ndarray], embeddings_dir: Path) -> tuple[list[FaceClip], list[str]]:
    """The clips whose `<ClipID>.npz` exists in `embeddings_dir`, and the ids of labelled clips without one."""
    clips, absent = [], []
    for clip_id, levels in sorted(labels.items()):
        path = Path(embeddings_dir) / f"{clip_id}.npz"
        if not path.is_file():
            absent.append(clip_id)
            continue
        with np.load(path, allow_pickle=False) as npz:
            h, happy = np.asarray(npz["embedding"], np.float32), np.asarray(npz["happiness"], np.float32)
        if h.ndim != 2 or h.shape[0] == 0 or happy.shape != (h.shape[0],):
            raise ValueError(f"{path}: need embedding (T≥1, D) and happiness (T,), got {h.shape} and {happy.shape}")
        clips.append(FaceClip(clip_id, h, happy, levels))
    return clips, absent


def _batch(clips: list[FaceClip]) -> tuple[torch.Tensor, ...]:
    """Clips padded to the longest: h (B, T, D), happiness (B, T), mask (B, T), levels (B, 3)."""
    n, t_max, d = len(clips), max(len(c.embedding) for c in clips), clips[0].embedding.shape[1]
    h, happy, mask = np.zeros((n, t_max, d), np.float32), np.zeros((n, t_max), np.float32), np.zeros((n, t_max), bool)
    for i, c in enumerate(clips):
        t = len(c.embedding)
        h[i, :t], happy[i, :t], mask[i, :t] = c.embedding, c.happiness, True
    levels = np.stack([c.levels for c in clips])
    return torch.from_numpy(h), torch.from_numpy(happy), torch.from_numpy(mask), torch.from_numpy(levels)


def train_face_heads(
    clips: list[FaceClip], seed: int = 0, epochs: int = 30, batch_size: int = 32, lr: float = 3e-3
) -> FaceHeadWeights:
    """Fit pooling and CORAL heads to the clips' levels (CORAL loss); deterministic for a seed."""
    if not clips:
        raise ValueError("face heads: no clips to train on")
    dim = clips[0].embedding.shape[1]
    if any(c.embedding.shape[1] != dim for c in clips):
        raise ValueError(f"face heads: clips disagree on the embedding width (first is {dim})")
    module = FaceHeadsModule(dim, seed=seed)
    opt = torch.optim.Adam(module.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for rows in torch.randperm(len(clips), generator=gen).split(batch_size):
            h, happy, mask, levels = _batch([clips[i] for i in rows.tolist()])
            _, logits = module(h, happy, mask)
            loss = coral_loss(logits, levels)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return module.to_weights()


def face_heads_accuracy(weights: FaceHeadWeights, clips: list[FaceClip]) -> dict[str, float]:
    """Per-state accuracy of the most probable level, through the runtime `FaceHeads` (numpy)."""
    heads = FaceHeads(weights)
    hits = np.zeros(len(STATES))
    for c in clips:
        _, context = heads.token(c.embedding, c.happiness)
        predicted = context[: len(STATES) * LEVELS].reshape(len(STATES), LEVELS).argmax(axis=1)
        hits += predicted == c.levels
    return {s: float(v / len(clips)) for s, v in zip(STATES, hits, strict=True)}


def synthetic_face_clips(n: int, embedding_dim: int, rng: np.random.Generator, frames: int = 8) -> list[FaceClip]:
    """Clips whose frame embeddings move along one fixed direction per state with the state's level."""
    directions = np.random.default_rng(7).standard_normal((len(STATES), embedding_dim))
    clips = []
    for i in range(n):
        levels = rng.integers(0, LEVELS, len(STATES))
        t = int(rng.integers(2, frames + 1))
        h = (levels - 1.5) @ directions + 0.5 * rng.standard_normal((t, embedding_dim))
        clips.append(FaceClip(f"clip{i:04d}", h.astype(np.float32), rng.random(t).astype(np.float32), levels))
    return clips
