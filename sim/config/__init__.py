"""Packaged default configurations of the simulation core: world, tasks, overhead camera (TOML)."""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

from common.config import load_config

T = TypeVar("T")

CONFIG_DIR: Path = Path(__file__).parent
WORLD_TOML: Path = CONFIG_DIR / "world.toml"
TASKS_TOML: Path = CONFIG_DIR / "tasks.toml"
CAMERA_TOML: Path = CONFIG_DIR / "camera.toml"


def load_sim_config(default: Path, cls: type[T], path: str | Path | None, overrides: list[str] | None) -> T:
    """`path` (a complete file) or the packaged `default`, with `section.field=value` overrides applied.

    The TOML files are the single source of the defaults: the config Structs have no defaults of their own.
    """
    return load_config(default if path is None else path, cls, overrides)
