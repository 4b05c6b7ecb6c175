"""Synthetic face camera frames whose expression follows the simulated operator's parameters.

A shaded grey oval on a darker background with dark eye sockets and pupils, brows, a nose line and a mouth
curve, lightly blurred (REFERENCE.md §Face models). OpenCV's Haar cascade finds it and the fer mini-Xception
reads its expression, so affect reaches the estimator through real pixels. The geometry is for a 640×480 frame;
a frame of another size shows the same face scaled to its width. The static parts (background, shaded oval,
sockets) are cached; a 640×480 frame costs about a millisecond, a 320×240 one a quarter of that.
"""

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

BACKGROUND = 55
REFERENCE_WIDTH = 640  # the frame width the pixel geometry below is for
FACE_AXES = (125, 160)  # half-width, half-height in px: a ~320 px face
PATCH = 400  # square canvas the face is drawn on before it is tilted and placed
NOISE_PAD = 64
# feature positions relative to the patch centre (px, y down); tuned so that the fer mini-Xception reads the
# expressions as REFERENCE.md describes (flat mouth ≈ not happy, full smile ≈ 0.9, knitted brows → angry)
EYE_DX, EYE_Y = 50, -35
BROW_Y = -74
MOUTH_Y = 84
_MOUTH_U = np.linspace(-1.0, 1.0, 21)


@dataclass(frozen=True)
class FaceParams:
    """Expression and pose. Ranges: smile −1 (frown) … 1 (full smile); brow_lower 0 … 1 (whole brows down);
    brow_inner −1 (inner ends lowered, knitted: anger/distress) … 1 (inner ends raised: sadness/worry);
    eye_open 0 (closed) … 1; gaze_x/gaze_y −1 … 1 (right/down positive); head_dx/head_dy offset of the face
    centre in px; tilt_deg in-plane head roll; expressiveness scales smile and brows (per-operator trait)."""

    smile: float = 0.0
    brow_lower: float = 0.0
    brow_inner: float = 0.0
    eye_open: float = 0.85
    gaze_x: float = 0.0
    gaze_y: float = 0.0
    head_dx: float = 0.0
    head_dy: float = 0.0
    tilt_deg: float = 0.0
    expressiveness: float = 1.0


def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


@lru_cache(maxsize=1)
def _base_patch() -> np.ndarray:
    """The expressionless face: a radially shaded oval on background grey, with darker eye sockets."""
    c = PATCH // 2
    yy, xx = np.mgrid[0:PATCH, 0:PATCH].astype(np.float32)
    r = np.sqrt(((xx - c) / FACE_AXES[0]) ** 2 + ((yy - c + 10) / FACE_AXES[1]) ** 2)
    shade = 188 - 50 * r**2
    patch = np.where(r <= 1.0, shade, BACKGROUND).astype(np.uint8)
    for side in (-1, 1):
        cv2.ellipse(patch, (c + side * EYE_DX, c + EYE_Y), (36, 22), 0, 0, 360, 125, -1, cv2.LINE_AA)
    return patch


@lru_cache(maxsize=4)
def _background(size: tuple[int, int]) -> np.ndarray:
    width, height = size
    return np.full((height, width), BACKGROUND, np.uint8)


@lru_cache(maxsize=4)
def _noise(size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A fixed sensor-noise field (split into + and − parts for saturating uint8 adds), larger than the frame
    so that a random window of it changes per frame without drawing fresh noise."""
    width, height = size
    field = np.random.default_rng(12345).normal(0.0, 3.0, (height + NOISE_PAD, width + NOISE_PAD))
    field = np.clip(np.rint(field), -40, 40)
    return np.maximum(field, 0).astype(np.uint8), np.maximum(-field, 0).astype(np.uint8)


def _draw_eyes(patch: np.ndarray, p: FaceParams) -> None:
    c = PATCH // 2
    open_ = _clip(p.eye_open, 0.0, 1.0)
    gx, gy = _clip(p.gaze_x, -1, 1), _clip(p.gaze_y, -1, 1)
    for side in (-1, 1):
        ex, ey = c + side * EYE_DX, c + EYE_Y
        if open_ < 0.08:
            cv2.line(patch, (ex - 26, ey), (ex + 26, ey), 40, 3, cv2.LINE_AA)
            continue
        h = max(2, round(14 * open_))
        cv2.ellipse(patch, (ex, ey), (26, h), 0, 0, 360, 60, -1, cv2.LINE_AA)
        # the pupil is squashed by the lids rather than clipped: cheap, and reads the same at 64 px
        px, py = ex + round(13 * gx), ey + round(0.4 * h * gy)
        cv2.ellipse(patch, (px, py), (9, min(9, h)), 0, 0, 360, 25, -1, cv2.LINE_AA)


def _draw_brows(patch: np.ndarray, p: FaceParams) -> None:
    c = PATCH // 2
    k = p.expressiveness
    lower = 22 * _clip(k * p.brow_lower, 0, 1.5)
    inner = _clip(k * p.brow_inner, -1.5, 1.5)
    # raising lifts the inner ends (AU1, sadness); lowering knits them down towards the eyes (AU4, anger)
    inner_dy = -16 * inner if inner > 0 else -28 * inner
    inner_dx = 4 * min(inner, 0)
    for side in (-1, 1):
        outer = (c + side * 88, c + BROW_Y + 6 + lower)
        mid = (c + side * 55, c + BROW_Y - 2 + lower + 0.4 * inner_dy)
        inn = (c + side * (22 + inner_dx), c + BROW_Y + 4 + lower + inner_dy)
        pts = np.array([inn, mid, outer], np.float32).round().astype(np.int32)
        cv2.polylines(patch, [pts], False, 60, 5, cv2.LINE_AA)
    if inner < 0:
        # vertical creases between knitted brows
        depth = min(-inner, 1.0)
        for dx in (-7, 7):
            top = c + BROW_Y + 8
            cv2.line(patch, (c + dx, top), (c + dx, top + round(18 * depth)), round(150 - 50 * depth), 2, cv2.LINE_AA)


def _draw_nose(patch: np.ndarray) -> None:
    c = PATCH // 2
    pts = np.array([(c - 2, c - 25), (c - 8, c + 30), (c - 16, c + 38), (c + 10, c + 40)], np.int32)
    cv2.polylines(patch, [pts], False, 95, 3, cv2.LINE_AA)


def _draw_mouth(patch: np.ndarray, p: FaceParams) -> None:
    c = PATCH // 2
    s = _clip(p.expressiveness * p.smile, -1.5, 1.5)
    half_width = 44 + 10 * max(s, 0)
    # a parabola: the corners rise and the centre drops as the smile grows (inverted for a frown)
    y = c + MOUTH_Y + 12 * s - 34 * s * _MOUTH_U**2
    pts = np.stack([c + half_width * _MOUTH_U, y], axis=1).round().astype(np.int32)
    cv2.polylines(patch, [pts], False, 40, 7, cv2.LINE_AA)


def _place(frame: np.ndarray, patch: np.ndarray, cx: float, cy: float) -> None:
    h, w = frame.shape
    n = patch.shape[0]
    x0, y0 = round(cx) - n // 2, round(cy) - n // 2
    fx0, fy0 = max(x0, 0), max(y0, 0)
    fx1, fy1 = min(x0 + n, w), min(y0 + n, h)
    if fx0 < fx1 and fy0 < fy1:
        frame[fy0:fy1, fx0:fx1] = patch[fy0 - y0 : fy1 - y0, fx0 - x0 : fx1 - x0]


def render_face(
    params: FaceParams,
    size: tuple[int, int] = (640, 480),
    rng: np.random.Generator | None = None,
    *,
    gray: bool = False,
) -> np.ndarray:
    """An (H, W, 3) uint8 RGB frame of the synthetic face, or with `gray` its (H, W) grey (the face is grey: the
    same pixels); `size` is (width, height), the face and head offsets scale with the width (from 640 px).
    With `rng`, mild sensor noise is added (deterministic for a given seed); without it the frame is a pure
    function of `params`."""
    width, height = size
    scale = width / REFERENCE_WIDTH
    patch = _base_patch().copy()
    _draw_brows(patch, params)
    _draw_eyes(patch, params)
    _draw_nose(patch)
    _draw_mouth(patch, params)
    if scale != 1.0:  # drawn at full size, so that line widths and anti-aliasing scale too
        n = max(1, round(PATCH * scale))
        patch = cv2.resize(patch, (n, n), interpolation=cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR)
    patch = cv2.GaussianBlur(patch, (5, 5), 1.2 * scale)
    if params.tilt_deg:
        n = patch.shape[0]
        rot = cv2.getRotationMatrix2D((n / 2, n / 2), -params.tilt_deg, 1.0)
        patch = cv2.warpAffine(patch, rot, (n, n), flags=cv2.INTER_LINEAR, borderValue=BACKGROUND)
    frame = _background((width, height)).copy()
    _place(frame, patch, width / 2 + scale * params.head_dx, height / 2 + scale * params.head_dy)
    return _sensed(frame, rng, gray)


def render_no_face(
    size: tuple[int, int] = (640, 480), rng: np.random.Generator | None = None, *, gray: bool = False
) -> np.ndarray:
    """A frame of the face camera with nobody in view (the operator turned away or left): its background and,
    with `rng`, the same sensor noise as `render_face`."""
    return _sensed(_background(size).copy(), rng, gray)


def _sensed(frame: np.ndarray, rng: np.random.Generator | None, gray: bool) -> np.ndarray:
    height, width = frame.shape
    if rng is not None:
        plus, minus = _noise((width, height))
        ox, oy = (int(v) for v in rng.integers(0, NOISE_PAD, size=2))
        frame = cv2.add(frame, plus[oy : oy + height, ox : ox + width])
        frame = cv2.subtract(frame, minus[oy : oy + height, ox : ox + width])
    return frame if gray else cv2.cvtColor(frame, cv2.COLOR_GRAY2RGB)
