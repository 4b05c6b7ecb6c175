"""Arm backends registered by type name, each with its typed config (LeRobot's `make_robot_from_config`).

A backend module calls `register_arm_backend("name", ItsConfig, ItsDriver)` at import. Built-in names are
imported on first use, so `arm_config_from_mapping({"type": "sim", ...})` works without the caller
importing the sim backend; the `sim` backend lives in `services.arm_controller.drivers.sim`.
"""

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import msgspec

from .base import ArmDriver, ArmDriverConfig, Clock
from .errors import BackendUnavailableError

DriverFactory = Callable[[Any, Clock | None], ArmDriver]

_BUILTIN_MODULES = {
    "piper": "services.arm_controller.drivers.piper",
    "sim": "services.arm_controller.drivers.sim",
}


@dataclass(frozen=True, slots=True)
class ArmBackend:
    """A registered backend: its type name, config class and driver factory."""

    type_name: str
    config_type: type[ArmDriverConfig]
    factory: DriverFactory


_BY_NAME: dict[str, ArmBackend] = {}
_BY_CONFIG: dict[type[ArmDriverConfig], ArmBackend] = {}


def register_arm_backend(type_name: str, config_type: type[ArmDriverConfig], factory: DriverFactory) -> None:
    """Register a backend under `type_name`; registering the same pair again is a no-op."""
    backend = ArmBackend(type_name, config_type, factory)
    existing = _BY_NAME.get(type_name)
    if existing is not None and existing != backend:
        raise ValueError(f"arm backend {type_name!r} is already registered to {existing.config_type.__name__}")
    _BY_NAME[type_name] = backend
    _BY_CONFIG[config_type] = backend


def arm_backend(type_name: str) -> ArmBackend:
    """The backend registered as `type_name`, importing a built-in one on first use."""
    if type_name not in _BY_NAME and type_name in _BUILTIN_MODULES:
        try:
            importlib.import_module(_BUILTIN_MODULES[type_name])
        except ModuleNotFoundError as exc:
            raise BackendUnavailableError(
                f"arm backend {type_name!r} could not be imported ({exc}); is it installed?"
            ) from exc
    try:
        return _BY_NAME[type_name]
    except KeyError:
        known = ", ".join(sorted(set(_BY_NAME) | set(_BUILTIN_MODULES)))
        raise BackendUnavailableError(f"unknown arm backend {type_name!r}; known: {known}") from None


def arm_config_from_mapping(data: Mapping[str, Any]) -> ArmDriverConfig:
    """Build a typed config from `{"type": name, **fields}` (a config file section or parsed CLI flags)."""
    fields = dict(data)
    try:
        type_name = fields.pop("type")
    except KeyError:
        raise ValueError("arm driver config needs a 'type' field (e.g. 'piper' or 'sim')") from None
    config_type = arm_backend(type_name).config_type
    try:
        return msgspec.convert(fields, config_type)
    except msgspec.ValidationError as exc:
        raise ValueError(f"arm driver config for {type_name!r}: {exc}") from exc


def make_arm_driver(config: ArmDriverConfig, clock: Clock | None = None) -> ArmDriver:
    """Instantiate the driver registered for `config`'s class."""
    try:
        backend = _BY_CONFIG[type(config)]
    except KeyError:
        raise BackendUnavailableError(f"no arm backend is registered for config {type(config).__name__}") from None
    return backend.factory(config, clock)
