"""Attention pooling (eq. face-pooling), CORAL heads, and numpy ↔ torch agreement."""

from pathlib import Path

import numpy as np
import pytest
import torch

from services.estimator.face.heads import (
    CONTEXT_DIM,
    FaceHeads,
    FaceHeadWeights,
    attention_pool,
    coral_exceedance,
    coral_levels,
    face_context,
)
from services.estimator.face.heads_torch import FaceHeadsModule, coral_loss


def _weights(d: int = 2, a: int = 1, **override: np.ndarray) -> FaceHeadWeights:
    base = {
        "W_a": np.eye(a, d),
        "b_a": np.zeros(a),
        "w_a": np.ones(a),
        "w_ord": np.zeros((3, d)),
        "b_ord": np.zeros((3, 3)),
    }
    return FaceHeadWeights(**(base | override))


def test_attention_pool_matches_hand_computed_values() -> None:
    # W_a = [1, 0], w_a = 1: e_j = tanh(h_j0) → e = [0, 0.5]
    h = np.array([[0.0, 1.0], [np.arctanh(0.5), 3.0]], np.float32)
    pooled, alpha = attention_pool(h, _weights())
    a1 = np.exp(0.5) / (1 + np.exp(0.5))
    np.testing.assert_allclose(alpha, [1 - a1, a1], rtol=1e-6)
    np.testing.assert_allclose(pooled, [a1 * np.arctanh(0.5), (1 - a1) * 1.0 + a1 * 3.0], rtol=1e-6)


def test_equal_scores_pool_to_the_mean() -> None:
    h = np.array([[1.0, 2.0], [1.0, 4.0], [1.0, 6.0]], np.float32)
    pooled, alpha = attention_pool(h, _weights())
    np.testing.assert_allclose(alpha, [1 / 3] * 3, rtol=1e-6)
    np.testing.assert_allclose(pooled, [1.0, 4.0], rtol=1e-6)


def test_coral_levels_from_exceedance_probabilities() -> None:
    levels = coral_levels(np.array([[0.9, 0.5, 0.2]]))
    np.testing.assert_allclose(levels, [[0.1, 0.4, 0.3, 0.2]], atol=1e-12)
    np.testing.assert_allclose(levels.sum(axis=-1), 1.0)


def test_coral_exceedance_is_sigmoid_of_shared_score_plus_thresholds() -> None:
    w = _weights(w_ord=np.array([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0]]), b_ord=np.tile([1.0, 0.0, -1.0], (3, 1)))
    exceed = coral_exceedance(np.array([0.5, -0.25], np.float32), w)
    scores = np.array([0.5, -0.5, 0.0])
    expected = 1 / (1 + np.exp(-(scores[:, None] + np.array([1.0, 0.0, -1.0]))))
    np.testing.assert_allclose(exceed, expected, rtol=1e-6)


def test_context_layout_is_levels_then_intensities_then_happiness() -> None:
    # zero scores: P(y>k) = σ(b_k) = [σ(1), 0.5, σ(−1)] for every state
    w = _weights(b_ord=np.tile([1.0, 0.0, -1.0], (3, 1)))
    c = face_context(np.zeros(2, np.float32), 0.7, w)
    s1 = 1 / (1 + np.exp(-1.0))
    levels = [1 - s1, s1 - 0.5, 0.5 - (1 - s1), 1 - s1]
    assert c.shape == (CONTEXT_DIM,) == (16,)
    np.testing.assert_allclose(c[:12], np.tile(levels, 3), rtol=1e-6)
    np.testing.assert_allclose(c[12:15], [s1 + 0.5 + (1 - s1)] * 3, rtol=1e-6)  # E[y] = Σ P(y>k) = 1.5
    assert c[15] == pytest.approx(0.7)


def test_token_is_pooled_embedding_then_context_with_attention_pooled_happiness() -> None:
    heads = FaceHeads(FaceHeadWeights.untrained(128, seed=3))
    h = np.random.default_rng(0).normal(size=(10, 128)).astype(np.float32)
    happy = np.linspace(0, 1, 10, dtype=np.float32)
    token, context = heads.token(h, happy)
    pooled, alpha = attention_pool(h, heads.weights)
    assert token.shape == (128 + 16,) and heads.token_dim == 144
    np.testing.assert_allclose(token[:128], pooled, rtol=1e-6)
    np.testing.assert_array_equal(token[128:], context)
    assert context[15] == pytest.approx(float(alpha @ happy), rel=1e-6)


def test_numpy_and_torch_heads_agree_including_padded_batches() -> None:
    rng = np.random.default_rng(5)
    module = FaceHeadsModule(128, attention_dim=32, seed=9).eval()
    heads = FaceHeads(module.to_weights())
    lengths = (7, 3)
    h = rng.normal(size=(2, 7, 128)).astype(np.float32)
    happy = rng.uniform(size=(2, 7)).astype(np.float32)
    mask = np.array([[t < n for t in range(7)] for n in lengths])
    with torch.no_grad():
        tokens, _ = module(torch.from_numpy(h), torch.from_numpy(happy), torch.from_numpy(mask))
    for b, n in enumerate(lengths):
        expected, _ = heads.token(h[b, :n], happy[b, :n])
        np.testing.assert_allclose(tokens[b].numpy(), expected, atol=1e-5)


def test_untrained_module_equals_the_default_numpy_heads() -> None:
    reference = FaceHeadWeights.untrained(64, attention_dim=16, seed=2)
    exported = FaceHeadsModule(64, attention_dim=16, seed=2).to_weights()
    for name in ("W_a", "b_a", "w_a", "w_ord", "b_ord"):
        np.testing.assert_allclose(getattr(exported, name), getattr(reference, name), atol=1e-6)


def test_untrained_weights_are_deterministic_per_seed() -> None:
    a, b, c = (FaceHeadWeights.untrained(32, seed=s) for s in (1, 1, 2))
    np.testing.assert_array_equal(a.W_a, b.W_a)
    assert not np.array_equal(a.W_a, c.W_a)


def test_trained_weights_round_trip_through_npz(tmp_path: Path) -> None:
    module = FaceHeadsModule(16, attention_dim=8, seed=4)
    with torch.no_grad():
        module.threshold_gaps.add_(0.3)  # as training would move them
    path = tmp_path / "face_heads.npz"
    module.to_weights().save(path)
    loaded = FaceHeadWeights.load(path, embedding_dim=16)
    h = np.random.default_rng(1).normal(size=(4, 16)).astype(np.float32)
    np.testing.assert_array_equal(
        FaceHeads(loaded).token(h, np.zeros(4))[0], FaceHeads(module.to_weights()).token(h, np.zeros(4))[0]
    )


def test_loading_heads_for_another_backbone_width_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "heads.npz"
    FaceHeadWeights.untrained(1280).save(path)
    with pytest.raises(ValueError, match="1280-d embeddings, the backbone 128-d"):
        FaceHeadWeights.load(path, embedding_dim=128)


def test_increasing_coral_thresholds_are_refused() -> None:
    with pytest.raises(ValueError, match="must not increase"):
        _weights(b_ord=np.tile([0.0, 1.0, -1.0], (3, 1)))


def test_coral_loss_prefers_logits_that_match_the_level() -> None:
    levels = torch.tensor([[2, 0, 3]])
    right = torch.tensor([[[5.0, 5.0, -5.0], [-5.0, -5.0, -5.0], [5.0, 5.0, 5.0]]])
    assert coral_loss(right, levels) < 0.01 < coral_loss(-right, levels)
