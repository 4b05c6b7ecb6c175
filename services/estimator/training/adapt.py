"""Per-operator adaptation: fine-tune the fusion heads on one participant's own self-annotations.

The encoders (E_P, E_M, the frozen face backbone) and the standardisers stay as trained on the population;
the token projections P_k, the attention queries q, G and both output heads W_p, W_r are fine-tuned, with an
L2 pull towards the base weights (so a few hundred windows cannot drag the model far). The participant's
windows are split in time: the last `holdout_fraction` of their annotated episodes is held back, never
trained on, and decides. The adapted model is adopted only if its weighted F1 on the held-back part beats the
base model's by `margin`; otherwise the base model stays, and the decision says so (nothing is replaced
silently). Adopted models are versioned beside the participant's data (`save_adaptation`).
"""

from __future__ import annotations

import copy
import datetime as dt
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper

from common.labels import AFFECT_STATES
from services.estimator.fusion.contract import manifest_path
from services.estimator.fusion.model import FusionDims, FusionNet
from services.estimator.training.dataset import FusionDataset
from services.estimator.training.metrics import classification_metrics
from services.estimator.training.objective import pilot_loss
from services.estimator.training.train import TrainConfig, TrainedModel, model_inputs, predict

HEAD_MODULES = ("P", "G", "W_p", "W_r")  # and the attention queries q


@dataclass(frozen=True)
class AdaptConfig:
    epochs: int = 30
    batch_size: int = 64
    lr: float = 5e-4
    anchor: float = 1e-3  # λ of the L2 pull towards the base weights
    holdout_fraction: float = 0.3  # the latest share of the participant's annotated episodes
    margin: float = 0.01  # weighted-F1 gain on the held-back part needed to adopt
    min_episodes: int = 6  # fewer annotated moments than this: no adaptation at all
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 < self.holdout_fraction < 1.0:
            raise ValueError(f"holdout_fraction must lie in (0, 1), got {self.holdout_fraction}")


@dataclass
class AdaptationResult:
    participant: str
    adopted: bool
    reason: str
    base_weighted_f1: float
    adapted_weighted_f1: float
    windows: dict[str, int]
    net: FusionNet | None = field(default=None, repr=False)  # the adapted net (also when not adopted)

    def record(self) -> dict:
        return {k: v for k, v in asdict(self).items() if k != "net"}


def net_from_onnx(onnx_path: Path) -> FusionNet:
    """The torch net of an exported fusion model, from the graph's initializers (their names are the
    state_dict's under `net.`), so adaptation needs only the files the estimator loads."""
    manifest = json.loads(manifest_path(onnx_path).read_text())
    arch = manifest["architecture"]
    dims = FusionDims(**{k: arch[k] for k in ("face", "physio", "motion", "d_model", "hidden", "heads")})
    net = FusionNet(dims)
    weights = {
        init.name.removeprefix("net."): torch.from_numpy(numpy_helper.to_array(init).copy())
        for init in onnx.load(str(onnx_path)).graph.initializer
        if init.name.startswith("net.")
    }
    missing = set(net.state_dict()) - set(weights)
    if missing:
        raise ValueError(f"{onnx_path}: the graph lacks weights {sorted(missing)[:4]}…; re-export the model")
    net.load_state_dict({k: weights[k] for k in net.state_dict()})
    return net.eval()


def time_split(ds: FusionDataset, holdout_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """(train rows, held-back rows): whole annotated episodes, the latest ones held back (the dataset's rows
    are in recording order, so an episode's first row gives its time order)."""
    episodes = list(dict.fromkeys(ds.episode.tolist()))
    n_held = max(1, round(holdout_fraction * len(episodes)))
    held = set(episodes[-n_held:])
    is_held = np.array([e in held for e in ds.episode.tolist()])
    return np.flatnonzero(~is_held), np.flatnonzero(is_held)


def weighted_f1(net: FusionNet, ds: FusionDataset) -> float:
    p, _ = predict(net, ds)
    return classification_metrics(ds.state, p.argmax(1), AFFECT_STATES)["weighted_f1"]


def _fine_tune(base: FusionNet, train: FusionDataset, cfg: AdaptConfig) -> FusionNet:
    net = copy.deepcopy(base)
    net.requires_grad_(False)
    heads = [net.q, *(p for name in HEAD_MODULES for p in getattr(net, name).parameters())]
    for p in heads:
        p.requires_grad_(True)
    anchors = [p.detach().clone() for p in heads]
    opt = torch.optim.Adam(heads, lr=cfg.lr)
    inputs = model_inputs(train)
    state = torch.from_numpy(train.state)
    counts = np.bincount(train.state, minlength=len(AFFECT_STATES)).astype(np.float64)
    weight = torch.from_numpy((len(state) / (np.count_nonzero(counts) * counts[train.state])).astype(np.float32))
    gen = torch.Generator().manual_seed(cfg.seed)
    net.train()
    for _ in range(cfg.epochs):
        for rows in torch.randperm(len(state), generator=gen).split(cfg.batch_size):
            logits_p, logits_r, _ = net(*(x[rows] for x in inputs))
            loss = pilot_loss(logits_p, logits_r, state[rows], weight[rows], gamma=1.0)
            loss = loss + cfg.anchor * sum(((p - a) ** 2).sum() for p, a in zip(heads, anchors, strict=True))
            opt.zero_grad()
            loss.backward()
            opt.step()
    return net.eval()


def adapt_fusion(
    base: FusionNet, ds: FusionDataset, participant: str, cfg: AdaptConfig = AdaptConfig()
) -> AdaptationResult:
    """Fine-tunes on `participant`'s windows of `ds` and decides on the held-back part (module doc)."""
    own = ds.of_participants([participant])
    own = own.subset(own.availability.any(axis=1))
    episodes = len(set(own.episode.tolist()))
    if episodes < cfg.min_episodes:
        return AdaptationResult(participant, False, f"only {episodes} annotated moments (need {cfg.min_episodes})",
                                float("nan"), float("nan"), {"train": 0, "held_back": 0})  # fmt: skip
    train_rows, held_rows = time_split(own, cfg.holdout_fraction)
    train, held = own.subset(train_rows), own.subset(held_rows)
    adapted = _fine_tune(base, train, cfg)
    f1_base, f1_adapted = weighted_f1(base, held), weighted_f1(adapted, held)
    adopted = f1_adapted >= f1_base + cfg.margin
    reason = f"held-back weighted F1 {f1_adapted:.3f} vs base {f1_base:.3f}: " + (
        "adapted model adopted" if adopted else f"kept the base model (needs +{cfg.margin:.2f})"
    )
    return AdaptationResult(participant, adopted, reason, f1_base, f1_adapted,
                            {"train": len(train), "held_back": len(held)}, adapted)  # fmt: skip


def save_adaptation(result: AdaptationResult, base_onnx: Path, ds: FusionDataset, out_dir: Path) -> Path | None:
    """Appends the decision to OUT/adaptation.json and, if adopted, exports OUT/fusion-<P>-v<N>.onnx (+ manifest
    naming the base model); returns the model to use: the new version, or None to keep the base model."""
    from services.estimator.training.export import export_onnx

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / "adaptation.json"
    history = json.loads(log_path.read_text()) if log_path.exists() else []
    base_manifest = json.loads(manifest_path(base_onnx).read_text())
    entry = result.record() | {
        "base_model_id": base_manifest["model_id"],
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "model": None,
    }
    path = None
    if result.adopted and result.net is not None:
        version = 1 + sum(1 for h in history if h.get("model"))
        path = out_dir / f"fusion-{result.participant}-v{version}.onnx"
        trained = TrainedModel(
            net=result.net, config=TrainConfig(), physio_names=ds.physio_names, motion_names=ds.motion_names,
            backbone=ds.backbone, data_description=f"{base_manifest['model_id']} adapted to {result.participant}: "
            f"{result.windows['train']} windows ({result.reason})",
            metrics={"adaptation": result.record()},
        )  # fmt: skip
        manifest = export_onnx(trained, path)
        entry["model"] = path.name
        entry["model_id"] = manifest["model_id"]
    history.append(entry)
    log_path.write_text(json.dumps(history, indent=2) + "\n")
    return path
