"""Fusion training on synthetic windows: it learns, splits by participant, is deterministic, round-trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from sklearn.metrics import f1_score

from common.labels import AFFECT_STATES
from services.estimator.training.dataset import FusionDataset
from services.estimator.training.emowear import pretrain_physio_encoder
from services.estimator.training.metrics import classification_metrics
from services.estimator.training.synthetic import synthetic_dataset, synthetic_emowear
from services.estimator.training.train import TrainConfig, TrainedModel, predict, split_participants, train_fusion

CONFIG = TrainConfig(seed=3, epochs=6, val_fraction=0.3)


@pytest.fixture(scope="module")
def dataset() -> FusionDataset:
    return synthetic_dataset(10, np.random.default_rng(11))


@pytest.fixture(scope="module")
def trained(dataset: FusionDataset) -> TrainedModel:
    return train_fusion(dataset, CONFIG)


def test_model_beats_the_prior_baseline_in_weighted_f1_on_held_out_participants(
    dataset: FusionDataset, trained: TrainedModel
) -> None:
    held = dataset.of_participants(trained.split["held_out"])
    train = dataset.of_participants(trained.split["train"])
    predicted = predict(trained.net, held)[0].argmax(axis=1)
    prior = np.full(len(held), np.bincount(train.state, minlength=7).argmax())

    labels = list(range(len(AFFECT_STATES)))
    ours = classification_metrics(held.state, predicted, AFFECT_STATES)["weighted_f1"]
    baseline = classification_metrics(held.state, prior, AFFECT_STATES)["weighted_f1"]
    assert ours == pytest.approx(f1_score(held.state, predicted, labels=labels, average="weighted", zero_division=0))
    assert baseline == pytest.approx(f1_score(held.state, prior, labels=labels, average="weighted", zero_division=0))
    assert ours > baseline + 0.3
    assert trained.metrics["held_out"]["states"]["weighted_f1"] == pytest.approx(ours)
    assert trained.metrics["held_out"]["prior_baseline"]["states"]["weighted_f1"] == pytest.approx(baseline)


def test_held_out_participants_contribute_no_training_window(dataset: FusionDataset, trained: TrainedModel) -> None:
    train, held = trained.split["train"], trained.split["held_out"]
    assert held and not set(train) & set(held)
    assert sorted(train + held) == dataset.participants()
    assert split_participants(dataset.participants(), 0.3, CONFIG.seed) == (train, held)


def test_training_is_deterministic_for_a_seed(dataset: FusionDataset) -> None:
    small = dataset.of_participants(dataset.participants()[:4])
    config = TrainConfig(seed=5, epochs=1, val_fraction=0.25)
    a, b = train_fusion(small, config), train_fusion(small, config)
    for (name, x), (_, y) in zip(a.net.state_dict().items(), b.net.state_dict().items(), strict=True):
        assert torch.equal(x, y), name
    other = train_fusion(small, TrainConfig(seed=6, epochs=1, val_fraction=0.25))
    assert not torch.equal(a.net.W_p.weight, other.net.W_p.weight)


def test_checkpoint_round_trip_predicts_the_same(dataset: FusionDataset, trained: TrainedModel, tmp_path: Path) -> None:
    trained.save(tmp_path / "fusion.pt")
    loaded = TrainedModel.load(tmp_path / "fusion.pt")
    sample = dataset.subset(np.arange(50))
    np.testing.assert_array_equal(predict(loaded.net, sample)[0], predict(trained.net, sample)[0])
    assert loaded.split == trained.split and loaded.metrics == trained.metrics
    assert loaded.physio_names == trained.physio_names and loaded.config == trained.config


def test_physio_pretraining_learns_quadrants_and_a_frozen_encoder_stays_as_pretrained(dataset: FusionDataset) -> None:
    pretraining = pretrain_physio_encoder(synthetic_emowear(6, np.random.default_rng(2)), seed=0, epochs=6)
    assert pretraining.train_accuracy > 0.45  # four quadrants: chance is 0.25
    small = dataset.of_participants(dataset.participants()[:4])
    frozen = train_fusion(small, TrainConfig(epochs=1, val_fraction=0.25, physio_encoder="frozen"), pretraining)
    tuned = train_fusion(small, TrainConfig(epochs=1, val_fraction=0.25, physio_encoder="finetune"), pretraining)
    for name, value in pretraining.encoder_state.items():
        assert torch.equal(frozen.net.E_P.state_dict()[name], value)
    assert not torch.equal(tuned.net.E_P.state_dict()["net.0.weight"], pretraining.encoder_state["net.0.weight"])
    assert frozen.physio_pretraining == pretraining.description


def test_windows_without_any_token_are_left_out_of_training_and_counted(dataset: FusionDataset) -> None:
    rows = np.arange(len(dataset))
    blind = dataset.subset(rows)
    blind.face_available[::2] = False
    blind.physio_mask[::2] = False
    blind.motion_mask[::2] = False
    model = train_fusion(blind, TrainConfig(epochs=1, val_fraction=0.3))
    coverage = model.metrics["held_out"]["coverage"]
    assert coverage["with_any_token"] < coverage["windows"]
    assert model.metrics["held_out"]["states"]["n"] == coverage["with_any_token"]
