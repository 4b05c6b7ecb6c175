"""The face pooling and CORAL heads as a torch module, for training (DAiSEE) and export to `FaceHeadWeights`.

Runtime code never imports this (torch is a training extra); `FaceHeads` in heads.py is the inference path
and gives the same numbers. Thresholds are parametrised as b_0 − cumsum(softplus(gaps)), so they stay ordered
and the level probabilities stay non-negative (CORAL rank consistency) whatever the optimiser does.
"""

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from services.estimator.face.heads import LEVELS, STATES, FaceHeadWeights

MASK_BIAS = -1e9  # a finite "−∞": a fully padded row stays NaN-free (its token is masked downstream anyway)


def _inverse_softplus(x: torch.Tensor) -> torch.Tensor:
    x = x.clamp_min(1e-6)
    return x + torch.log(-torch.expm1(-x))


class FaceHeadsModule(nn.Module):
    """Batched heads: h (B, T, D), happiness (B, T), mask (B, T) bool → token (B, D+16), CORAL logits (B, 3, 3).

    Initialised from `FaceHeadWeights.untrained(D, A, seed)`, so an untrained module equals the default heads."""

    def __init__(self, embedding_dim: int, attention_dim: int = 64, seed: int = 0) -> None:
        super().__init__()
        self.attention = nn.Linear(embedding_dim, attention_dim)  # W_a, b_a
        self.alignment = nn.Linear(attention_dim, 1, bias=False)  # w_a
        self.score = nn.Linear(embedding_dim, len(STATES), bias=False)  # shared CORAL score per state
        self.threshold_first = nn.Parameter(torch.zeros(len(STATES), 1))
        self.threshold_gaps = nn.Parameter(torch.zeros(len(STATES), LEVELS - 2))
        self.load_weights(FaceHeadWeights.untrained(embedding_dim, attention_dim, seed))

    def thresholds(self) -> torch.Tensor:
        """b (3, K−1), non-increasing along each row."""
        steps = torch.cumsum(F.softplus(self.threshold_gaps), dim=1)
        return torch.cat([self.threshold_first, self.threshold_first - steps], dim=1)

    def forward(
        self, h: torch.Tensor, happiness: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Face tokens and CORAL logits z_k = w_sᵀ ẽ + b_{s,k} (train with `coral_loss`)."""
        e = self.alignment(torch.tanh(self.attention(h))).squeeze(-1)  # eq. face-pooling
        alpha = torch.softmax(e.masked_fill(~mask, MASK_BIAS), dim=1)
        pooled = torch.einsum("bt,btd->bd", alpha, h)
        logits = self.score(pooled)[:, :, None] + self.thresholds()
        exceed = torch.sigmoid(logits)
        ones = torch.ones_like(exceed[..., :1])
        levels = torch.cat([ones, exceed], dim=-1) - torch.cat([exceed, torch.zeros_like(ones)], dim=-1)
        happy = (alpha * happiness).sum(dim=1, keepdim=True)
        context = torch.cat([levels.flatten(1), exceed.sum(dim=-1), happy], dim=1)
        return torch.cat([pooled, context], dim=1), logits

    @torch.no_grad()
    def load_weights(self, w: FaceHeadWeights) -> None:
        """Copy numpy weights in (thresholds must be strictly decreasing to be represented exactly)."""
        self.attention.weight.copy_(torch.from_numpy(w.W_a))
        self.attention.bias.copy_(torch.from_numpy(w.b_a))
        self.alignment.weight.copy_(torch.from_numpy(w.w_a)[None])
        self.score.weight.copy_(torch.from_numpy(w.w_ord))
        b = torch.from_numpy(w.b_ord)
        self.threshold_first.copy_(b[:, :1])
        self.threshold_gaps.copy_(_inverse_softplus(b[:, :-1] - b[:, 1:]))

    @torch.no_grad()
    def to_weights(self) -> FaceHeadWeights:
        """The numpy weights for `FaceHeads` (save them with `.save(path)`)."""

        def arr(t: torch.Tensor) -> np.ndarray:
            return t.detach().cpu().numpy().astype(np.float32)

        return FaceHeadWeights(
            W_a=arr(self.attention.weight),
            b_a=arr(self.attention.bias),
            w_a=arr(self.alignment.weight[0]),
            w_ord=arr(self.score.weight),
            b_ord=arr(self.thresholds()),
        )


def coral_loss(logits: torch.Tensor, levels: torch.Tensor) -> torch.Tensor:
    """CORAL loss: mean binary cross-entropy of σ(z_k) against [y > k], for logits (B, 3, K−1), levels (B, 3)."""
    k = torch.arange(LEVELS - 1, device=logits.device)
    targets = (levels[..., None] > k).to(logits.dtype)
    return F.binary_cross_entropy_with_logits(logits, targets)
