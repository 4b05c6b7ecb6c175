"""Face pipeline benchmark on synthetic 640×480 frames, one thread: `python -m services.estimator.face.bench`.

face_fps covers the whole per-frame path (gray conversion, detection/tracking, crop, backbone); detect_ms and
backbone_ms split it; render_ms is the simulator's face renderer. The frames are rendered before timing.
"""

import json
import resource
import sys
import time

import cv2
import numpy as np

from common.images import opencv_single_thread
from models.face.paths import FER_ONNX
from services.estimator.face.encoder import FaceEncoder
from services.estimator.face.tracking import crop_face
from sim.face_render import FaceParams, render_face

N_FRAMES = 48


def _scenario(n: int) -> list[FaceParams]:
    # a smile that comes and goes while the head drifts and rolls a little
    return [
        FaceParams(
            smile=0.8 * np.sin(i / 9),
            brow_inner=-0.5 * max(0.0, np.cos(i / 13)),
            head_dx=25 * np.sin(i / 17),
            head_dy=12 * np.cos(i / 23),
            tilt_deg=4 * np.sin(i / 11),
        )
        for i in range(n)
    ]


def _mean_ms(fn, items: list, seconds: float) -> tuple[float, int]:
    done, start = 0, time.perf_counter()
    while True:
        for item in items:
            fn(item)
            done += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return 1e3 * elapsed / done, done


def run_benchmark(seconds: float = 3.0) -> dict:
    """Measure the face pipeline for about `seconds` (split over its stages), OpenCV on one thread; returns the
    numbers."""
    with opencv_single_thread():
        return _measure(seconds)


def _measure(seconds: float) -> dict:
    encoder = FaceEncoder.default(FER_ONNX)
    params = _scenario(N_FRAMES)
    rng = np.random.default_rng(0)
    render_ms, _ = _mean_ms(lambda p: render_face(p, rng=rng), params, seconds * 0.15)
    frames = [render_face(p, rng=np.random.default_rng(i)) for i, p in enumerate(params)]
    grays = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in frames]

    encoder.tracker.reset()
    detect_ms, _ = _mean_ms(encoder.tracker.update, grays, seconds * 0.25)
    encoder.tracker.reset()
    boxes = [encoder.tracker.update(g) for g in grays]
    size = encoder.backbone.input_size
    crops = [crop_face(g, box, encoder.margin, size) for g, box in zip(grays, boxes, strict=True) if box]
    backbone_ms, _ = _mean_ms(encoder.backbone.infer, crops, seconds * 0.2)

    encoder.tracker.reset()
    observed = []
    pipeline_ms, done = _mean_ms(lambda f: observed.append(encoder.observe(f) is not None), frames, seconds * 0.4)
    return {
        "face_fps": 1e3 / pipeline_ms,
        "detect_ms": detect_ms,
        "backbone_ms": backbone_ms,
        "render_ms": render_ms,
        "face_found_fraction": sum(observed) / len(observed),
        "frames": done,
        "full_detections": encoder.tracker.full_detections,
        "roi_detections": encoder.tracker.roi_detections,
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
    print(json.dumps(run_benchmark(seconds), indent=2))
