"""The training objective (eq. pilot-loss): balancing weights ω_t, the two-head loss, and modality dropout.

ω_t balances the hierarchy participant → trial → episode → window: every participant carries the same total
weight, split equally over its trials, each trial's share split equally over its episodes, each episode's share
equally over its windows:
  ω_t = N / (P · T_p · E_{p,r} · N_{p,r,e})
(P participants, T_p trials of participant p, E_{p,r} episodes of its trial r, N_{p,r,e} windows of the episode),
scaled so that the weights average 1 over the N windows. A participant with 10× more windows (or more trials)
therefore weighs exactly as much as any other.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import torch
import torch.nn.functional as F

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES, CATEGORY_OF

# 7-state index → 3-category index, so L_r's target is the category of the state label
STATE_TO_CATEGORY = torch.tensor([AFFECT_CATEGORIES.index(CATEGORY_OF[s]) for s in AFFECT_STATES])


def balance_weights(participant: np.ndarray, trial: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """ω_t (float64, mean 1): equal weight per participant, per trial within it, per episode within that."""
    rows = list(zip(*(np.asarray(a).astype(str).tolist() for a in (participant, trial, episode)), strict=True))
    windows = Counter(rows)  # N_{p,r,e}
    episodes = Counter((p, r) for p, r, _ in windows)  # E_{p,r}: distinct episodes of each trial
    trials = Counter(p for p, _ in episodes)  # T_p: distinct trials of each participant
    n, n_participants = len(rows), len(trials)
    return np.array(
        [n / (n_participants * trials[p] * episodes[p, r] * windows[p, r, e]) for p, r, e in rows], dtype=np.float64
    )


def pilot_loss(
    logits_p: torch.Tensor, logits_r: torch.Tensor, state: torch.Tensor, weight: torch.Tensor, gamma: float
) -> torch.Tensor:
    """Σ_t ω_t (L_r + γ L_p) / Σ_t 1 over the batch (ω averages 1, so this estimates L / N).  # eq. pilot-loss"""
    loss_p = F.cross_entropy(logits_p, state, reduction="none")  # L_p = −Σ_c y^s_c log p̂_c
    loss_r = F.cross_entropy(logits_r, STATE_TO_CATEGORY.to(state.device)[state], reduction="none")  # L_r
    return (weight * (loss_r + gamma * loss_p)).mean()


def modality_dropout(available: torch.Tensor, p: float, generator: torch.Generator) -> torch.Tensor:
    """Availability (B, 3) bool with, per window and with probability p, one observed token masked out.

    A window with fewer than two observed tokens keeps them all: dropout never leaves a window with none."""
    n_observed = available.sum(dim=1)
    chosen = torch.rand(available.shape[0], generator=generator) < p
    eligible = chosen & (n_observed >= 2)
    score = torch.rand(available.shape, generator=generator).masked_fill(~available, -1.0)
    drop = F.one_hot(score.argmax(dim=1), available.shape[1]).bool() & eligible[:, None]
    return available & ~drop
