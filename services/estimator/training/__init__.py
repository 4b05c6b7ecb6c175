"""Training and export of the estimator's models (torch, CPU): the fusion model, the physiology encoder's
EmoWear pretraining and the face heads on DAiSEE labels.

`train_fusion(dataset, config) -> TrainedModel`, `export_onnx(model, path) -> manifest`; datasets come from
`load_study(STUDY_DIR)` or `synthetic_dataset(n_participants, rng)`. `cli` holds the `asa train` / `asa export`
argument parsers.
"""

from services.estimator.training.dataset import FusionDataset
from services.estimator.training.emowear import (
    EmoWearWindows,
    PhysioPretraining,
    load_emowear_csv,
    pretrain_physio_encoder,
)
from services.estimator.training.export import export_onnx
from services.estimator.training.face_heads import FaceClip, load_daisee_labels, load_face_clips, train_face_heads
from services.estimator.training.study import load_study
from services.estimator.training.synthetic import synthetic_dataset, synthetic_emowear
from services.estimator.training.train import TrainConfig, TrainedModel, train_fusion

__all__ = [
    "EmoWearWindows",
    "FaceClip",
    "FusionDataset",
    "PhysioPretraining",
    "TrainConfig",
    "TrainedModel",
    "export_onnx",
    "load_daisee_labels",
    "load_emowear_csv",
    "load_face_clips",
    "load_study",
    "pretrain_physio_encoder",
    "synthetic_dataset",
    "synthetic_emowear",
    "train_face_heads",
    "train_fusion",
]
