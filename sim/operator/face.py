"""The latent state's drive of the face camera: sim/face_render.py's FaceParams, per operator.

A state moves the face away from neutral by its offsets (smile, brow lowering, inner-brow raise or knit, eyelid
openness, gaze, head drop) and sets its blink rate, gaze-fixation spread, saccade rate and head sway. The
operator's expressiveness scales all of that (0: every state shows as neutral). Two mismatch traits decouple
face from state, as the paper observes: some operators smile while frustrated or stressed, some knit their
brows while focused. `expression` is the held expression; `FaceDriver` adds the lag of facial muscles, blinks,
gaze saccades and head sway, one frame at a time.
"""

from __future__ import annotations

import math

import numpy as np

from sim.face_render import FaceParams
from sim.operator.config import FaceConfig, FaceOffset
from sim.operator.traits import OperatorTraits

_EXPRESSION = ("smile", "brow_lower", "brow_inner", "eye_open", "gaze_y", "head_dy")
_MOTION = ("blink_per_min", "gaze_jitter", "saccade_per_s", "head_sway_px", "tilt_sway_deg")
_CONFUSED = ("frustrated", "stressed")
BLINK_EYE_OPEN = 0.02


def _offsets(state: str, traits: OperatorTraits, config: FaceConfig) -> np.ndarray:
    parts: list[FaceOffset] = [config.state[state]]
    if traits.smile_when_confused and state in _CONFUSED:
        parts.append(config.smile_when_confused)
    if traits.frown_when_focused and state == "focused":
        parts.append(config.frown_when_focused)
    return np.array([sum(getattr(p, name) for p in parts) for name in _EXPRESSION])


def _held(offsets: np.ndarray, expressiveness: float, neutral_eye_open: float) -> np.ndarray:
    smile, brow_lower, brow_inner, eye_open, gaze_y, head_dy = expressiveness * offsets
    return np.array(
        [
            min(max(smile, -1.0), 1.0),
            min(max(brow_lower, 0.0), 1.0),
            min(max(brow_inner, -1.0), 1.0),
            min(max(neutral_eye_open + eye_open, 0.0), 1.0),
            min(max(gaze_y, -1.0), 1.0),
            head_dy,
        ]
    )


def expression(state: str, traits: OperatorTraits, config: FaceConfig) -> FaceParams:
    """The expression held in `state` (no blink, gaze straight ahead, head still). The operator's
    expressiveness is applied here, so the render's own `expressiveness` stays 1."""
    if state not in config.state:
        raise ValueError(f"unknown affect state {state!r}; the states are {sorted(config.state)}")
    smile, brow_lower, brow_inner, eye_open, gaze_y, head_dy = _held(
        _offsets(state, traits, config), traits.expressiveness, config.neutral_eye_open
    )
    return FaceParams(smile, brow_lower, brow_inner, eye_open, 0.0, gaze_y, 0.0, head_dy, 0.0, 1.0)


class FaceDriver:
    """One operator's face over time; `step` once per face-camera frame.

    The random draws per step do not depend on the state, so an operator with expressiveness 0 shows exactly
    the same face sequence in every state.
    """

    def __init__(self, traits: OperatorTraits, config: FaceConfig, rng: np.random.Generator) -> None:
        self._config = config
        self._rng = rng
        e = traits.expressiveness
        neutral = np.array([getattr(config.state["neutral"], m) for m in _MOTION])
        self._held = {s: _held(_offsets(s, traits, config), e, config.neutral_eye_open) for s in config.state}
        self._motion = {
            s: neutral + e * (np.array([getattr(spec, m) for m in _MOTION]) - neutral)
            for s, spec in config.state.items()
        }
        self._face = self._held["neutral"].copy()
        self._fixation = np.zeros(2)
        self._head = np.zeros(3)  # dx px, dy px (about the held drop), tilt deg
        self._blink_left_s = 0.0

    def step(self, dt_s: float, state: str) -> FaceParams:
        """The face `dt_s` after the previous frame, in latent `state`."""
        if state not in self._held:
            raise ValueError(f"unknown affect state {state!r}; the states are {sorted(self._held)}")
        c = self._config
        blink_per_min, jitter, saccade_per_s, sway_px, tilt_deg = self._motion[state]
        u = self._rng.random(2)
        z = self._rng.standard_normal(5)
        self._face += (1.0 - math.exp(-dt_s / c.expression_tau_s)) * (self._held[state] - self._face)
        if self._blink_left_s <= 0.0 and u[0] < blink_per_min / 60.0 * dt_s:
            self._blink_left_s = c.blink_s
        blinking = self._blink_left_s > 0.0
        self._blink_left_s -= dt_s
        if u[1] < saccade_per_s * dt_s:
            self._fixation = jitter * z[:2]  # saccades are fast enough to be a jump at camera rate
        rho = math.exp(-dt_s / c.head_tau_s)
        self._head = rho * self._head + math.sqrt(1.0 - rho * rho) * np.array([sway_px, sway_px, tilt_deg]) * z[2:]
        smile, brow_lower, brow_inner, eye_open, gaze_y, head_dy = self._face
        return FaceParams(
            smile=float(smile),
            brow_lower=float(brow_lower),
            brow_inner=float(brow_inner),
            eye_open=BLINK_EYE_OPEN if blinking else float(eye_open),
            gaze_x=float(np.clip(self._fixation[0], -1.0, 1.0)),
            gaze_y=float(np.clip(gaze_y + self._fixation[1], -1.0, 1.0)),
            head_dx=float(self._head[0]),
            head_dy=float(head_dy + self._head[1]),
            tilt_deg=float(self._head[2]),
            expressiveness=1.0,
        )
