"""Training the fusion model on CPU: participant split, standardisation fit, balanced loss, modality dropout.

`train_fusion(dataset, config)` holds out whole participants (never windows) for the reported metrics, fits
the in-graph standardisation on the training participants' observed values, optionally starts E_P from an
EmoWear pretraining (then frozen or fine-tuned), and minimises eq. pilot-loss with AdamW. Windows with no
token at all are left out: the runtime answers "unavailable" for them without the model. Deterministic for
a seed on a given machine (seeded init, a seeded generator for shuffling and dropout).
"""

from __future__ import annotations

import pickle
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES
from services.estimator.fusion.model import FusionDims, FusionNet
from services.estimator.training.dataset import FusionDataset
from services.estimator.training.emowear import PhysioPretraining
from services.estimator.training.metrics import classification_metrics
from services.estimator.training.objective import STATE_TO_CATEGORY, balance_weights, modality_dropout, pilot_loss

CHECKPOINT_FORMAT = "asa-fusion-checkpoint/1"


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters; the paper's sizes by default (256-d tokens, 4 heads)."""

    seed: int = 0
    epochs: int = 25
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    gamma: float = 1.0  # γ in eq. pilot-loss
    modality_dropout: float = 0.3  # per window, the chance that one observed token is masked out
    val_fraction: float = 0.2  # share of participants held out for the reported metrics (0: none)
    physio_encoder: str = "finetune"  # after EmoWear pretraining: "finetune" or "frozen"
    d_model: int = 256
    hidden: int = 256
    heads: int = 4

    def __post_init__(self) -> None:
        if self.physio_encoder not in ("finetune", "frozen"):
            raise ValueError(f"physio_encoder must be 'finetune' or 'frozen', got {self.physio_encoder!r}")
        if not 0.0 <= self.modality_dropout <= 1.0 or not 0.0 <= self.val_fraction < 1.0:
            raise ValueError("modality_dropout must lie in [0, 1] and val_fraction in [0, 1)")


@dataclass
class TrainedModel:
    """A trained fusion net with everything the export manifest needs."""

    net: FusionNet
    config: TrainConfig
    physio_names: tuple[str, ...]
    motion_names: tuple[str, ...]
    backbone: str
    data_description: str
    split: dict[str, list[str]] = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    physio_pretraining: str | None = None

    def save(self, path: Path) -> None:
        """A torch checkpoint (weights and JSON-able metadata; loads with weights_only=True)."""
        meta = {k: v for k, v in asdict(self).items() if k not in ("net", "config")}
        meta |= {"physio_names": list(self.physio_names), "motion_names": list(self.motion_names)}
        blob = {"format": CHECKPOINT_FORMAT, "dims": asdict(self.net.dims), "config": asdict(self.config)}
        torch.save(blob | {"state_dict": self.net.state_dict(), "meta": meta}, Path(path))

    @classmethod
    def load(cls, path: Path) -> TrainedModel:
        """Read a checkpoint written by `save`."""
        try:
            blob = torch.load(Path(path), map_location="cpu", weights_only=True)
        except (pickle.UnpicklingError, RuntimeError, EOFError) as exc:
            raise ValueError(f"{path}: not a fusion checkpoint ({type(exc).__name__})") from None
        if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not a fusion checkpoint ({CHECKPOINT_FORMAT})")
        net = FusionNet(FusionDims(**blob["dims"]))
        net.load_state_dict(blob["state_dict"])
        meta = blob["meta"]
        meta |= {"physio_names": tuple(meta["physio_names"]), "motion_names": tuple(meta["motion_names"])}
        return cls(net=net.eval(), config=TrainConfig(**blob["config"]), **meta)


def split_participants(participants: list[str], val_fraction: float, seed: int) -> tuple[list[str], list[str]]:
    """(train, held-out) participant ids; at least one held out when val_fraction > 0."""
    ids = sorted(set(participants))
    if val_fraction == 0.0:
        return ids, []
    if len(ids) < 2:
        raise ValueError(f"holding out participants needs at least 2, the dataset has {len(ids)}")
    order = np.random.default_rng(seed).permutation(len(ids))
    n_val = min(len(ids) - 1, max(1, round(val_fraction * len(ids))))
    held = sorted(ids[i] for i in order[:n_val])
    return [p for p in ids if p not in held], held


def model_inputs(ds: FusionDataset) -> tuple[torch.Tensor, ...]:
    """The dataset as the contract's inputs (contract.INPUTS order), float32."""
    mask = ds.motion_mask.astype(np.float32)
    a = ds.availability.astype(np.float32)
    arrays = (ds.face, ds.physio, ds.physio_mask.astype(np.float32), ds.motion[:, 0], mask[:, 0], ds.motion[:, 1])
    arrays += (mask[:, 1], a[:, 0], a[:, 1], a[:, 2], a[:, 3])
    return tuple(torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)) for x in arrays)


def _drop_tokens(inputs: tuple[torch.Tensor, ...], p: float, gen: torch.Generator) -> tuple[torch.Tensor, ...]:
    """Modality dropout on a batch: the motion token is dropped by zeroing both sides' availability."""
    a_face, a_physio, a_left, a_right = inputs[7:]
    tokens = torch.stack([a_face > 0.5, a_physio > 0.5, (a_left > 0.5) | (a_right > 0.5)], dim=1)
    keep = modality_dropout(tokens, p, gen).float()
    return (*inputs[:7], a_face * keep[:, 0], a_physio * keep[:, 1], a_left * keep[:, 2], a_right * keep[:, 2])


def _fit_standardizers(net: FusionNet, ds: FusionDataset) -> None:
    net.face_scale.fit(
        torch.from_numpy(ds.face), torch.from_numpy(np.repeat(ds.face_available[:, None], ds.face_dim, 1))
    )
    net.physio_scale.fit(torch.from_numpy(ds.physio), torch.from_numpy(ds.physio_mask))
    sides = ds.motion.reshape(-1, ds.motion.shape[2])
    net.motion_scale.fit(torch.from_numpy(sides), torch.from_numpy(ds.motion_mask.reshape(sides.shape)))


@torch.no_grad()
def predict(net: FusionNet, ds: FusionDataset) -> tuple[np.ndarray, np.ndarray]:
    """p̂ (N, 7) and r̂ (N, 3) from the torch net (rows with no token at all are finite placeholders)."""
    logits_p, logits_r, _ = net.eval()(*model_inputs(ds))
    return torch.softmax(logits_p, 1).numpy(), torch.softmax(logits_r, 1).numpy()


def evaluate(net: FusionNet, ds: FusionDataset, train_states: np.ndarray) -> dict:
    """State and category metrics on the windows with any token, and the prior baseline (the training set's
    most frequent state, the mode of its empirical distribution) on the same windows."""
    usable = ds.availability.any(axis=1)
    held = ds.subset(usable)
    p, r = predict(net, held)
    prior_state = int(np.bincount(train_states, minlength=len(AFFECT_STATES)).argmax())
    category = STATE_TO_CATEGORY.numpy()[held.state]
    return {
        "coverage": {"windows": len(ds), "with_any_token": int(usable.sum())},
        "states": classification_metrics(held.state, p.argmax(1), AFFECT_STATES),
        "categories": classification_metrics(category, r.argmax(1), AFFECT_CATEGORIES),
        "prior_baseline": {
            "state": AFFECT_STATES[prior_state],
            "states": classification_metrics(held.state, np.full(len(held), prior_state), AFFECT_STATES),
        },
    }


def train_fusion(
    dataset: FusionDataset, config: TrainConfig = TrainConfig(), physio_pretraining: PhysioPretraining | None = None
) -> TrainedModel:
    """Train on the training participants and report metrics on the held-out ones (module docstring)."""
    train_ids, held_ids = split_participants(dataset.participants(), config.val_fraction, config.seed)
    train = dataset.of_participants(train_ids)
    train = train.subset(train.availability.any(axis=1))
    n_physio, n_motion = len(dataset.physio_names), len(dataset.motion_names)
    dims = FusionDims(dataset.face_dim, n_physio, n_motion, config.d_model, config.hidden, config.heads)
    with torch.random.fork_rng():
        torch.manual_seed(config.seed)
        net = FusionNet(dims)
    _fit_standardizers(net, train)
    if physio_pretraining is not None:
        net.E_P.load_state_dict(physio_pretraining.encoder_state)
        net.E_P.requires_grad_(config.physio_encoder == "finetune")
    params = [p for p in net.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    inputs = model_inputs(train)
    state = torch.from_numpy(train.state)
    weight = torch.from_numpy(balance_weights(train.participant, train.trial, train.episode).astype(np.float32))
    gen = torch.Generator().manual_seed(config.seed)
    net.train()
    for _ in range(config.epochs):
        for rows in torch.randperm(len(state), generator=gen).split(config.batch_size):
            batch = _drop_tokens(tuple(x[rows] for x in inputs), config.modality_dropout, gen)
            logits_p, logits_r, _ = net(*batch)
            loss = pilot_loss(logits_p, logits_r, state[rows], weight[rows], config.gamma)
            opt.zero_grad()
            loss.backward()
            opt.step()
    net.eval()
    metrics = {"held_out": evaluate(net, dataset.of_participants(held_ids), train.state)} if held_ids else {}
    return TrainedModel(
        net=net,
        config=config,
        physio_names=tuple(dataset.physio_names),
        motion_names=tuple(dataset.motion_names),
        backbone=dataset.backbone,
        data_description=dataset.description,
        split={"train": train_ids, "held_out": held_ids},
        metrics=metrics,
        physio_pretraining=None if physio_pretraining is None else physio_pretraining.description,
    )
