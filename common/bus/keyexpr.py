"""Key-expression matching for the in-process bus (Zenoh semantics for `*` and `**` chunks)."""

from __future__ import annotations

import functools


@functools.lru_cache(maxsize=4096)
def _chunks(expr: str) -> tuple[str, ...]:
    if not expr or expr.startswith("/") or expr.endswith("/") or "//" in expr:
        raise ValueError(f"invalid key expression {expr!r}")
    return tuple(expr.split("/"))


def _chunk_match(a: str, b: str) -> bool:
    return a == b or a == "*" or b == "*"


@functools.lru_cache(maxsize=65536)
def intersects(a: str, b: str) -> bool:
    """True when some key matches both expressions (`*` = one chunk, `**` = zero or more chunks)."""
    return _intersect(_chunks(a), _chunks(b))


def _intersect(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    if not a or not b:
        rest = a or b
        return all(c == "**" for c in rest)
    if a[0] == "**":
        return _intersect(a[1:], b) or _intersect(a, b[1:])
    if b[0] == "**":
        return _intersect(a, b[1:]) or _intersect(a[1:], b)
    return _chunk_match(a[0], b[0]) and _intersect(a[1:], b[1:])
