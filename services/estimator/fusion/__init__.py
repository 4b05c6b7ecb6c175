"""Masked multi-head token fusion (eq. masked-fusion) and the two softmax heads (eq. causal-output).

`runtime.FusionModel` serves an exported model on ONNX Runtime (numpy + onnxruntime only); `model` is the torch
network used by `services.estimator.training` and never imported at run time; `contract` names the graph's
inputs and outputs for both.
"""

from services.estimator.fusion.runtime import FusionModel, FusionOutput

__all__ = ["FusionModel", "FusionOutput"]
