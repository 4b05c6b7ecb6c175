"""Assistance policies behind one interface, one per study group: manual (A), geometry (B), affect (C)."""

from __future__ import annotations

from services.coordinator.config import CoordinatorConfig, PolicyName
from services.coordinator.policies.affect import AffectPolicy
from services.coordinator.policies.base import AssistCue, AssistPolicy
from services.coordinator.policies.geometry import GeometryPolicy, TcpSource, kinematic_tcp
from services.coordinator.policies.manual import ManualPolicy
from services.coordinator.trial import TaskProgress

__all__ = [
    "AffectPolicy",
    "AssistCue",
    "AssistPolicy",
    "GeometryPolicy",
    "ManualPolicy",
    "TcpSource",
    "kinematic_tcp",
    "make_policy",
]


def make_policy(
    name: PolicyName, config: CoordinatorConfig, progress: TaskProgress, tcp: TcpSource | None = None
) -> AssistPolicy:
    """The policy `name` for one trial, reading the trial's `progress`."""
    if name == "manual":
        return ManualPolicy(progress)
    if name == "geometry":
        return GeometryPolicy(progress, config.geometry, tcp)
    if name == "affect":
        return AffectPolicy(progress, config.affect)
    raise ValueError(f"unknown assistance policy {name!r}; the policies are manual, geometry, affect")
