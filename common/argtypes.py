"""argparse types shared by the command lines: a value that cannot be right is refused by argparse itself
(`error: argument --x: …`, exit 2) before anything runs."""

from __future__ import annotations

import argparse
import math


def positive_int(text: str) -> int:
    """A whole number ≥ 1 (participants, trials, jobs)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def task_list(text: str) -> str:
    """Comma-separated distinct tasks out of 1, 2, 3, normalised ("1, 3" → "1,3")."""
    tasks = [t.strip() for t in text.split(",")]
    if any(t not in ("1", "2", "3") for t in tasks) or len(set(tasks)) != len(tasks):
        raise argparse.ArgumentTypeError(f"must be distinct tasks out of 1, 2, 3, comma-separated; got {text!r}")
    return ",".join(tasks)


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds, got {text}")
    return value


def non_negative_seconds(text: str) -> float:
    """A finite duration ≥ 0 s."""
    value = _seconds(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0 s, got {text}")
    return value


def positive_seconds(text: str) -> float:
    """A finite duration > 0 s."""
    value = _seconds(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be more than 0 s, got {text}")
    return value
