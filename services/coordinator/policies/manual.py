"""Group A: direct manual teleoperation; the policy never assists."""

from __future__ import annotations

from services.coordinator.policies.base import AssistPolicy


class ManualPolicy(AssistPolicy):
    """Never fires: every hook keeps the no-evidence default."""

    name = "manual"
