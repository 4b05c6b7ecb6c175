"""The task-object table (`objects.toml`): colour ranges for the detector, nominal colours for the simulator."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Literal

import cv2
import msgspec
import numpy as np

DEFAULT_OBJECTS_PATH = Path(__file__).with_name("objects.toml")

Range = tuple[int, int]
RGB = tuple[int, int, int]


class ObjectClass(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One detectable object class; HSV bounds in OpenCV units (hue 0–179, S and V 0–255), inclusive."""

    name: str
    rgb: RGB
    hue: Range
    saturation: Range
    value: Range
    min_area_px: int
    max_instances: int
    shape: Literal["box", "cylinder"]
    size_m: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"object name {self.name!r} must be an identifier like 'red_block'")
        _check_range(self.name, "hue", self.hue, 179, wraps=True)
        _check_range(self.name, "saturation", self.saturation, 255)
        _check_range(self.name, "value", self.value, 255)
        if any(not 0 <= c <= 255 for c in self.rgb):
            raise ValueError(f"object {self.name!r}: rgb {self.rgb} must be 0–255 per channel")
        if self.min_area_px < 1 or self.max_instances < 1:
            raise ValueError(f"object {self.name!r}: min_area_px and max_instances must be >= 1")
        if any(not s > 0 for s in self.size_m):
            raise ValueError(f"object {self.name!r}: size_m {self.size_m} must be positive")


def _check_range(name: str, field: str, bounds: Range, top: int, wraps: bool = False) -> None:
    lo, hi = bounds
    if not (0 <= lo <= top and 0 <= hi <= top):
        raise ValueError(f"object {name!r}: {field} {list(bounds)} must lie in 0–{top}")
    if lo > hi and not wraps:
        raise ValueError(f"object {name!r}: {field} {list(bounds)} has lo > hi (only hue may wrap)")


class TableSurface(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The work surface the objects stand on; its colour must match no object class."""

    rgb: RGB


class ObjectTable(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    objects: tuple[ObjectClass, ...]
    table: TableSurface
    min_area_reference_width_px: int = 640

    @property
    def table_rgb(self) -> RGB:
        return self.table.rgb

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    def get(self, name: str) -> ObjectClass:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(f"no object class {name!r}; the table has {', '.join(self.names)}")


def hsv_mask(hsv: np.ndarray, obj: ObjectClass) -> np.ndarray:
    """uint8 mask (255 = in range) of the pixels of an OpenCV HSV image that fall in `obj`'s colour range."""
    (h_lo, h_hi), (s_lo, s_hi), (v_lo, v_hi) = obj.hue, obj.saturation, obj.value
    if h_lo <= h_hi:
        return cv2.inRange(hsv, (h_lo, s_lo, v_lo), (h_hi, s_hi, v_hi))
    # red wraps through hue 0: union of [lo, 179] and [0, hi]
    upper = cv2.inRange(hsv, (h_lo, s_lo, v_lo), (179, s_hi, v_hi))
    lower = cv2.inRange(hsv, (0, s_lo, v_lo), (h_hi, s_hi, v_hi))
    return cv2.bitwise_or(upper, lower)


def rgb_to_hsv(rgb: RGB) -> np.ndarray:
    return cv2.cvtColor(np.array([[rgb]], dtype=np.uint8), cv2.COLOR_RGB2HSV)


def _matching(table: ObjectTable, rgb: RGB) -> list[str]:
    hsv = rgb_to_hsv(rgb)
    return [o.name for o in table.objects if hsv_mask(hsv, o)[0, 0]]


def validate_table(table: ObjectTable) -> ObjectTable:
    """Refuses duplicate names, a table colour any class matches, and nominal colours that are ambiguous."""
    if table.min_area_reference_width_px < 1:
        raise ValueError(f"min_area_reference_width_px must be >= 1, got {table.min_area_reference_width_px}")
    seen = set()
    for obj in table.objects:
        if obj.name in seen:
            raise ValueError(f"object class {obj.name!r} is listed twice")
        seen.add(obj.name)
        matches = _matching(table, obj.rgb)
        if matches != [obj.name]:
            raise ValueError(f"nominal rgb {obj.rgb} of {obj.name!r} matches classes {matches}, need only itself")
    if hits := _matching(table, table.table_rgb):
        raise ValueError(f"table rgb {table.table_rgb} matches object classes {hits}; pick a neutral colour")
    return table


def load_object_table(path: str | Path | None = None) -> ObjectTable:
    """Loads and validates an object table (TOML); the packaged `objects.toml` by default."""
    path = Path(path) if path is not None else DEFAULT_OBJECTS_PATH
    try:
        raw = tomllib.loads(path.read_text())
        table = msgspec.convert(raw, ObjectTable)
    except (OSError, tomllib.TOMLDecodeError, msgspec.ValidationError) as exc:
        raise ValueError(f"object table {path}: {exc}") from exc
    try:
        return validate_table(table)
    except ValueError as exc:
        raise ValueError(f"object table {path}: {exc}") from exc
