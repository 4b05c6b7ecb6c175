"""A deploy profile: which services run, with which config, connected through which router (a file, not code)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import msgspec

from common.config import ConfigError, load_config

PROFILE_DIR = Path(__file__).resolve().parents[2] / "deploy" / "profiles"


class ServiceEntry(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    name: str  # the service name (its liveliness token, its log file)
    command: list[str] = msgspec.field(default_factory=list)  # the `asa` subcommand; default [name]
    config: str | None = None  # relative to the repository root
    args: list[str] = msgspec.field(default_factory=list)
    # config field → `asa up` option it takes its value from ("group", "seed", "run_dir")
    from_up: dict[str, str] = msgspec.field(default_factory=dict)
    required: bool = True  # the stack is "up" only when this service's liveliness token is seen


class Profile(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    site: str = "sim"
    router_endpoint: str = "tcp/127.0.0.1:7447"
    start_timeout_s: float = 30.0
    stop_timeout_s: float = 5.0
    services: list[ServiceEntry] = msgspec.field(default_factory=list)
    # Restart=on-failure, as the systemd units do: a child that dies with a non-zero code is started again
    restart: Literal["no", "on-failure"] = "on-failure"
    restart_delay_s: float = 1.0
    max_restarts: int = 5
    # `section.field=value` settings of the launcher's own bus session (TLS profiles: its certificate)
    launcher_bus: list[str] = msgspec.field(default_factory=list)


def profile_path(name_or_path: str) -> Path:
    """`sim` → deploy/profiles/sim.toml; anything with a suffix or a slash is taken as a path."""
    if name_or_path.endswith(".toml") or "/" in name_or_path:
        return Path(name_or_path)
    return PROFILE_DIR / f"{name_or_path}.toml"


def load_profile(name_or_path: str) -> Profile:
    path = profile_path(name_or_path)
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))
        raise ConfigError(f"no deploy profile {name_or_path!r} ({path} does not exist; known: {known})")
    profile = load_config(path, Profile)
    names = [s.name for s in profile.services]
    if "router" not in names:
        raise ConfigError(f"{path}: a profile needs a service named 'router'")
    if len(set(names)) != len(names):
        raise ConfigError(f"{path}: service names repeat: {names}")
    return profile
