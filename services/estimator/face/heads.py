"""Attention pooling over the causal window and CORAL ordinal heads: the numpy inference path.

Per window of frame embeddings h_j (T×D) and the backbone's P(happy) per frame:
  e_j = w_aᵀ tanh(W_a h_j + b_a),  α = softmax(e),  ẽ = Σ α_j h_j                       (eq. face-pooling)
  per state s ∈ (engagement, frustration, confusion): z_k = w_sᵀ ẽ + b_{s,k}, P(y>k) = σ(z_k), k = 0..2 (CORAL)
  c = [P(y=0..3) for each state (12), E[y] = Σ_k P(y>k) for each state (3), Σ α_j P_j(happy) (1)]   (16-d)
  face token = [ẽ ‖ c]

Weights file (`FaceHeadWeights.save` / `.load`, NumPy .npz, float32 unless noted):
  W_a (A, D), b_a (A,), w_a (A,)   attention;  w_ord (3, D) shared CORAL score per state, rows in STATES order;
  b_ord (3, 3) CORAL thresholds per state, non-increasing along each row;  format_version () int = 1;
  states (3,) str = STATES.  `heads_torch.FaceHeadsModule.to_weights()` produces exactly this.
"""

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

STATES = ("engagement", "frustration", "confusion")
LEVELS = 4
CONTEXT_DIM = len(STATES) * LEVELS + len(STATES) + 1
FORMAT_VERSION = 1


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))  # overflow-free σ


@dataclass(frozen=True)
class FaceHeadWeights:
    """Pooling and ordinal-head weights for a D-dimensional backbone embedding (see module doc for shapes)."""

    W_a: np.ndarray
    b_a: np.ndarray
    w_a: np.ndarray
    w_ord: np.ndarray
    b_ord: np.ndarray

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, np.ascontiguousarray(getattr(self, f.name), dtype=np.float32))
        a, d = self.W_a.shape
        expected = {"b_a": (a,), "w_a": (a,), "w_ord": (len(STATES), d), "b_ord": (len(STATES), LEVELS - 1)}
        for name, shape in expected.items():
            actual = getattr(self, name).shape
            if actual != shape:
                raise ValueError(f"face heads: {name} has shape {actual}, expected {shape} (A={a}, D={d})")
        for state, row in zip(STATES, self.b_ord, strict=True):
            if np.any(np.diff(row) > 0):
                raise ValueError(f"face heads: CORAL thresholds for {state!r} must not increase, got {row.tolist()}")

    @property
    def embedding_dim(self) -> int:
        """D, the backbone embedding width these heads take."""
        return self.W_a.shape[1]

    @classmethod
    def untrained(cls, embedding_dim: int, attention_dim: int = 64, seed: int = 0) -> "FaceHeadWeights":
        """Deterministic random weights from `seed`, for running the pipeline before heads are trained."""
        rng = np.random.default_rng(seed)
        return cls(
            W_a=rng.normal(0.0, embedding_dim**-0.5, (attention_dim, embedding_dim)),
            b_a=np.zeros(attention_dim),
            w_a=rng.normal(0.0, attention_dim**-0.5, attention_dim),
            w_ord=rng.normal(0.0, embedding_dim**-0.5, (len(STATES), embedding_dim)),
            b_ord=np.tile(np.array([1.0, 0.0, -1.0]), (len(STATES), 1)),
        )

    def save(self, path: Path) -> None:
        """Write the .npz described in the module docstring."""
        arrays = {f.name: getattr(self, f.name) for f in fields(self)}
        np.savez(path, format_version=np.int64(FORMAT_VERSION), states=np.array(STATES), **arrays)

    @classmethod
    def load(cls, path: Path, embedding_dim: int | None = None) -> "FaceHeadWeights":
        """Read trained weights; refuses a file for another backbone width or another state order."""
        with np.load(path, allow_pickle=False) as npz:
            version = int(npz["format_version"]) if "format_version" in npz else None
            if version != FORMAT_VERSION:
                raise ValueError(f"{path}: face heads format_version {version}, this code reads {FORMAT_VERSION}")
            if tuple(npz["states"].tolist()) != STATES:
                raise ValueError(f"{path}: states {npz['states'].tolist()} differ from {list(STATES)}")
            missing = [f.name for f in fields(cls) if f.name not in npz]
            if missing:
                raise ValueError(f"{path}: missing arrays {missing}")
            weights = cls(**{f.name: npz[f.name] for f in fields(cls)})
        if embedding_dim is not None and weights.embedding_dim != embedding_dim:
            raise ValueError(f"{path}: heads take {weights.embedding_dim}-d embeddings, the backbone {embedding_dim}-d")
        return weights


def attention_pool(h: np.ndarray, w: FaceHeadWeights) -> tuple[np.ndarray, np.ndarray]:
    """(ẽ, α) for a window h of shape (T, D), T ≥ 1.  # eq. face-pooling"""
    e = np.tanh(h @ w.W_a.T + w.b_a) @ w.w_a
    alpha = np.exp(e - e.max())
    alpha /= alpha.sum()
    return alpha @ h, alpha


def coral_exceedance(pooled: np.ndarray, w: FaceHeadWeights) -> np.ndarray:
    """P(y > k) per state, shape (3, K−1): σ(shared score + threshold k)."""
    score = w.w_ord @ pooled
    return _sigmoid(score[:, None] + w.b_ord)


def coral_levels(exceed: np.ndarray) -> np.ndarray:
    """Class probabilities (…, K) from P(y > k) (…, K−1): P(0)=1−P(y>0), P(k)=P(y>k−1)−P(y>k), P(K−1)=P(y>K−2)."""
    ones = np.ones((*exceed.shape[:-1], 1), exceed.dtype)
    zeros = np.zeros_like(ones)
    upper = np.concatenate([ones, exceed], axis=-1)
    lower = np.concatenate([exceed, zeros], axis=-1)
    return upper - lower


def face_context(pooled: np.ndarray, happiness: float, w: FaceHeadWeights) -> np.ndarray:
    """The 16-d context: 3×4 level distributions, 3 expected intensities E[y] = Σ P(y>k), pooled P(happy)."""
    exceed = coral_exceedance(pooled, w)
    return np.concatenate([coral_levels(exceed).ravel(), exceed.sum(axis=1), [happiness]]).astype(np.float32)


class FaceHeads:
    """Window of embeddings → face token [ẽ ‖ c] (D + 16)."""

    def __init__(self, weights: FaceHeadWeights) -> None:
        self.weights = weights

    @property
    def token_dim(self) -> int:
        """D + 16."""
        return self.weights.embedding_dim + CONTEXT_DIM

    def token(self, h: np.ndarray, happiness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(token, context) for embeddings h (T, D) and per-frame P(happy) (T,); P(happy) is pooled with α."""
        h = np.asarray(h, np.float32)
        if h.ndim != 2 or h.shape[0] == 0 or h.shape[1] != self.weights.embedding_dim:
            raise ValueError(f"face window must be (T≥1, {self.weights.embedding_dim}), got {h.shape}")
        pooled, alpha = attention_pool(h, self.weights)
        context = face_context(pooled, float(alpha @ np.asarray(happiness, np.float32)), self.weights)
        return np.concatenate([pooled, context]).astype(np.float32), context
