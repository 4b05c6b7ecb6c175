import json

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from services.perception.detectors import YoloDetector, YoloDetectorConfig, make_detector
from services.perception.detectors.yolo import letterbox, load_class_names, nms, parse_names_metadata, unletterbox

NAMES = ["red_block", "pink_cup", "test_tube"]
ROWS = 4 + len(NAMES)
# candidates (columns): box cx, cy, w, h in model-input pixels (64×64), then one score per class
CANDIDATES = [
    ((32, 32, 20, 20), (0.9, 0.0, 0.0)),  # 0: best red_block
    ((33, 32, 20, 20), (0.8, 0.0, 0.0)),  # 1: same class, IoU ≈ 0.9 with 0 → suppressed
    ((33, 32, 20, 20), (0.0, 0.7, 0.0)),  # 2: same place, other class → kept (class-aware NMS)
    ((10, 50, 8, 8), (0.0, 0.0, 0.25)),  # 3: exactly at the 0.25 threshold → dropped
    ((50, 30, 8, 8), (0.0, 0.0, 0.0)),  # 4: test_tube score = the input's R value at (0, 0), set below
    ((12, 24, 6, 6), (0.26, 0.3, 0.0)),  # 5: best class pink_cup 0.3
]
INPUT_DEPENDENT = 4


def candidate_tensors():
    const = np.zeros((1, ROWS, len(CANDIDATES)), dtype=np.float32)
    for j, (box, scores) in enumerate(CANDIDATES):
        const[0, :, j] = (*box, *scores)
    onehot = np.zeros_like(const)
    onehot[0, 4 + NAMES.index("test_tube"), INPUT_DEPENDENT] = 1.0
    return const, onehot


def build_model(path, input_shape=(1, 3, 64, 64), names=True):
    """output0 = C + M · images[0, 0, 0, 0]: fixed boxes, one score read from the top-left R input value."""
    const, onehot = candidate_tensors()
    inits = [
        numpy_helper.from_array(const, "C"),
        numpy_helper.from_array(onehot, "M"),
        numpy_helper.from_array(np.zeros(4, dtype=np.int64), "starts"),
        numpy_helper.from_array(np.ones(4, dtype=np.int64), "ends"),
        numpy_helper.from_array(np.array([1, 1, 1], dtype=np.int64), "shape3"),
    ]
    nodes = [
        helper.make_node("Slice", ["images", "starts", "ends"], ["corner"]),
        helper.make_node("Reshape", ["corner", "shape3"], ["corner3"]),
        helper.make_node("Mul", ["corner3", "M"], ["varying"]),
        helper.make_node("Add", ["varying", "C"], ["output0"]),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny_yolo",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, list(input_shape))],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, ROWS, len(CANDIDATES)])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 9
    if names:
        helper.set_model_props(model, {"names": str(dict(enumerate(NAMES))), "imgsz": "[64, 64]"})
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return str(path)


@pytest.fixture
def model_path(tmp_path):
    return build_model(tmp_path / "tiny.onnx")


def grey(h, w, rgb=(90, 90, 90)):
    image = np.empty((h, w, 3), dtype=np.uint8)
    image[:] = rgb
    return image


def summary(dets):
    return [(d.class_name, round(d.score, 3), tuple(round(v, 3) for v in d.box)) for d in dets]


def test_wide_image_decodes_thresholds_nms_and_maps_boxes_back(model_path):
    # 128×64 → scale 0.5 into 64×64, 16 px grey bars top and bottom; input (0, 0) is padding: 114/255
    dets = YoloDetector(YoloDetectorConfig(model_path=model_path)).detect(grey(64, 128))
    assert summary(dets) == [
        ("red_block", 0.9, (44.0, 12.0, 40.0, 40.0)),  # (22..42, 22..42) → x/0.5, (y − 16)/0.5
        ("pink_cup", 0.7, (46.0, 12.0, 40.0, 40.0)),
        ("pink_cup", 0.3, (18.0, 10.0, 12.0, 12.0)),
        ("test_tube", round(114 / 255, 3), (92.0, 20.0, 16.0, 16.0)),
    ]
    assert dets[0].centre == (64.0, 32.0) and dets[0].mask is None


def test_input_is_rgb_scaled_to_unit_range(model_path):
    detector = YoloDetector(YoloDetectorConfig(model_path=model_path))
    red_corner = grey(64, 64)
    red_corner[0, 0] = (200, 0, 0)
    tube = [d for d in detector.detect(red_corner) if d.class_name == "test_tube"]
    assert [round(d.score, 3) for d in tube] == [round(200 / 255, 3)]
    blue_corner = grey(64, 64)
    blue_corner[0, 0] = (0, 0, 200)
    assert not [d for d in detector.detect(blue_corner) if d.class_name == "test_tube"]


def test_confidence_threshold_is_strict_and_configurable(model_path):
    high = YoloDetector(YoloDetectorConfig(model_path=model_path, conf_threshold=0.75))
    assert [d.score for d in high.detect(grey(64, 64))] == pytest.approx([0.9])
    low = YoloDetector(YoloDetectorConfig(model_path=model_path, conf_threshold=0.2))
    assert "test_tube" in {d.class_name for d in low.detect(grey(64, 64, rgb=(0, 0, 0)))}


def test_class_filter_and_max_detections(model_path):
    only_cups = YoloDetector(YoloDetectorConfig(model_path=model_path, classes=("pink_cup",)))
    assert [d.class_name for d in only_cups.detect(grey(64, 128))] == ["pink_cup", "pink_cup"]
    top2 = YoloDetector(YoloDetectorConfig(model_path=model_path, max_detections=2))
    assert [d.score for d in top2.detect(grey(64, 128))] == pytest.approx([0.9, 0.7])


def test_names_file_overrides_and_must_match_model_outputs(tmp_path):
    path = build_model(tmp_path / "anon.onnx", names=False)
    with pytest.raises(ValueError, match="names_path"):
        YoloDetector(YoloDetectorConfig(model_path=path))
    names = tmp_path / "names.json"
    names.write_text(json.dumps({"0": "a", "1": "b", "2": "c"}))
    dets = YoloDetector(YoloDetectorConfig(model_path=path, names_path=str(names))).detect(grey(64, 64))
    assert dets[0].class_name == "a"
    names.write_text(json.dumps(["a", "b"]))
    with pytest.raises(ValueError, match=r"expected \[1, 6, N\]"):
        YoloDetector(YoloDetectorConfig(model_path=path, names_path=str(names))).detect(grey(64, 64))


def test_dynamic_input_uses_configured_size(tmp_path):
    path = build_model(tmp_path / "dyn.onnx", input_shape=("batch", 3, "height", "width"), names=False)
    names = tmp_path / "names.toml"
    names.write_text('names = ["red_block", "pink_cup", "test_tube"]\n')
    cfg = YoloDetectorConfig(model_path=path, names_path=str(names))
    with pytest.raises(ValueError, match="input_size"):
        YoloDetector(cfg)
    detector = YoloDetector(YoloDetectorConfig(model_path=path, names_path=str(names), input_size=(64, 64)))
    assert detector.input_size == (64, 64)
    assert detector.detect(grey(64, 64))[0].box == (22.0, 22.0, 20.0, 20.0)


def test_registry_builds_yolo_from_a_mapping(model_path):
    detector = make_detector("yolo", {"model_path": model_path, "iou_threshold": 0.95})
    # at IoU threshold 0.95 the two overlapping red_block candidates (IoU ≈ 0.9) both survive
    assert [d.class_name for d in detector.detect(grey(64, 64))].count("red_block") == 2


def test_unloadable_model_names_the_file(tmp_path):
    bad = tmp_path / "broken.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"broken\.onnx"):
        YoloDetector(YoloDetectorConfig(model_path=str(bad)))


def test_letterbox_pads_with_114_centred_and_unletterbox_inverts():
    image = grey(480, 640, rgb=(10, 20, 30))
    padded, lb = letterbox(image, (640, 640))
    assert padded.shape == (640, 640, 3) and (lb.scale, lb.pad_x, lb.pad_y) == (1.0, 0, 80)
    assert (padded[:80] == 114).all() and (padded[560:] == 114).all()
    assert (padded[80:560] == (10, 20, 30)).all()
    boxes = np.array([[100.0, 180.0, 200.0, 300.0]])
    np.testing.assert_allclose(unletterbox(boxes, lb, (480, 640)), [[100.0, 100.0, 200.0, 220.0]])


def test_letterbox_splits_odd_padding_like_ultralytics():
    padded, lb = letterbox(grey(97, 200, rgb=(1, 2, 3)), (64, 64))
    # 97 × 0.32 → 31 rows of image and 33 of padding: 16 above, 17 below
    assert padded.shape == (64, 64, 3)
    assert lb.scale == pytest.approx(0.32) and lb.pad_x == 0 and lb.pad_y == 16
    assert (padded[15] == 114).all() and (padded[16] == (1, 2, 3)).all()
    assert (padded[46] == (1, 2, 3)).all() and (padded[47] == 114).all()


def test_nms_suppresses_only_above_threshold_and_within_class():
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 5], [0, 0, 10, 10], [20, 20, 30, 30]], dtype=np.float64)
    scores = np.array([0.9, 0.8, 0.7, 0.6])
    classes = np.array([0, 0, 1, 0])
    # box 1 has IoU exactly 0.5 with box 0: kept at threshold 0.5, suppressed at 0.49
    assert nms(boxes, scores, classes, 0.5).tolist() == [0, 1, 2, 3]
    assert nms(boxes, scores, classes, 0.49).tolist() == [0, 2, 3]


def test_names_metadata_and_files_parse_or_fail_clearly(tmp_path):
    assert parse_names_metadata("{0: 'red_block', 1: 'pink_cup'}") == ("red_block", "pink_cup")
    with pytest.raises(ValueError, match=r"0\.\.1"):
        parse_names_metadata("{0: 'a', 2: 'b'}")
    table = tmp_path / "names.toml"
    table.write_text('[names]\n0 = "red_block"\n1 = "pink_cup"\n')
    assert load_class_names(table) == ("red_block", "pink_cup")
    with pytest.raises(ValueError, match=r"missing\.json"):
        load_class_names(tmp_path / "missing.json")
