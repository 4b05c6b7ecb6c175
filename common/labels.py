"""The paper's label orders: seven affect states and the three operational categories they map to."""

from __future__ import annotations

AFFECT_STATES: tuple[str, ...] = ("neutral", "focused", "happy", "fatigued", "frustrated", "stressed", "sad")
AFFECT_CATEGORIES: tuple[str, ...] = ("neutral", "productive", "adverse")
ADVERSE_STATES: tuple[str, ...] = ("fatigued", "frustrated", "stressed", "sad")
PRODUCTIVE_STATES: tuple[str, ...] = ("focused", "happy")

CATEGORY_OF: dict[str, str] = {
    "neutral": "neutral",
    "focused": "productive",
    "happy": "productive",
    "fatigued": "adverse",
    "frustrated": "adverse",
    "stressed": "adverse",
    "sad": "adverse",
}

PAIRS: tuple[str, ...] = ("left", "right")
SIDES: tuple[str, ...] = ("left", "right")
GROUPS: tuple[str, ...] = ("A", "B", "C")  # manual, geometry-driven, affect-aware


def category_of(state: str) -> str:
    try:
        return CATEGORY_OF[state]
    except KeyError:
        raise ValueError(f"unknown affect state {state!r}; the states are {', '.join(AFFECT_STATES)}") from None
