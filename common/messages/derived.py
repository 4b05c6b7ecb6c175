"""Derived data: features, face tokens and affect estimates published by the estimator."""

from __future__ import annotations

from typing import ClassVar

import msgspec

from common.messages.base import Delivery, Message


class _FeatureVector(Message, frozen=True, kw_only=True):
    """Named feature values with an availability mask (False: not computable now, value 0)."""

    side: str
    names: list[str]
    values: list[float]
    mask: list[bool]
    normalized: bool = False


class PhysioFeatureVector(_FeatureVector, frozen=True, kw_only=True):
    """The 16 causal physiology features with their availability mask."""


class MotionFeatureVector(_FeatureVector, frozen=True, kw_only=True):
    """Per-forearm IMU features with their availability mask."""


class FaceToken(Message, frozen=True, kw_only=True):
    """Face token = [attention-pooled embedding ‖ 16-d context] (eq. face-pooling)."""

    backbone: str
    available: bool
    embedding: list[float] = msgspec.field(default_factory=list)
    context: list[float] = msgspec.field(default_factory=list)
    face_box: list[int] | None = None
    frames_in_window: int = 0


class ModalityAvailability(msgspec.Struct, frozen=True, kw_only=True):
    """Which tokens reached the fusion, and why a missing one is missing."""

    face: bool
    physio: bool
    motion_left: bool
    motion_right: bool
    reasons: dict[str, str] = msgspec.field(default_factory=dict)


class AffectEstimate(Message, frozen=True, kw_only=True):
    """The fused 7-state and 3-category distributions (eq. causal-output) and p_adverse (eq. affect-adverse).

    `available` is False when every modality is missing: the distributions are then uniform placeholders
    and must not drive assistance.
    """

    operator: str
    p_states: list[float]
    r_categories: list[float]
    p_adverse: float
    state: str
    category: str
    availability: ModalityAvailability
    available: bool
    model_id: str
    normalized: bool = False
    source_t_ns: int = 0  # newest raw sample that went into this estimate (for end-to-end latency)


class OperatorBaseline(Message, frozen=True, kw_only=True):
    """One operator's neutral-state calibration: resting means of the estimator's features (a session runner
    records it and sends it; the estimator normalises against it). `physio`/`motion` map feature name → mean
    over the baseline's observed windows (both forearms pooled); `face` is the mean face token, empty when no
    face was seen; `windows` counts the windows per modality."""

    DELIVERY: ClassVar[Delivery] = Delivery.EVENT
    SCHEMA_VERSION: ClassVar[int] = 1

    operator: str
    created: str
    duration_s: float
    backbone: str
    physio: dict[str, float]
    motion: dict[str, float]
    face: list[float]
    windows: dict[str, int]
