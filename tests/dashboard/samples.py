"""Message builders for the dashboard tests: estimates, episode transitions, display messages, camera frames."""

from __future__ import annotations

import numpy as np

from common.images import encode_rgbd
from common.labels import AFFECT_STATES, CATEGORY_OF
from common.messages import (
    AffectEstimate,
    AssistEvent,
    CameraIntrinsics,
    DisplayMessage,
    ModalityAvailability,
    RgbdFrame,
    TaskEvent,
)

S = 1_000_000_000
T0 = 1_750_000_000 * S  # event time of the tests' session: a fixed epoch after the virtual clock's start


def estimate(t_ns: int, p_adverse: float, *, available: bool = True, face: bool = True) -> AffectEstimate:
    """An estimate whose adverse mass is `p_adverse`, split over the four adverse states; the rest is focused."""
    p = dict.fromkeys(AFFECT_STATES, 0.0)
    p["focused"] = 1.0 - p_adverse
    for s in ("fatigued", "frustrated", "stressed", "sad"):
        p[s] = p_adverse / 4
    states = [p[s] for s in AFFECT_STATES]
    cats = [0.0, 1.0 - p_adverse, p_adverse]
    state = max(AFFECT_STATES, key=p.__getitem__)
    reasons = {} if face else {"face": "no face in view"}
    return AffectEstimate(
        t_ns=t_ns,
        operator="P01",
        p_states=states,
        r_categories=cats,
        p_adverse=p_adverse,
        state=state,
        category=CATEGORY_OF[state],
        availability=ModalityAvailability(
            face=face, physio=True, motion_left=True, motion_right=False, reasons={**reasons, "motion_right": "lost"}
        ),
        available=available,
        model_id="fusion-test",
    )


def episode(
    t_ns: int,
    episode_id: str,
    state: str,
    reason: str,
    pair: str = "left",
    source: str = "coordinator",
    trigger_t_ns: int = 0,
) -> AssistEvent:
    return AssistEvent(
        t_ns=t_ns,
        episode_id=episode_id,
        pair=pair,
        state=state,  # type: ignore[arg-type]
        reason=reason,
        source=source,
        object_name="red_block",
        policy="affect",
        p_adverse=0.8,
        trigger_t_ns=trigger_t_ns or t_ns,
    )


def display(t_ns: int, episode_id: str, level: str, text: str, pair: str = "left") -> DisplayMessage:
    return DisplayMessage(t_ns=t_ns, level=level, text=text, pair=pair, episode_id=episode_id, cue="vibrate")  # type: ignore[arg-type]


def task(t_ns: int, kind: str, **fields: object) -> TaskEvent:
    return TaskEvent(t_ns=t_ns, participant="P01", group="C", task=2, trial=1, kind=kind, **fields)  # type: ignore[arg-type]


def camera_frame(t_ns: int, seq: int, width: int = 320, height: int = 240, camera_id: str = "overhead") -> RgbdFrame:
    """A colour gradient with a moving red square, so consecutive frames differ."""
    rgb = np.zeros((height, width, 3), np.uint8)
    rgb[..., 1] = np.linspace(40, 160, width, dtype=np.uint8)[None, :]
    rgb[..., 2] = np.linspace(60, 200, height, dtype=np.uint8)[:, None]
    x = (seq * 7) % (width - 40)
    rgb[100:140, x : x + 40] = (220, 30, 30)
    depth = np.full((height, width), 800, np.uint16)
    intr = CameraIntrinsics(width=width, height=height, fx=300.0, fy=300.0, ppx=width / 2, ppy=height / 2)
    return encode_rgbd(t_ns, camera_id, rgb, depth, 0.001, intr, seq=seq)
