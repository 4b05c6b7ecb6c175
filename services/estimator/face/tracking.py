"""Haar face detection with tracking between detections, and the square face crop the backbones take.

A full-frame detection (on a downscaled copy) runs every `redetect_every` frames or when the track is lost;
in between, the cascade searches only near the last box (a small ROI, itself scaled so the face is ~40 px),
which is several times cheaper, and only every `haar_every` frames: on the frames between, the face is
followed by normalised cross-correlation with the grey face of the last cascade detection (a 32 px template in
a window around the last box, a tenth of the ROI cascade's cost). A weak match (the face turned, covered or
gone) hands the frame back to the cascade, so the template never drifts: it is taken from cascade detections
only. The box is smoothed so that the crop does not jitter frame to frame.
"""

from dataclasses import dataclass

import cv2
import numpy as np

HAAR_FRONTAL = cv2.data.haarcascades + "haarcascade_frontalface_default.xml"

Box = tuple[int, int, int, int]  # x, y, w, h in frame pixels


@dataclass(frozen=True)
class TrackerConfig:
    """Detection and tracking settings (sizes in frame pixels)."""

    redetect_every: int = 90  # a full-frame search (another face, a wrong track) every 9 s at 10 Hz
    detect_width: int = 320
    min_face: int = 64
    roi_scale: float = 1.3
    # a face this small puts most ROI scales below a factor of 2 over the cascade's 24 px window, where OpenCV
    # slides the window by 2 px instead of 1: a quarter of the windows, at the same box size on average
    roi_face_px: int = 40
    smoothing: float = 0.6
    scale_factor: float = 1.1
    min_neighbors: int = 5
    roi_min_neighbors: int = 3  # near the last box a weaker vote suffices: fewer spurious track losses
    haar_every: int = 3  # the cascade runs on every third frame; 1 = on every frame (no template following)
    template_px: int = 32  # the followed template's side (the face box scaled to it)
    search_margin: float = 0.25  # of the box side, around the last box: where the template is searched
    min_match: float = 0.7  # normalised cross-correlation below which the cascade takes the frame

    def __post_init__(self) -> None:
        if self.haar_every < 1:
            raise ValueError(f"haar_every must be >= 1 (1: the cascade on every frame), got {self.haar_every}")
        if not 8 <= self.template_px <= 128:
            raise ValueError(f"template_px must be in [8, 128], got {self.template_px}")
        if not 0.0 < self.search_margin <= 1.0:
            raise ValueError(f"search_margin must be in (0, 1] of the box side, got {self.search_margin}")
        if not -1.0 <= self.min_match <= 1.0:
            raise ValueError(f"min_match must be a correlation in [-1, 1], got {self.min_match}")


class HaarFaceDetector:
    """OpenCV's frontal-face Haar cascade on grayscale images."""

    def __init__(self, cascade_path: str = HAAR_FRONTAL, scale_factor: float = 1.1, min_neighbors: int = 5) -> None:
        self._cascade = cv2.CascadeClassifier(cascade_path)
        if self._cascade.empty():
            raise FileNotFoundError(f"Haar cascade {cascade_path!r} not loadable (opencv-python-headless 4.x ships it)")
        self._scale_factor = scale_factor
        self._min_neighbors = min_neighbors

    def detect(self, gray: np.ndarray, min_size: int, max_size: int = 0, min_neighbors: int | None = None) -> list[Box]:
        """Face boxes in `gray` no smaller than `min_size` (and no larger than `max_size` when set)."""
        found = self._cascade.detectMultiScale(
            gray,
            scaleFactor=self._scale_factor,
            minNeighbors=self._min_neighbors if min_neighbors is None else min_neighbors,
            minSize=(min_size, min_size),
            maxSize=(max_size, max_size) if max_size else (0, 0),
        )
        return [tuple(int(v) for v in box) for box in found]


def iou(a: Box, b: Box) -> float:
    """Intersection over union of two boxes."""
    ix = max(0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / float(a[2] * a[3] + b[2] * b[3] - inter) if inter else 0.0


class FaceTracker:
    """Keeps one face box across frames: detect, then track near the last box."""

    def __init__(self, config: TrackerConfig = TrackerConfig(), detector: HaarFaceDetector | None = None) -> None:
        self.config = config
        self._detector = detector or HaarFaceDetector(HAAR_FRONTAL, config.scale_factor, config.min_neighbors)
        self._box: np.ndarray | None = None  # smoothed x, y, w, h as floats
        self._since_full = 0
        self._since_haar = 0
        self._template: tuple[np.ndarray, float] | None = None  # (grey face at template_px, its scale)
        self.full_detections = 0
        self.roi_detections = 0
        self.template_follows = 0

    def reset(self) -> None:
        """Forget the track (the next frame runs a full detection)."""
        self._box = None
        self._template = None

    def update(self, gray: np.ndarray) -> Box | None:
        """The face box in this grayscale frame, or None when no face is found."""
        self._since_full += 1
        self._since_haar += 1
        cascade = True
        if self._box is None or self._since_full >= self.config.redetect_every:
            found = self._detect_full(gray)
        elif self._since_haar < self.config.haar_every and (found := self._follow(gray)) is not None:
            cascade = False
        else:
            # a miss near the last box means the track is lost: fall back to a full-frame search
            found = self._detect_near(gray) or self._detect_full(gray)
        if found is None:
            self.reset()
            return None
        self._box = self._smooth(found)
        if cascade:
            self._since_haar = 0
            self._template = self._take_template(gray) if self.config.haar_every > 1 else None
        x, y, w, h = np.rint(self._box).astype(int)
        return int(x), int(y), int(w), int(h)

    def _take_template(self, gray: np.ndarray) -> tuple[np.ndarray, float] | None:
        x, y, w, h = np.rint(self._box).astype(int)
        x0, y0, x1, y1 = max(0, x), max(0, y), min(gray.shape[1], x + w), min(gray.shape[0], y + h)
        if x1 - x0 < w or y1 - y0 < h or w < 16:
            return None  # a face cut by the frame's edge: the cascade follows it instead
        scale = self.config.template_px / w
        face = cv2.resize(gray[y0:y1, x0:x1], (self.config.template_px, round(h * scale)), interpolation=cv2.INTER_AREA)
        return face, scale

    def _follow(self, gray: np.ndarray) -> Box | None:
        """The last box moved to where the template correlates best, or None on a weak match."""
        if self._template is None:
            return None
        template, scale = self._template
        x, y, w, h = self._box
        pad = self.config.search_margin * max(w, h)
        x0, y0 = max(0, int(x - pad)), max(0, int(y - pad))
        x1, y1 = min(gray.shape[1], int(x + w + pad) + 1), min(gray.shape[0], int(y + h + pad) + 1)
        size = (round((x1 - x0) * scale), round((y1 - y0) * scale))
        if size[0] <= template.shape[1] or size[1] <= template.shape[0]:
            return None
        window = cv2.resize(gray[y0:y1, x0:x1], size, interpolation=cv2.INTER_AREA)
        if float(window.std()) < 2.0:
            return None  # a flat image (a covered lens) correlates with nothing
        score = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED)
        _, best, _, (bx, by) = cv2.minMaxLoc(score)
        if not best >= self.config.min_match:
            return None
        self.template_follows += 1
        # the window's own scale per axis (its size was rounded to whole pixels) maps the match back
        return round(x0 + bx * (x1 - x0) / size[0]), round(y0 + by * (y1 - y0) / size[1]), round(w), round(h)

    def _pick(self, boxes: list[Box]) -> Box | None:
        if not boxes:
            return None
        if self._box is not None:
            last = tuple(self._box)
            return max(boxes, key=lambda b: (iou(b, last), b[2] * b[3]))
        return max(boxes, key=lambda b: b[2] * b[3])

    def _detect_full(self, gray: np.ndarray) -> Box | None:
        self._since_full = 0
        self.full_detections += 1
        scale = min(1.0, self.config.detect_width / gray.shape[1])
        small = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else gray
        boxes = self._detector.detect(small, max(24, round(self.config.min_face * scale)))
        return self._pick([_rescale(b, 1.0 / scale, 0, 0) for b in boxes])

    def _detect_near(self, gray: np.ndarray) -> Box | None:
        self.roi_detections += 1
        x, y, w, h = self._box
        side = self.config.roi_scale * max(w, h)
        cx, cy = x + w / 2, y + h / 2
        x0, y0 = max(0, int(cx - side / 2)), max(0, int(cy - side / 2))
        x1, y1 = min(gray.shape[1], int(cx + side / 2)), min(gray.shape[0], int(cy + side / 2))
        if x1 - x0 < 24 or y1 - y0 < 24:
            return None
        scale = min(1.0, self.config.roi_face_px / max(w, h))
        roi = cv2.resize(gray[y0:y1, x0:x1], None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        face = max(w, h) * scale
        min_size, max_size = max(20, int(face * 0.75)), int(face * 1.35) + 1
        boxes = self._detector.detect(roi, min_size, max_size, self.config.roi_min_neighbors)
        return self._pick([_rescale(b, 1.0 / scale, x0, y0) for b in boxes])

    def _smooth(self, found: Box) -> np.ndarray:
        box = np.asarray(found, np.float64)
        if self._box is None or iou(found, tuple(self._box)) < 0.3:
            return box  # a new face or a jump: no point averaging with the old box
        a = self.config.smoothing
        return a * box + (1 - a) * self._box


def _rescale(box: Box, factor: float, dx: int, dy: int) -> Box:
    x, y, w, h = box
    return round(x * factor) + dx, round(y * factor) + dy, round(w * factor), round(h * factor)


def crop_face(image: np.ndarray, box: Box, margin: float, size: int) -> np.ndarray:
    """The square region around `box` grown by `margin` of its side on each side, resized to size×size;
    parts outside the frame repeat the edge pixels."""
    x, y, w, h = box
    side = max(w, h) * (1 + 2 * margin)
    x0, y0 = round(x + w / 2 - side / 2), round(y + h / 2 - side / 2)
    x1, y1 = x0 + round(side), y0 + round(side)
    height, width = image.shape[:2]
    region = image[max(y0, 0) : min(y1, height), max(x0, 0) : min(x1, width)]
    pads = (max(-y0, 0), max(y1 - height, 0), max(-x0, 0), max(x1 - width, 0))
    if any(pads):
        region = cv2.copyMakeBorder(region, *pads, cv2.BORDER_REPLICATE)
    return cv2.resize(region, (size, size), interpolation=cv2.INTER_LINEAR)
