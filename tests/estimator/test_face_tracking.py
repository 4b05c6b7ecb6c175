"""Haar detection, tracking between detections, and the face crop."""

import cv2
import numpy as np
import pytest

from services.estimator.face.tracking import FaceTracker, HaarFaceDetector, TrackerConfig, crop_face, iou
from sim.face_render import FaceParams, render_face, render_no_face


def _gray(params: FaceParams, seed: int = 0) -> np.ndarray:
    return cv2.cvtColor(render_face(params, rng=np.random.default_rng(seed)), cv2.COLOR_RGB2GRAY)


def _centre(box: tuple[int, int, int, int]) -> tuple[float, float]:
    return box[0] + box[2] / 2, box[1] + box[3] / 2


def test_haar_cascade_detects_the_synthetic_face() -> None:
    boxes = HaarFaceDetector().detect(_gray(FaceParams()), min_size=64)
    assert len(boxes) == 1
    cx, cy = _centre(boxes[0])
    assert abs(cx - 320) < 25 and abs(cy - 240) < 40
    assert 250 < boxes[0][2] < 400  # the ~320 px face


def test_tracking_keeps_the_box_through_a_small_head_motion() -> None:
    tracker = FaceTracker(TrackerConfig(redetect_every=1000))
    first = tracker.update(_gray(FaceParams()))
    assert first is not None
    start = _centre(first)
    for step in range(1, 16):
        box = tracker.update(_gray(FaceParams(head_dx=3 * step, head_dy=-step, tilt_deg=step / 3), seed=step))
        assert box is not None, f"track lost at step {step}"
        cx, cy = _centre(box)
        assert abs(cx - start[0] - 3 * step) < 15 and abs(cy - start[1] + step) < 15
        assert abs(box[2] - first[2]) < 0.15 * first[2]
    assert tracker.full_detections == 1  # every later frame was found near the last box


def test_lost_track_falls_back_to_full_detection_and_recovers() -> None:
    tracker = FaceTracker()
    assert tracker.update(_gray(FaceParams())) is not None
    blank = np.full((480, 640), 55, np.uint8)
    assert tracker.update(blank) is None
    searches = tracker.full_detections
    assert tracker.update(_gray(FaceParams(head_dx=120), seed=3)) is not None
    assert tracker.full_detections == searches + 1
    assert abs(_centre(tracker.update(_gray(FaceParams(head_dx=120))))[0] - 440) < 25


def test_tracker_reports_none_when_there_is_no_face() -> None:
    assert FaceTracker().update(np.zeros((480, 640), np.uint8)) is None


def test_smoothing_damps_a_one_frame_jitter() -> None:
    tracker = FaceTracker(TrackerConfig(smoothing=0.5, redetect_every=1000))
    a = tracker.update(_gray(FaceParams()))
    b = tracker.update(_gray(FaceParams(head_dx=10), seed=1))
    assert 0 < _centre(b)[0] - _centre(a)[0] < 10


def _drifting_smiling_faces(n: int) -> list[np.ndarray]:
    params = [
        FaceParams(
            smile=0.8 * np.sin(i / 5),
            head_dx=30 * np.sin(i / 9),
            head_dy=12 * np.cos(i / 11),
            tilt_deg=3 * np.sin(i / 7),
        )
        for i in range(n)
    ]
    return [_gray(p, seed=i) for i, p in enumerate(params)]


def test_template_following_between_cascade_runs_stays_on_the_cascades_box() -> None:
    frames = _drifting_smiling_faces(40)
    every = FaceTracker(TrackerConfig(haar_every=1))
    followed = FaceTracker(TrackerConfig(haar_every=3))
    reference = [every.update(f) for f in frames]
    boxes = [followed.update(f) for f in frames]
    assert every.template_follows == 0
    assert followed.template_follows >= len(frames) // 2  # two frames in three, less a weak match now and then
    assert followed.roi_detections < every.roi_detections / 2
    for i, (a, b) in enumerate(zip(reference, boxes, strict=True)):
        assert a is not None and b is not None, f"frame {i} lost"
        assert iou(a, b) > 0.85, f"frame {i}: followed {b}, cascade {a}"


def test_a_face_that_leaves_between_cascade_runs_is_lost_at_once() -> None:
    tracker = FaceTracker(TrackerConfig(haar_every=5))
    assert tracker.update(_gray(FaceParams())) is not None
    assert tracker.update(_gray(FaceParams(head_dx=4), seed=1)) is not None
    assert tracker.template_follows == 1
    empty = cv2.cvtColor(render_no_face(rng=np.random.default_rng(2)), cv2.COLOR_RGB2GRAY)
    assert tracker.update(empty) is None  # the template's weak match hands the frame to the cascade, which finds none
    assert tracker.update(np.full((480, 640), 55, np.uint8)) is None
    assert tracker.template_follows == 1


@pytest.mark.parametrize(
    "field, value",
    [("haar_every", 0), ("template_px", 4), ("search_margin", 0.0), ("min_match", 1.5)],
)
def test_tracker_config_refuses_settings_out_of_range(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        TrackerConfig(**{field: value})


def test_crop_face_is_square_with_margin_and_repeats_edges_outside_the_frame() -> None:
    image = np.arange(100 * 100, dtype=np.uint32).reshape(100, 100).astype(np.uint8)
    inside = crop_face(image, (40, 40, 20, 20), margin=0.5, size=40)
    np.testing.assert_array_equal(inside, image[30:70, 30:70])
    outside = crop_face(image, (-10, -10, 20, 20), margin=0.0, size=20)
    assert outside.shape == (20, 20)
    np.testing.assert_array_equal(outside[:10, :10], np.full((10, 10), image[0, 0]))
    np.testing.assert_array_equal(outside[10:, 10:], image[:10, :10])


def test_iou_of_boxes() -> None:
    assert iou((0, 0, 10, 10), (0, 0, 10, 10)) == 1.0
    assert iou((0, 0, 10, 10), (5, 0, 10, 10)) == 50 / 150
    assert iou((0, 0, 10, 10), (20, 20, 5, 5)) == 0.0
