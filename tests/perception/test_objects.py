import cv2
import numpy as np
import pytest

from services.perception.objects import hsv_mask, load_object_table

TABLE = load_object_table()
TASK_OBJECTS = {"red_block", "green_block", "blue_block", "pink_cup", "test_tube", "tube_rack"}

VALID = """
min_area_reference_width_px = 640
[table]
rgb = [128, 128, 128]
[[objects]]
name = "red_block"
rgb = [200, 30, 30]
hue = [170, 10]
saturation = [100, 255]
value = [50, 255]
min_area_px = 120
max_instances = 1
shape = "box"
size_m = [0.04, 0.04, 0.04]
"""


def write(tmp_path, text):
    path = tmp_path / "objects.toml"
    path.write_text(text)
    return path


def test_packaged_table_lists_every_task_object():
    assert set(TABLE.names) == TASK_OBJECTS
    assert TABLE.get("test_tube").max_instances > 1


@pytest.mark.parametrize("brightness", [0.4, 0.7, 1.0])
def test_shaded_nominal_colours_match_only_their_own_class(brightness):
    for obj in TABLE.objects:
        rgb = np.clip(np.array(obj.rgb) * brightness, 0, 255).astype(np.uint8)
        hsv = cv2.cvtColor(rgb.reshape(1, 1, 3), cv2.COLOR_RGB2HSV)
        assert [o.name for o in TABLE.objects if hsv_mask(hsv, o)[0, 0]] == [obj.name]


@pytest.mark.parametrize("grey", [40, 128, 220])
def test_neutral_table_matches_no_class_at_any_brightness(grey):
    hsv = cv2.cvtColor(np.full((1, 1, 3), grey, dtype=np.uint8), cv2.COLOR_RGB2HSV)
    assert not any(hsv_mask(hsv, o)[0, 0] for o in TABLE.objects)


def test_minimal_table_loads(tmp_path):
    assert load_object_table(write(tmp_path, VALID)).names == ("red_block",)


def test_table_colour_matching_an_object_is_refused(tmp_path):
    with pytest.raises(ValueError, match="table rgb"):
        load_object_table(write(tmp_path, VALID.replace("rgb = [128, 128, 128]", "rgb = [190, 40, 40]")))


def test_nominal_colour_outside_its_range_is_refused(tmp_path):
    with pytest.raises(ValueError, match="'red_block' matches classes \\[\\]"):
        load_object_table(write(tmp_path, VALID.replace("rgb = [200, 30, 30]", "rgb = [30, 200, 30]")))


def test_overlapping_classes_are_refused(tmp_path):
    second = VALID.split("[[objects]]")[1].replace('"red_block"', '"red_cup"')
    with pytest.raises(ValueError, match="matches classes \\['red_block', 'red_cup'\\]"):
        load_object_table(write(tmp_path, VALID + "[[objects]]" + second))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("saturation = [100, 255]", "saturation = [200, 100]", "only hue may wrap"),
        ("hue = [170, 10]", "hue = [170, 200]", "0–179"),
        ("min_area_px = 120", "min_area_px = 0", "min_area_px"),
        ('shape = "box"', 'shape = "sphere"', "shape"),
        ("max_instances = 1", "max_instances = 1\ncolour = 3", "colour"),
    ],
)
def test_invalid_entries_are_refused_naming_the_problem(tmp_path, old, new, message):
    with pytest.raises(ValueError, match=message):
        load_object_table(write(tmp_path, VALID.replace(old, new)))


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(ValueError, match=r"nope\.toml"):
        load_object_table(tmp_path / "nope.toml")
