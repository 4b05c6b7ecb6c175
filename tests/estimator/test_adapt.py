"""Per-operator adaptation: heads fine-tuned on the participant's own labels, adopted only when the held-back
part improves, the base model never replaced silently."""

import json
from dataclasses import replace

import numpy as np
import pytest

from services.estimator.training.adapt import (
    AdaptConfig,
    adapt_fusion,
    net_from_onnx,
    save_adaptation,
    time_split,
    weighted_f1,
)
from services.estimator.training.export import export_onnx, parity_error
from services.estimator.training.synthetic import synthetic_dataset
from services.estimator.training.train import TrainConfig, train_fusion

SMALL = TrainConfig(seed=0, epochs=6, d_model=32, hidden=32, heads=2, val_fraction=0.0)
# "smiles while confused": this participant's states show the way other states show in everybody else
SWAP = np.array([0, 4, 5, 3, 1, 2, 6])


@pytest.fixture(scope="module")
def population():
    ds = synthetic_dataset(14, np.random.default_rng(3))
    base = train_fusion(ds.of_participants([f"S{i:02d}" for i in range(6)]), SMALL)
    # one participant with a whole session's worth of annotated moments (synthetic ones have a handful)
    own = ds.of_participants([f"S{i:02d}" for i in range(6, 14)])
    ids = [f"{p}/{t}/{e}" for p, t, e in zip(own.participant, own.trial, own.episode, strict=True)]
    person = replace(own, participant=np.full(len(own), "S06"), episode=np.array(ids), trial=np.array(ids))
    return person, base


def _relabelled(person, states: np.ndarray):
    return replace(person, state=states.astype(np.int64))


@pytest.fixture(scope="module")
def base_onnx(population, tmp_path_factory):
    path = tmp_path_factory.mktemp("base") / "fusion.onnx"
    export_onnx(population[1], path)
    return path


@pytest.fixture(scope="module")
def swapped(population):
    """The adaptation of a participant whose states show the way other states show in everybody else."""
    own, base = population
    odd = _relabelled(own, SWAP[own.state])
    return odd, adapt_fusion(base.net, odd, "S06", AdaptConfig(epochs=40, lr=3e-3))


def test_adaptation_to_a_participant_who_expresses_differently_is_adopted(swapped):
    odd, result = swapped
    assert result.adopted, result.reason
    assert result.adapted_weighted_f1 > result.base_weighted_f1 + 0.1
    _, held = time_split(odd, 0.3)
    assert weighted_f1(result.net, odd.subset(held)) == pytest.approx(result.adapted_weighted_f1)


def test_labels_that_carry_nothing_keep_the_base_model_and_say_so(population, base_onnx, tmp_path):
    own, base = population
    noise = _relabelled(own, np.random.default_rng(1).integers(0, 7, len(own)))
    before = base_onnx.read_bytes()
    result = adapt_fusion(base.net, noise, "S06", AdaptConfig(margin=0.05))
    assert not result.adopted and "kept the base model" in result.reason
    assert save_adaptation(result, base_onnx, noise, tmp_path / "P") is None
    history = json.loads((tmp_path / "P" / "adaptation.json").read_text())
    assert history[-1]["adopted"] is False and history[-1]["model"] is None
    assert not list((tmp_path / "P").glob("*.onnx")) and base_onnx.read_bytes() == before


def test_an_adopted_model_is_versioned_beside_the_participants_data(swapped, base_onnx, tmp_path):
    odd, result = swapped
    assert parity_error(net_from_onnx(base_onnx), base_onnx) < 1e-4  # the graph's weights are the torch net's
    first = save_adaptation(result, base_onnx, odd, tmp_path / "S06")
    second = save_adaptation(result, base_onnx, odd, tmp_path / "S06")
    assert (first.name, second.name) == ("fusion-S06-v1.onnx", "fusion-S06-v2.onnx")
    manifest = json.loads(first.with_suffix(".json").read_text())
    assert manifest["metrics"]["adaptation"]["adopted"] is True
    history = json.loads((tmp_path / "S06" / "adaptation.json").read_text())
    assert [h["model"] for h in history] == ["fusion-S06-v1.onnx", "fusion-S06-v2.onnx"]
    assert history[0]["base_model_id"] == json.loads(base_onnx.with_suffix(".json").read_text())["model_id"]


def test_too_few_annotated_moments_means_no_adaptation(population):
    own, base = population
    few = own.subset(np.flatnonzero(np.isin(own.episode, np.unique(own.episode)[:3])))
    result = adapt_fusion(base.net, few, "S06")
    assert not result.adopted and "only 3 annotated moments" in result.reason
