"""YOLO detector: ONNX Runtime on an Ultralytics-style export.

The model takes letterboxed RGB, NCHW, /255 and returns [1, 4 + n_classes, N]: per candidate a box
(cx, cy, w, h) in input pixels and one score per class. Post-processing follows Ultralytics: best class per
candidate, score > threshold, class-aware NMS (IoU > threshold suppresses), boxes mapped back to the image.
"""

from __future__ import annotations

import ast
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

import cv2
import msgspec
import numpy as np

from services.perception.detectors.base import Detection, Detector, check_rgb_frame

PAD_VALUE = 114
# class offset for class-aware NMS, larger than any box coordinate (Ultralytics uses the same trick)
_CLASS_OFFSET = 8192.0


class YoloDetectorConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """input_size (height, width) is needed only when the model's input shape is dynamic."""

    model_path: str
    names_path: str | None = None
    conf_threshold: float = 0.25
    iou_threshold: float = 0.45
    max_detections: int = 100
    input_size: tuple[int, int] | None = None
    classes: tuple[str, ...] | None = None
    num_threads: int = 1

    def __post_init__(self) -> None:
        for name in ("conf_threshold", "iou_threshold"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.max_detections < 1 or self.num_threads < 1:
            raise ValueError("max_detections and num_threads must be >= 1")


@dataclass(frozen=True, slots=True)
class Letterbox:
    """How an image was fitted into the model input: scale r, then left/top padding in input pixels."""

    scale: float
    pad_x: int
    pad_y: int


def letterbox(image: np.ndarray, size_hw: tuple[int, int]) -> tuple[np.ndarray, Letterbox]:
    """Resizes keeping aspect ratio and pads to size_hw with grey 114, centred (Ultralytics LetterBox)."""
    h, w = image.shape[:2]
    in_h, in_w = size_hw
    r = min(in_h / h, in_w / w)
    new_w, new_h = round(w * r), round(h * r)
    dw, dh = (in_w - new_w) / 2, (in_h - new_h) / 2
    if (new_w, new_h) != (w, h):
        image = cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    top, bottom = round(dh - 0.1), round(dh + 0.1)
    left, right = round(dw - 0.1), round(dw + 0.1)
    padded = cv2.copyMakeBorder(image, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 3)
    return padded, Letterbox(scale=r, pad_x=left, pad_y=top)


def decode(output: np.ndarray, conf_threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """[1, 4 + nc, N] → boxes (k, 4) as x1 y1 x2 y2 in input pixels, scores (k,), class ids (k,)."""
    pred = output[0].T
    class_scores = pred[:, 4:]
    class_ids = np.argmax(class_scores, axis=1)
    scores = class_scores[np.arange(len(pred)), class_ids]
    keep = scores > conf_threshold
    cx, cy, w, h = pred[keep, :4].T
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    return boxes.astype(np.float64), scores[keep].astype(np.float64), class_ids[keep]


def iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one x1 y1 x2 y2 box with each of boxes (k, 4)."""
    iw = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    ih = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    inter = iw * ih
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + areas - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def nms(boxes: np.ndarray, scores: np.ndarray, class_ids: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy class-aware NMS: indices kept, best score first; IoU > threshold with a kept box suppresses."""
    shifted = boxes + class_ids[:, None] * _CLASS_OFFSET
    order = np.argsort(-scores, kind="stable")
    keep: list[int] = []
    while order.size:
        best, order = order[0], order[1:]
        keep.append(int(best))
        order = order[iou(shifted[best], shifted[order]) <= iou_threshold]
    return np.array(keep, dtype=np.int64)


def unletterbox(boxes: np.ndarray, lb: Letterbox, image_hw: tuple[int, int]) -> np.ndarray:
    """Input-pixel boxes x1 y1 x2 y2 → original-image pixels, clipped to the image."""
    out = (boxes - [lb.pad_x, lb.pad_y, lb.pad_x, lb.pad_y]) / lb.scale
    h, w = image_hw
    out[:, [0, 2]] = out[:, [0, 2]].clip(0, w)
    out[:, [1, 3]] = out[:, [1, 3]].clip(0, h)
    return out


def parse_names_metadata(text: str) -> tuple[str, ...]:
    """Ultralytics writes `names` as a Python dict literal, e.g. "{0: 'red_block', 1: 'pink_cup'}"."""
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError) as exc:
        raise ValueError(f"cannot parse ONNX 'names' metadata {text[:80]!r}: {exc}") from exc
    return _names_from(value, "ONNX 'names' metadata")


def load_class_names(path: str | Path) -> tuple[str, ...]:
    """Class names from JSON (a list, or {"0": name, ...}) or TOML (names = [...] or a [names] table)."""
    path = Path(path)
    try:
        text = path.read_text()
        value = tomllib.loads(text)["names"] if path.suffix == ".toml" else json.loads(text)
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"class-name file {path}: {exc!r}") from exc
    return _names_from(value, f"class-name file {path}")


def _names_from(value: object, where: str) -> tuple[str, ...]:
    if isinstance(value, dict):
        try:
            by_index = {int(k): v for k, v in value.items()}
        except ValueError as exc:
            raise ValueError(f"{where}: keys must be class indices, got {list(value)[:5]}") from exc
        if sorted(by_index) != list(range(len(by_index))):
            raise ValueError(f"{where}: class indices must be 0..{len(by_index) - 1}, got {sorted(by_index)}")
        value = [by_index[i] for i in range(len(by_index))]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise ValueError(f"{where}: need a non-empty list of class names or an index → name map")
    return tuple(value)


class YoloDetector(Detector):
    name = "yolo"

    def __init__(self, config: YoloDetectorConfig):
        import onnxruntime as ort  # only the YOLO path pays for loading ONNX Runtime

        self.config = config
        options = ort.SessionOptions()
        options.intra_op_num_threads = config.num_threads
        options.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(config.model_path, options, providers=["CPUExecutionProvider"])
        except Exception as exc:
            raise ValueError(f"cannot load YOLO model {config.model_path}: {exc}") from exc
        meta = self._session.get_modelmeta().custom_metadata_map
        self._names = self._resolve_names(meta)
        model_input = self._session.get_inputs()[0]
        self._input_name = model_input.name
        self._input_dtype = np.float16 if model_input.type == "tensor(float16)" else np.float32
        self._input_hw = self._resolve_input_size(model_input.shape, meta)
        self._keep_ids = self._resolve_class_filter()

    def _resolve_names(self, meta: dict[str, str]) -> tuple[str, ...]:
        if self.config.names_path is not None:
            return load_class_names(self.config.names_path)
        if "names" in meta:
            return parse_names_metadata(meta["names"])
        raise ValueError(f"YOLO model {self.config.model_path} has no 'names' metadata; set names_path")

    def _resolve_input_size(self, shape: list, meta: dict[str, str]) -> tuple[int, int]:
        if len(shape) != 4:
            raise ValueError(f"YOLO input must be NCHW, model input has shape {shape}")
        if isinstance(shape[2], int) and isinstance(shape[3], int):
            return shape[2], shape[3]
        if self.config.input_size is not None:
            return self.config.input_size
        if "imgsz" in meta:
            imgsz = ast.literal_eval(meta["imgsz"])
            h, w = (imgsz, imgsz) if isinstance(imgsz, int) else imgsz
            return int(h), int(w)
        raise ValueError(f"YOLO model input shape {shape} is dynamic; set input_size (height, width)")

    def _resolve_class_filter(self) -> np.ndarray | None:
        if self.config.classes is None:
            return None
        unknown = sorted(set(self.config.classes) - set(self._names))
        if unknown:
            raise ValueError(f"classes {unknown} are not in the model's names {list(self._names)}")
        return np.array([self._names.index(c) for c in self.config.classes])

    @property
    def class_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def input_size(self) -> tuple[int, int]:
        return self._input_hw

    def detect(self, color_rgb: np.ndarray) -> list[Detection]:
        check_rgb_frame(color_rgb)
        padded, lb = letterbox(color_rgb, self._input_hw)
        tensor = padded.transpose(2, 0, 1)[None].astype(self._input_dtype) / self._input_dtype(255.0)
        output = self._session.run(None, {self._input_name: tensor})[0]
        self._check_output(output)
        boxes, scores, class_ids = decode(output.astype(np.float32), self.config.conf_threshold)
        if self._keep_ids is not None:
            wanted = np.isin(class_ids, self._keep_ids)
            boxes, scores, class_ids = boxes[wanted], scores[wanted], class_ids[wanted]
        keep = nms(boxes, scores, class_ids, self.config.iou_threshold)[: self.config.max_detections]
        image_boxes = unletterbox(boxes[keep], lb, color_rgb.shape[:2])
        dets = [
            self._detection(box, score, class_id, color_rgb.shape[:2])
            for box, score, class_id in zip(image_boxes, scores[keep], class_ids[keep], strict=True)
            if box[2] > box[0] and box[3] > box[1]  # drop boxes wholly outside the image (padding)
        ]
        # grouped by class in name order; the stable sort keeps NMS's best-first order within a class
        order = {name: i for i, name in enumerate(self._names)}
        return sorted(dets, key=lambda d: order[d.class_name])

    def _check_output(self, output: np.ndarray) -> None:
        rows = 4 + len(self._names)
        if output.ndim != 3 or output.shape[0] != 1 or output.shape[1] != rows:
            raise ValueError(
                f"YOLO output has shape {list(output.shape)}, expected [1, {rows}, N] "
                f"(4 box rows + {len(self._names)} classes)"
            )

    def _detection(self, box: np.ndarray, score: float, class_id: int, image_hw: tuple[int, int]) -> Detection:
        x1, y1, x2, y2 = (float(v) for v in box)
        h, w = image_hw
        return Detection(
            class_name=self._names[int(class_id)],
            score=float(score),
            box=(x1, y1, x2 - x1, y2 - y1),
            centre=((x1 + x2) / 2, (y1 + y2) / 2),
            truncated=x1 <= 0 or y1 <= 0 or x2 >= w or y2 >= h,
        )
