"""Read a Keras (2.x, HDF5) functional model's config and weights with h5py alone, no TensorFlow.

Layout: the root attribute `model_config` is the JSON of the functional model (`config.layers`, each with
`class_name`, `name`, `config`, `inbound_nodes`); `model_weights/<layer>` has the attribute `weight_names`
listing its datasets in order (e.g. `conv2d_1_1/kernel:0`), relative to that group.
"""

import io
import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np


@dataclass(frozen=True)
class KerasLayer:
    """One layer of the functional graph: its type, config, input layer names and weights by short name."""

    name: str
    kind: str
    config: dict
    inbound: tuple[str, ...]
    weights: dict[str, np.ndarray]


@dataclass(frozen=True)
class KerasModel:
    """The layers in config order (topological for a functional model) and the graph's ends."""

    layers: tuple[KerasLayer, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    keras_version: str

    def layer(self, name: str) -> KerasLayer:
        """The layer called `name`."""
        for layer in self.layers:
            if layer.name == name:
                return layer
        raise KeyError(f"Keras model has no layer named {name!r}")


def _text(value: bytes | str) -> str:
    return value.decode("utf-8") if isinstance(value, bytes) else value


def _inbound(layer_json: dict) -> tuple[str, ...]:
    nodes = layer_json.get("inbound_nodes") or []
    if len(nodes) > 1:
        raise ValueError(f"Keras layer {layer_json['name']!r} is shared ({len(nodes)} call sites); not supported")
    return tuple(entry[0] for entry in nodes[0]) if nodes else ()


def _layer_weights(group: h5py.Group | None) -> dict[str, np.ndarray]:
    if group is None:
        return {}
    weights = {}
    for full_name in group.attrs.get("weight_names", []):
        full_name = _text(full_name)
        short = full_name.rsplit("/", 1)[-1].split(":", 1)[0]
        weights[short] = np.asarray(group[full_name], dtype=np.float32)
    return weights


def read_keras_model(source: Path | bytes) -> KerasModel:
    """Parse a Keras HDF5 model file (a path, or the file's bytes) into layers with their weights."""
    handle = io.BytesIO(source) if isinstance(source, bytes) else source
    with h5py.File(handle, "r") as f:
        if "model_config" not in f.attrs or "model_weights" not in f:
            raise ValueError("not a Keras model file: needs the 'model_config' attribute and 'model_weights' group")
        config = json.loads(_text(f.attrs["model_config"]))
        if config.get("class_name") not in ("Model", "Functional"):
            raise ValueError(f"expected a functional Keras model, got class {config.get('class_name')!r}")
        groups = f["model_weights"]
        layers = tuple(
            KerasLayer(
                name=lj["name"],
                kind=lj["class_name"],
                config=lj["config"],
                inbound=_inbound(lj),
                weights=_layer_weights(groups.get(lj["name"])),
            )
            for lj in config["config"]["layers"]
        )
        version = _text(f.attrs.get("keras_version", "unknown"))
    body = config["config"]
    return KerasModel(
        layers=layers,
        input_names=tuple(entry[0] for entry in body["input_layers"]),
        output_names=tuple(entry[0] for entry in body["output_layers"]),
        keras_version=version,
    )
