import cv2
import msgspec
import numpy as np
import pytest

from services.perception.detectors import ColorDetector, make_detector
from services.perception.geometry import Intrinsics
from services.perception.objects import load_object_table
from services.perception.synthetic import PlacedObject, render_scene, task_scene

TABLE = load_object_table()
INTR = Intrinsics(width=640, height=480, fx=386.0, fy=386.0, ppx=320.0, ppy=240.0)


def by_class(items):
    out = {}
    for item in items:
        out.setdefault(getattr(item, "class_name", getattr(item, "name", None)), []).append(item)
    return out


def with_class(name, **changes):
    """The packaged table with one class's entry changed."""
    objects = tuple(msgspec.structs.replace(o, **changes) if o.name == name else o for o in TABLE.objects)
    return msgspec.structs.replace(TABLE, objects=objects)


def nearest(detections, centre):
    return min(detections, key=lambda d: np.hypot(d.centre[0] - centre[0], d.centre[1] - centre[1]))


def block(name, u, v, side=20.0, angle=0.0):
    return PlacedObject(name, (u, v), (side, side), 0.76, angle)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_task_object_found_with_centre_within_2_px(seed):
    scene = task_scene(TABLE, INTR)
    rgb, _ = render_scene(TABLE, scene, noise_sigma=8.0, rng=np.random.default_rng(seed))
    found = by_class(ColorDetector().detect(rgb))
    expected = by_class(scene)
    assert {k: len(v) for k, v in found.items()} == {k: len(v) for k, v in expected.items()}
    for obj in scene:
        det = nearest(found[obj.name], obj.centre_px)
        assert np.hypot(det.centre[0] - obj.centre_px[0], det.centre[1] - obj.centre_px[1]) <= 2.0, obj
        assert not det.truncated


def test_bare_table_yields_no_detections():
    rgb, _ = render_scene(TABLE, [], noise_sigma=10.0)
    assert ColorDetector().detect(rgb) == []


def test_mask_covers_object_footprint_inside_its_box():
    rgb, _ = render_scene(TABLE, [block("blue_block", 300, 200, side=30)], antialias=False)
    (det,) = ColorDetector().detect(rgb)
    x, y, w, h = (int(v) for v in det.box)
    assert det.mask.shape == rgb.shape[:2]
    assert det.mask.sum() == pytest.approx(900, rel=0.1)
    assert det.mask[y : y + h, x : x + w].sum() == det.mask.sum()


def test_red_is_found_on_both_sides_of_the_hue_wrap():
    rgb, _ = render_scene(TABLE, [], noise_sigma=0.0)
    cv2.rectangle(rgb, (100, 100), (120, 120), (200, 20, 45), -1)  # hue ≈ 176 (just below 180)
    cv2.rectangle(rgb, (300, 300), (320, 320), (200, 45, 20), -1)  # hue ≈ 4
    red = by_class(ColorDetector().detect(rgb))["red_block"]
    assert len(red) == 1  # max_instances = 1: the T1 and T3 red blocks are one class
    red = by_class(ColorDetector(table=with_class("red_block", max_instances=2)).detect(rgb))["red_block"]
    assert sorted(round(d.centre[0]) for d in red) == [110, 310]


def occlude(rgb, x0, y0, x1, y1):
    cv2.rectangle(rgb, (x0, y0), (x1, y1), (60, 60, 60), -1)  # dark grey gripper, matches no class


def test_half_occluded_object_is_found_at_centre_of_visible_part():
    rgb, _ = render_scene(TABLE, [block("green_block", 300, 240, side=24)], noise_sigma=6.0)
    occlude(rgb, 300, 200, 360, 280)  # covers the right half
    (det,) = ColorDetector().detect(rgb)
    assert det.class_name == "green_block"
    assert det.centre[0] == pytest.approx(294, abs=1.5)
    assert det.centre[1] == pytest.approx(240, abs=1.0)


def test_occluded_object_below_min_area_is_not_found():
    table = with_class("green_block", min_area_px=400)
    rgb, _ = render_scene(TABLE, [block("green_block", 300, 240, side=24)], noise_sigma=6.0)
    assert [d.class_name for d in ColorDetector(table=table).detect(rgb)] == ["green_block"]
    occlude(rgb, 300, 200, 360, 280)
    assert ColorDetector(table=table).detect(rgb) == []


@pytest.mark.parametrize(("u", "visible"), [(8.0, True), (-4.0, True), (-20.0, False)])
def test_object_leaving_the_view_is_truncated_then_lost(u, visible):
    rgb, _ = render_scene(TABLE, [block("blue_block", u, 240, side=24)], noise_sigma=6.0)
    found = ColorDetector().detect(rgb)
    if not visible:
        assert found == []
        return
    (det,) = found
    assert det.box[0] == 0.0 and det.truncated
    assert 0.0 <= det.centre[0] < max(u, 0.0) + 12


def test_max_instances_keeps_the_largest():
    tubes = [PlacedObject("test_tube", (60 + 70 * i, 100), (8 + i, 8 + i), 0.65) for i in range(8)]
    rgb, _ = render_scene(TABLE, tubes, noise_sigma=4.0)
    found = ColorDetector().detect(rgb)
    assert len(found) == 6
    assert sorted(round(d.centre[0]) for d in found) == [200, 270, 340, 410, 480, 550]
    areas = [d.mask.sum() for d in found]
    assert areas == sorted(areas, reverse=True)


def test_min_area_scales_with_resolution():
    tube = [PlacedObject("test_tube", (300, 200), (8, 8), 0.65)]  # ≈ 50 px: above 25 at 640, below 100 at 1280
    small, _ = render_scene(TABLE, tube, size_hw=(480, 640), noise_sigma=0.0)
    large, _ = render_scene(TABLE, tube, size_hw=(720, 1280), noise_sigma=0.0)
    assert len(ColorDetector().detect(small)) == 1
    assert ColorDetector().detect(large) == []


def test_speckle_noise_is_removed_by_opening():
    rgb, _ = render_scene(TABLE, [], noise_sigma=0.0)
    rng = np.random.default_rng(3)
    for u, v in rng.integers(10, 470, size=(200, 2)):
        rgb[v, u] = (200, 30, 30)
    assert ColorDetector().detect(rgb) == []


def test_masks_can_be_switched_off():
    rgb, _ = render_scene(TABLE, [block("red_block", 200, 200)])
    (det,) = make_detector("color", {"masks": False}).detect(rgb)
    assert det.mask is None and det.class_name == "red_block"


def test_refuses_non_rgb_frames():
    with pytest.raises(ValueError, match="uint8 RGB"):
        ColorDetector().detect(np.zeros((480, 640), dtype=np.uint8))


def _full_frame_components(detector, rgb):
    """The reference: each class segmented and labelled on the whole frame, kept components as (box, centre, mask)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    out = []
    for obj in detector.table.objects:
        _, labels, stats, centroids = cv2.connectedComponentsWithStats(detector.segment(hsv, obj), connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        keep = [i + 1 for i in np.argsort(-areas, kind="stable") if areas[i] >= obj.min_area_px]
        for i in keep[: obj.max_instances]:
            box = tuple(float(v) for v in stats[i, :4])
            out.append((obj.name, box, (float(centroids[i][0]), float(centroids[i][1])), labels == i))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cropped_segmentation_equals_the_full_frame_one_exactly(seed):
    rng = np.random.default_rng(seed)
    rgb, _ = render_scene(TABLE, task_scene(TABLE, INTR), noise_sigma=8.0, rng=rng)
    # coloured blobs of every size, some cut by the frame border, and specks the opening removes
    for _ in range(30):
        colour = tuple(int(c) for c in TABLE.objects[int(rng.integers(len(TABLE.objects)))].rgb)
        centre = (int(rng.integers(-10, 650)), int(rng.integers(-10, 490)))
        cv2.circle(rgb, centre, int(rng.integers(1, 20)), colour, -1)
    detector = ColorDetector()
    got = [(d.class_name, d.box, d.centre, d.mask) for d in detector.detect(rgb)]
    want = _full_frame_components(detector, rgb)
    assert [g[:3] for g in got] == [w[:3] for w in want]
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g[3], w[3])


def test_a_frame_with_no_object_colour_has_no_detections():
    grey = np.full((480, 640, 3), TABLE.table_rgb, np.uint8)
    assert ColorDetector().detect(grey) == []
