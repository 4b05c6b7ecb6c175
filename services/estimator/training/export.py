"""ONNX export of a trained fusion model, with a JSON manifest beside it and a parity check against torch.

The graph is `FusionProbabilities` (contract.py lists its inputs and outputs) with a dynamic batch axis.
torch 2.13's default exporter (dynamo=True, needs onnxscript) is tried first; the legacy TorchScript exporter
(dynamo=False) is the fallback. The manifest records which one ran. After writing, ONNX Runtime is run on random
inputs with random masks and token availabilities, and the export is refused if it disagrees with torch by more
than PARITY_TOLERANCE.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import logging
import os
import warnings
from dataclasses import asdict
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES, SIDES
from services.estimator.fusion.contract import (
    FORMAT_VERSION,
    INPUTS,
    MASK_BIAS,
    OUTPUTS,
    TOKENS,
    input_widths,
    manifest_path,
)
from services.estimator.fusion.model import FusionNet, FusionProbabilities
from services.estimator.training.train import TrainedModel

OPSET = 18
PARITY_TOLERANCE = 1e-5


def random_inputs(net: FusionNet, batch: int, seed: int) -> tuple[torch.Tensor, ...]:
    """Contract inputs with raw-scale values, random feature masks and random token availability."""
    g = torch.Generator().manual_seed(seed)
    d = net.dims
    inputs = []
    for name, width in input_widths(d.face, d.physio, d.motion).items():
        if name.startswith("a_"):
            inputs.append((torch.rand(batch, generator=g) > 0.3).float())
        elif name.endswith("_mask"):
            inputs.append((torch.rand(batch, width, generator=g) > 0.3).float())
        else:
            scale = {"face": net.face_scale, "physio": net.physio_scale}.get(name, net.motion_scale)
            inputs.append(scale.mean + scale.std * torch.randn(batch, width, generator=g))
    return tuple(inputs)


def _export(graph: torch.nn.Module, example: tuple[torch.Tensor, ...], path: Path) -> str:
    names = {"input_names": list(INPUTS), "output_names": list(OUTPUTS), "opset_version": OPSET}
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)  # the exporter logs every torchvision op it cannot register
    try:
        batch = torch.export.Dim("batch", min=1, max=65536)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the exporter's notes on axis renaming and its own deprecations
            program = torch.onnx.export(
                graph, example, dynamic_shapes=(tuple({0: batch} for _ in INPUTS),), dynamo=True, verbose=False, **names
            )
        program.save(str(path))
        return "dynamo"
    except Exception as exc:  # any failure of the new exporter falls back to the legacy one
        warnings.warn(f"dynamo ONNX export failed ({type(exc).__name__}: {exc}); using dynamo=False", stacklevel=2)
    finally:
        logger.setLevel(level)
    axes = {n: {0: "batch"} for n in (*INPUTS, *OUTPUTS)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(graph, example, str(path), dynamo=False, dynamic_axes=axes, **names)
    return "torchscript"


def parity_error(net: FusionNet, onnx_path: Path, batch: int = 64, seed: int = 0) -> float:
    """max |ONNX Runtime − torch| over all outputs on random masked inputs."""
    inputs = random_inputs(net, batch, seed)
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    got = session.run(list(OUTPUTS), {n: x.numpy() for n, x in zip(INPUTS, inputs, strict=True)})
    with torch.no_grad():
        want = FusionProbabilities(net.eval())(*inputs)
    return max(float(np.abs(g - w.numpy()).max()) for g, w in zip(got, want, strict=True))


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def export_onnx(model: TrainedModel, path: Path) -> dict:
    """Write `path` (.onnx) and its manifest (same stem, .json); returns the manifest. Both are written beside
    their places and moved there when complete, the manifest last: an estimator serving `path` never reads a
    half-written model, and reloads the pair once both are in."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    staged = path.with_name(f".{path.name}.tmp")
    net = model.net.eval()
    exporter = _export(FusionProbabilities(net), random_inputs(net, 2, seed=1), staged)
    error = parity_error(net, staged)
    if not error <= PARITY_TOLERANCE:
        staged.unlink(missing_ok=True)
        raise RuntimeError(f"{path}: ONNX Runtime differs from torch by {error:.3g} (limit {PARITY_TOLERANCE:g})")
    d = net.dims
    widths = input_widths(d.face, d.physio, d.motion)
    manifest = {
        "format_version": FORMAT_VERSION,
        "model_id": f"fusion-{_sha256(staged)[:12]}",
        "onnx_file": path.name,
        "onnx_sha256": _sha256(staged),
        "inputs": [
            {"name": n, "shape": ["batch", w] if w else ["batch"], "dtype": "float32"} for n, w in widths.items()
        ],
        "outputs": [
            {"name": "p_states", "shape": ["batch", len(AFFECT_STATES)], "dtype": "float32"},
            {"name": "r_categories", "shape": ["batch", len(AFFECT_CATEGORIES)], "dtype": "float32"},
            {"name": "attention", "shape": ["batch", d.heads, len(TOKENS)], "dtype": "float32"},
        ],
        "physio_feature_names": list(model.physio_names),
        "motion_feature_names": list(model.motion_names),
        "motion_sides": list(SIDES),
        "tokens": list(TOKENS),
        "token_dims": {"face": d.face, "physio": d.physio, "motion": d.motion},
        "architecture": asdict(d) | {"d_head": d.d_head, "mask_bias": MASK_BIAS},
        "backbone": model.backbone,
        "states": list(AFFECT_STATES),
        "categories": list(AFFECT_CATEGORIES),
        "training": {
            "data": model.data_description,
            "physio_pretraining": model.physio_pretraining,
            "split": model.split,
            "config": asdict(model.config),
        },
        "metrics": model.metrics,
        "opset": OPSET,
        "exporter": exporter,
        "parity_max_abs": error,
        "torch_version": torch.__version__,
        "onnxruntime_version": ort.__version__,
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }
    staged_manifest = manifest_path(staged)
    staged_manifest.write_text(json.dumps(manifest, indent=2) + "\n")
    os.replace(staged, path)
    os.replace(staged_manifest, manifest_path(path))
    return manifest
