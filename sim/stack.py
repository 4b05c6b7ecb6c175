"""The whole ASA stack in one process on the in-process bus: the simulator and every service's real code.

`start_stack` starts them on an `InProcNetwork` with the configs the live profile uses (deploy/config/),
adjusted for batch (uncompressed camera payloads, no recorder unless asked); the caller drives virtual time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from common.bus import InProcNetwork
from common.config import load_config
from common.runtime import BatchService, Service, start_batch

if TYPE_CHECKING:
    from sim.node import Simulator

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO_ROOT / "deploy" / "config"


@dataclass
class Stack:
    network: InProcNetwork
    services: dict[str, BatchService]

    @property
    def sim(self) -> Simulator:
        return self.services["sim"].service

    def run_until_done(self, max_s: float, step_s: float = 1.0) -> float:
        """Runs virtual time until the simulated schedule is done (or `max_s`); returns simulated seconds."""
        t0 = self.network.clock.now_ns()
        while not self.sim.done and (self.network.clock.now_ns() - t0) / 1e9 < max_s:
            self.network.run_for(step_s)
        return (self.network.clock.now_ns() - t0) / 1e9

    def handler_errors(self) -> dict[str, int]:
        """Per service, how many of its handlers raised (a live service logs it and keeps running)."""
        return {name: svc.ctx.handler_errors for name, svc in self.services.items() if svc.ctx.handler_errors}

    def close(self) -> None:
        for svc in reversed(list(self.services.values())):
            svc.close()


def _service_classes(with_recorder: bool) -> list[tuple[str, type[Service]]]:
    from services.arm_controller.node import ArmController
    from services.coordinator.node import Coordinator
    from services.estimator.node import Estimator
    from services.perception.node import Perception
    from services.sensor_hub.node import SensorHub
    from sim.node import Simulator

    classes: list[tuple[str, type[Service]]] = [
        ("arm_controller", ArmController),
        ("perception", Perception),
        ("coordinator", Coordinator),
        ("estimator", Estimator),
        ("sensor_hub", SensorHub),
        ("sim", Simulator),
    ]
    if with_recorder:
        from services.recorder.node import Recorder

        classes.append(("recorder", Recorder))
    return classes


def start_stack(
    network: InProcNetwork,
    *,
    overrides: dict[str, list[str]] | None = None,
    with_recorder: bool = False,
) -> Stack:
    """Starts every service on `network`; `overrides[name]` are `section.field=value` settings."""
    overrides = overrides or {}
    services: dict[str, BatchService] = {}
    for name, cls in _service_classes(with_recorder):
        path = CONFIG_DIR / f"{name}.toml"
        extra = ["runtime.health_period_s=5.0", *overrides.get(name, [])]
        if name == "sim":
            extra = ["frames='raw'", *extra]
        cfg = load_config(path if path.exists() else None, cls.Config, extra)
        services[name] = start_batch(cls, cfg, network)
    return Stack(network, services)
