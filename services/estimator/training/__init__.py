"""Training and export of the estimator's models (torch, CPU): the fusion model, the physiology encoder's
EmoWear pretraining and the face heads on DAiSEE labels.

`train_fusion(dataset, config) -> TrainedModel`, `export_onnx(model, path) -> manifest`; datasets come from
`load_study(STUDY_DIR)` or `synthetic_dataset(n_participants, rng)`. `cli` holds the `asa train` / `asa export`
argument parsers.
"""

import importlib

# name → its module: loaded on first use, so the torch-free parts (dataset, study, the window layout) import
# without torch — the live simulator and the batch study read them, and torch alone costs ~200 MB of RSS
_EXPORTS = {
    "FusionDataset": "dataset",
    "EmoWearWindows": "emowear",
    "PhysioPretraining": "emowear",
    "load_emowear_csv": "emowear",
    "pretrain_physio_encoder": "emowear",
    "export_onnx": "export",
    "FaceClip": "face_heads",
    "load_daisee_labels": "face_heads",
    "load_face_clips": "face_heads",
    "train_face_heads": "face_heads",
    "load_study": "study",
    "synthetic_dataset": "synthetic",
    "synthetic_emowear": "synthetic",
    "TrainConfig": "train",
    "TrainedModel": "train",
    "train_fusion": "train",
}


def __getattr__(name: str) -> object:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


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
