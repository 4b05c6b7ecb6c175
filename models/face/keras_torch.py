"""Rebuild a channels-last Keras CNN (the fer mini-Xception's layer set) as a torch module, layer by layer.

The torch graph runs NCHW. Keras semantics kept exactly: BatchNormalization uses the file's epsilon; 'same'
padding follows TensorFlow (total = max((⌈n/s⌉−1)·s + k − n, 0), the odd pixel goes to the bottom/right), with
zeros for convolutions and −∞ for max pooling (TF pools ignore padded cells).
"""

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from models.face.keras_hdf5 import KerasLayer, KerasModel

SUPPORTED = (
    "InputLayer",
    "Conv2D",
    "SeparableConv2D",
    "BatchNormalization",
    "Activation",
    "MaxPooling2D",
    "Add",
    "GlobalAveragePooling2D",
)


def tf_same_pads(size: int, kernel: int, stride: int, dilation: int = 1) -> tuple[int, int]:
    """TensorFlow 'SAME' padding (before, after) along one axis; the extra pixel goes after."""
    effective = (kernel - 1) * dilation + 1
    total = max((math.ceil(size / stride) - 1) * stride + effective - size, 0)
    return total // 2, total - total // 2


def _pad_same(x: torch.Tensor, kernel: tuple[int, int], stride: tuple[int, int], value: float) -> torch.Tensor:
    top, bottom = tf_same_pads(x.shape[2], kernel[0], stride[0])
    left, right = tf_same_pads(x.shape[3], kernel[1], stride[1])
    if top == bottom == left == right == 0:
        return x
    return F.pad(x, (left, right, top, bottom), value=value)


def _conv_kernel(keras_kernel: np.ndarray) -> torch.Tensor:
    # Keras (kh, kw, in, out) → torch (out, in, kh, kw)
    return torch.from_numpy(np.ascontiguousarray(keras_kernel.transpose(3, 2, 0, 1)))


def _depthwise_kernel(keras_kernel: np.ndarray) -> torch.Tensor:
    # Keras (kh, kw, C, m) → torch grouped (C·m, 1, kh, kw); both index output channels as c·m + j
    kh, kw, channels, mult = keras_kernel.shape
    grouped = keras_kernel.transpose(2, 3, 0, 1).reshape(channels * mult, 1, kh, kw)
    return torch.from_numpy(np.ascontiguousarray(grouped))


def _check_common(layer: KerasLayer) -> None:
    cfg = layer.config
    if cfg.get("data_format", "channels_last") != "channels_last":
        raise ValueError(f"layer {layer.name!r}: only channels_last Keras models are supported")
    if tuple(cfg.get("dilation_rate", (1, 1))) != (1, 1):
        raise ValueError(f"layer {layer.name!r}: dilated convolutions are not supported")
    if cfg.get("padding", "valid") not in ("valid", "same"):
        raise ValueError(f"layer {layer.name!r}: unknown padding {cfg['padding']!r}")


class KerasConv2d(nn.Module):
    """Conv2D or SeparableConv2D (depthwise then pointwise) with Keras padding and optional activation."""

    def __init__(self, layer: KerasLayer) -> None:
        super().__init__()
        _check_common(layer)
        cfg = layer.config
        self.kernel = tuple(cfg["kernel_size"])
        self.stride = tuple(cfg["strides"])
        self.same = cfg["padding"] == "same"
        self.activation = _check_activation(layer)
        w = layer.weights
        self.depthwise = "depthwise_kernel" in w
        if self.depthwise:
            self.register_buffer("dw", _depthwise_kernel(w["depthwise_kernel"]))
            self.register_buffer("weight", _conv_kernel(w["pointwise_kernel"]))
        else:
            self.register_buffer("weight", _conv_kernel(w["kernel"]))
        self.register_buffer("bias", torch.from_numpy(w["bias"]) if cfg.get("use_bias") else None)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Apply the Keras convolution to an NCHW tensor."""
        if self.same:
            x = _pad_same(x, self.kernel, self.stride, 0.0)
        if self.depthwise:
            x = F.conv2d(x, self.dw, stride=self.stride, groups=x.shape[1])
            x = F.conv2d(x, self.weight, self.bias)
        else:
            x = F.conv2d(x, self.weight, self.bias, stride=self.stride)
        return apply_activation(x, self.activation)


class KerasBatchNorm(nn.Module):
    """Inference-mode BatchNormalization over channels with the Keras epsilon."""

    def __init__(self, layer: KerasLayer) -> None:
        super().__init__()
        cfg, w = layer.config, layer.weights
        if cfg.get("axis", -1) not in (-1, 3):
            raise ValueError(f"layer {layer.name!r}: BatchNormalization over axis {cfg['axis']} is not supported")
        channels = w["moving_mean"].shape[0]
        gamma = w["gamma"] if cfg.get("scale", True) else np.ones(channels, np.float32)
        beta = w["beta"] if cfg.get("center", True) else np.zeros(channels, np.float32)
        scale = gamma / np.sqrt(w["moving_variance"] + np.float32(cfg["epsilon"]))
        self.register_buffer("scale", torch.from_numpy(scale.astype(np.float32)).view(1, -1, 1, 1))
        shift = beta - w["moving_mean"] * scale
        self.register_buffer("shift", torch.from_numpy(shift.astype(np.float32)).view(1, -1, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """y = γ(x − μ)/√(σ² + ε) + β, folded into one scale and shift."""
        return x * self.scale + self.shift


class KerasMaxPool(nn.Module):
    """MaxPooling2D; 'same' pads with −∞ so that padded cells never win."""

    def __init__(self, layer: KerasLayer) -> None:
        super().__init__()
        _check_common(layer)
        cfg = layer.config
        self.pool = tuple(cfg["pool_size"])
        self.stride = tuple(cfg["strides"] or cfg["pool_size"])
        self.same = cfg["padding"] == "same"

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Max-pool an NCHW tensor with Keras padding."""
        if self.same:
            x = _pad_same(x, self.pool, self.stride, float("-inf"))
        return F.max_pool2d(x, self.pool, self.stride)


ACTIVATIONS = ("linear", "relu", "softmax")


def apply_activation(x: torch.Tensor, name: str) -> torch.Tensor:
    """A Keras activation by name (channel axis 1 for softmax)."""
    if name == "relu":
        return F.relu(x)
    if name == "softmax":
        return F.softmax(x, dim=1)
    return x


def _check_activation(layer: KerasLayer) -> str:
    name = layer.config.get("activation", "linear")
    if name not in ACTIVATIONS:
        raise ValueError(f"layer {layer.name!r}: unsupported activation {name!r}; supported: {', '.join(ACTIVATIONS)}")
    return name


class KerasActivation(nn.Module):
    """A standalone Activation layer."""

    def __init__(self, layer: KerasLayer) -> None:
        super().__init__()
        self.name = _check_activation(layer)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Apply the activation."""
        return apply_activation(x, self.name)


def _module_for(layer: KerasLayer) -> nn.Module | None:
    if layer.kind in ("Conv2D", "SeparableConv2D"):
        return KerasConv2d(layer)
    if layer.kind == "BatchNormalization":
        return KerasBatchNorm(layer)
    if layer.kind == "MaxPooling2D":
        return KerasMaxPool(layer)
    if layer.kind == "Activation":
        return KerasActivation(layer)
    if layer.kind in ("InputLayer", "Add", "GlobalAveragePooling2D"):
        return None
    raise ValueError(f"unsupported Keras layer {layer.name!r} of class {layer.kind}; supported: {', '.join(SUPPORTED)}")


class KerasGraphNet(nn.Module):
    """The functional graph in torch. Outputs (embedding, probs): the globally averaged input of the last
    Conv2D (the classifier convolution) and the model's own output."""

    def __init__(self, model: KerasModel) -> None:
        super().__init__()
        if len(model.input_names) != 1 or len(model.output_names) != 1:
            raise ValueError("expected a single-input, single-output Keras model")
        self.order = [(layer.name, layer.kind, layer.inbound) for layer in model.layers]
        self.blocks = nn.ModuleDict()
        for layer in model.layers:
            module = _module_for(layer)
            if module is not None:
                self.blocks[layer.name] = module
        convs = [layer for layer in model.layers if layer.kind == "Conv2D"]
        if not convs or len(convs[-1].inbound) != 1:
            raise ValueError("expected a final Conv2D classifier to tap the embedding from")
        self.embedding_tap = convs[-1].inbound[0]
        self.input_name = model.input_names[0]
        self.output_name = model.output_names[0]

    def forward_all(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every layer's output by layer name (NCHW maps, or N×C after global pooling)."""
        values: dict[str, torch.Tensor] = {self.input_name: x}
        for name, kind, inbound in self.order:
            if kind == "InputLayer":
                continue
            inputs = [values[src] for src in inbound]
            if kind == "Add":
                out = inputs[0]
                for other in inputs[1:]:
                    out = out + other
            elif kind == "GlobalAveragePooling2D":
                out = inputs[0].mean(dim=(2, 3))
            else:
                out = self.blocks[name](inputs[0])
            values[name] = out
        return values

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(embedding N×C, probs N×K) for an N×1×H×W preprocessed input."""
        values = self.forward_all(x)
        return values[self.embedding_tap].mean(dim=(2, 3)), values[self.output_name]
