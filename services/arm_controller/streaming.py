"""Online jerk-limited following of a streamed joint target, one control tick at a time (Ruckig online)."""

import numpy as np
from ruckig import InputParameter, OutputParameter, Result, Ruckig, RuckigError

from services.arm_controller.limits import PlanningLimits


class JerkLimitedFollower:
    """Moves towards the latest joint target within v/a/j limits, advancing `dt` seconds per `step`.

    Targets are clipped into [lower, upper] before Ruckig sees them. Positions can still pass a limit
    briefly when the state is already moving towards it faster than it can brake.
    """

    def __init__(self, limits: PlanningLimits, lower: np.ndarray, upper: np.ndarray, dt: float, q: np.ndarray) -> None:
        """Follow within `limits` and the joint range [lower, upper] at period `dt` (s), starting at rest at `q`."""
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"control period must be finite and > 0 s, got {dt}")
        self._n = limits.n_joints
        self._lower, self._upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self._otg = Ruckig(self._n, dt)
        self._inp = InputParameter(self._n)
        self._out = OutputParameter(self._n)
        self._inp.max_velocity = list(limits.v_max)
        self._inp.max_acceleration = list(limits.a_max)
        self._inp.max_jerk = list(limits.j_max)
        self.reset(q)

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None, ddq: np.ndarray | None = None) -> None:
        """Start from the measured state (q, dq, ddq); dq and ddq default to rest."""
        zeros = np.zeros(self._n)
        for name, v in (("q", q), ("dq", zeros if dq is None else dq), ("ddq", zeros if ddq is None else ddq)):
            self._check(name, v)
        self._inp.current_position = list(q)
        self._inp.current_velocity = list(zeros if dq is None else dq)
        self._inp.current_acceleration = list(zeros if ddq is None else ddq)
        self._inp.target_position = list(q)
        self._inp.target_velocity = list(zeros)
        self._otg.reset()

    def step(self, q_target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance one tick towards `q_target` (rad); returns the commanded (q, dq, ddq)."""
        self._check("target q", q_target)
        self._inp.target_position = list(np.clip(q_target, self._lower, self._upper))
        try:
            result = self._otg.update(self._inp, self._out)
        except RuckigError as error:
            raise RuntimeError(f"Ruckig online update failed: {str(error).strip()}") from error
        if result not in (Result.Working, Result.Finished):
            raise RuntimeError(f"Ruckig online update returned {result.name}")
        self._out.pass_to_input(self._inp)
        return np.array(self._out.new_position), np.array(self._out.new_velocity), np.array(self._out.new_acceleration)

    def _check(self, name: str, v: np.ndarray) -> None:
        a = np.asarray(v, dtype=float)
        if a.shape != (self._n,) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be {self._n} finite values, got {v!r}")
