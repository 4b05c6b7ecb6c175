"""The fusion network in torch (training and export only; services run the ONNX export in ONNX Runtime).

Per window:
  e^P = E_P(x^P, m^P),  e^M_s = E_M(x^M_s, m^M_s) for s ∈ {L, R} (one E_M, shared weights)
  e^M = (a_L e^M_L + a_R e^M_R) / max(a_L + a_R, 1),  a_M = max(a_L, a_R)    mean over the available sides
  v_k = P_k e^k + b_k ∈ R^256, k ∈ {F, P, M}; e^F is the face token [ẽ^F ‖ c] from the frozen backbone
  ℓ_hk = q_hᵀ v_hk / √d_h + (0 if a_k else −1e9),  β_hk = softmax_k ℓ_hk,  z = G([Σ_k β_hk v_hk]_h)
  p̂ = softmax(W_p z + b_p),  r̂ = softmax(W_r z + b_r)
G = GELU(W_G o + b_G), one linear layer and a nonlinearity after the concatenated heads.
Raw features are standardised in the graph with training-set statistics (buffers), so callers pass raw values.
A masked feature enters as 0 with mask 0 and an absent token's v_k is 0 with β_k = 0 (exactly, in float32),
whatever values they carry. "Every token absent" is handled by the caller: the graph then returns finite
placeholders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES
from services.estimator.fusion.contract import MASK_BIAS

Tensor = torch.Tensor


@dataclass(frozen=True)
class FusionDims:
    """Token widths and network sizes (the paper: 256-d tokens, 256-unit encoder hidden layers, 4 heads)."""

    face: int
    physio: int
    motion: int
    d_model: int = 256
    hidden: int = 256
    heads: int = 4

    def __post_init__(self) -> None:
        if self.d_model % self.heads:
            raise ValueError(f"d_model {self.d_model} is not divisible by {self.heads} heads")

    @property
    def d_head(self) -> int:
        """d_h = d_model / H."""
        return self.d_model // self.heads


class Standardizer(nn.Module):
    """(x − μ) / σ with μ, σ fitted on the observed entries of the training set."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(n))
        self.register_buffer("std", torch.ones(n))

    @torch.no_grad()
    def fit(self, x: Tensor, observed: Tensor) -> None:
        """Per-feature mean and std over rows where `observed` (same shape as x, bool) holds."""
        w = observed.to(x.dtype)
        count = w.sum(0)
        mean = (x * w).sum(0) / count.clamp_min(1)
        var = (((x - mean) ** 2) * w).sum(0) / count.clamp_min(1)
        std = var.sqrt()
        self.mean.copy_(torch.where(count > 0, mean, 0.0))
        self.std.copy_(torch.where(std > 1e-6, std, 1.0))

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std


class MaskedMLPEncoder(nn.Module):
    """E(x, m) = ReLU(W_2 ReLU(W_1 [x ⊙ m ‖ m] + b_1) + b_2): n features and their mask (2n inputs) → embedding."""

    def __init__(self, n_features: int, hidden: int = 256, out: int = 256) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(2 * n_features, hidden), nn.ReLU(), nn.Linear(hidden, out), nn.ReLU())

    def forward(self, x: Tensor, m: Tensor) -> Tensor:
        x = torch.where(m > 0.5, x, 0.0)  # x ⊙ m, and a masked NaN or garbage value cannot leak through
        return self.net(torch.cat([x, m], dim=-1))


class FusionNet(nn.Module):
    """Encoders, projections P_k, masked multi-head token attention and the two heads.

    `forward` takes the contract's inputs in order (contract.INPUTS) and returns the logits of both heads and β.
    """

    def __init__(self, dims: FusionDims) -> None:
        super().__init__()
        self.dims = dims
        d = dims.d_model
        self.face_scale = Standardizer(dims.face)
        self.physio_scale = Standardizer(dims.physio)
        self.motion_scale = Standardizer(dims.motion)
        self.E_P = MaskedMLPEncoder(dims.physio, dims.hidden, d)
        self.E_M = MaskedMLPEncoder(dims.motion, dims.hidden, d)  # one encoder for both forearms
        self.P = nn.ModuleDict({"face": nn.Linear(dims.face, d), "physio": nn.Linear(d, d), "motion": nn.Linear(d, d)})
        self.q = nn.Parameter(torch.randn(dims.heads, dims.d_head) / math.sqrt(dims.d_head))
        self.G = nn.Sequential(nn.Linear(d, d), nn.GELU())
        self.W_p = nn.Linear(d, len(AFFECT_STATES))
        self.W_r = nn.Linear(d, len(AFFECT_CATEGORIES))

    def motion_embedding(self, x_l: Tensor, m_l: Tensor, x_r: Tensor, m_r: Tensor, a_l: Tensor, a_r: Tensor) -> Tensor:
        """e^M: the shared E_M on each side, averaged over the available sides."""
        e_l = self.E_M(self.motion_scale(x_l), m_l)
        e_r = self.E_M(self.motion_scale(x_r), m_r)
        a_l, a_r = a_l[:, None], a_r[:, None]
        return (a_l * e_l + a_r * e_r) / (a_l + a_r).clamp_min(1.0)

    def tokens(
        self,
        face: Tensor,
        physio: Tensor,
        physio_mask: Tensor,
        motion_left: Tensor,
        motion_left_mask: Tensor,
        motion_right: Tensor,
        motion_right_mask: Tensor,
        a_face: Tensor,
        a_physio: Tensor,
        a_motion_left: Tensor,
        a_motion_right: Tensor,
    ) -> tuple[Tensor, Tensor]:
        """v (B, 3, d) in TOKENS order, zero where absent, and a (B, 3)."""
        e_m = self.motion_embedding(
            motion_left, motion_left_mask, motion_right, motion_right_mask, a_motion_left, a_motion_right
        )
        v = torch.stack(
            [
                self.P["face"](self.face_scale(face)),
                self.P["physio"](self.E_P(self.physio_scale(physio), physio_mask)),
                self.P["motion"](e_m),
            ],
            dim=1,
        )
        a = torch.stack([a_face, a_physio, torch.maximum(a_motion_left, a_motion_right)], dim=1)
        return torch.where(a[..., None] > 0.5, v, 0.0), a

    def fuse(self, v: Tensor, a: Tensor) -> tuple[Tensor, Tensor]:
        """z and β (B, H, 3) from tokens v (B, 3, d) and availability a (B, 3).  # eq. masked-fusion"""
        v_h = v.unflatten(-1, (self.dims.heads, self.dims.d_head))  # (B, K, H, d_h)
        bias = torch.where(a > 0.5, 0.0, MASK_BIAS)[:, None, :]
        scores = torch.einsum("bkhd,hd->bhk", v_h, self.q) / math.sqrt(self.dims.d_head) + bias
        beta = torch.softmax(scores, dim=-1)
        heads = torch.einsum("bhk,bkhd->bhd", beta, v_h)
        return self.G(heads.flatten(1)), beta

    def forward(self, *inputs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(W_p z + b_p, W_r z + b_r, β): logits of both heads (softmax them for eq. causal-output) and β."""
        z, beta = self.fuse(*self.tokens(*inputs))
        return self.W_p(z), self.W_r(z), beta


class FusionProbabilities(nn.Module):
    """The exported graph: FusionNet with both softmax heads applied.  # eq. causal-output"""

    def __init__(self, net: FusionNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, *inputs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        logits_p, logits_r, beta = self.net(*inputs)
        return torch.softmax(logits_p, dim=-1), torch.softmax(logits_r, dim=-1), beta
