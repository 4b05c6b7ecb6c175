"""Detectors by name, each with its typed config (LeRobot-style: choose the type by name, decode its config)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import msgspec

from services.perception.detectors.base import Detector
from services.perception.detectors.color import ColorDetector, ColorDetectorConfig
from services.perception.detectors.yolo import YoloDetector, YoloDetectorConfig

DEFAULT_DETECTOR = "color"

_REGISTRY: dict[str, tuple[Callable[[Any], Detector], type[msgspec.Struct]]] = {}


def register_detector(name: str, factory: Callable[[Any], Detector], config_type: type[msgspec.Struct]) -> None:
    """Adds a detector type; `factory(config)` builds it from an instance of `config_type`."""
    if name in _REGISTRY:
        raise ValueError(f"detector {name!r} is already registered")
    _REGISTRY[name] = (factory, config_type)


def detector_names() -> tuple[str, ...]:
    return tuple(_REGISTRY)


def detector_config_type(name: str) -> type[msgspec.Struct]:
    return _lookup(name)[1]


def make_detector(name: str = DEFAULT_DETECTOR, config: msgspec.Struct | Mapping[str, Any] | None = None) -> Detector:
    """Builds detector `name`; `config` is its config Struct or a mapping decoded into it (e.g. from TOML)."""
    factory, config_type = _lookup(name)
    if config is None:
        config = {}
    if not isinstance(config, config_type):
        try:
            config = msgspec.convert(dict(config), config_type)
        except msgspec.ValidationError as exc:
            raise ValueError(f"detector {name!r} config: {exc}") from exc
    return factory(config)


def _lookup(name: str) -> tuple[Callable[[Any], Detector], type[msgspec.Struct]]:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown detector {name!r}; choose one of {', '.join(_REGISTRY)}") from None


register_detector(ColorDetector.name, ColorDetector, ColorDetectorConfig)
register_detector(YoloDetector.name, YoloDetector, YoloDetectorConfig)
