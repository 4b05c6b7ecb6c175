import numpy as np
import pytest

from services.perception.detectors import ColorDetector
from services.perception.geometry import Intrinsics, deproject, depth_at, project, transform_point
from services.perception.objects import load_object_table
from services.perception.synthetic import PlacedObject, footprint_px, render_scene

TABLE = load_object_table()
INTR = Intrinsics(width=640, height=480, fx=386.0, fy=386.0, ppx=321.0, ppy=239.0)
TABLE_Z = 0.85
# camera looking straight down, 0.85 m above the table, table plane at base z = 0
T_BASE_CAM = np.array([[0.0, -1.0, 0.0, 0.40], [-1.0, 0.0, 0.0, 0.10], [0.0, 0.0, -1.0, 0.85], [0, 0, 0, 1.0]])


def place(name, x_cam, y_cam):
    top_z = TABLE_Z - TABLE.get(name).size_m[2]
    p_cam = np.array([x_cam, y_cam, top_z])
    return p_cam, PlacedObject(name, tuple(project(p_cam, INTR)), footprint_px(TABLE, name, top_z, INTR), top_z)


@pytest.mark.parametrize("use_mask", [True, False])
def test_objects_are_localized_in_the_base_frame_within_5_mm(use_mask):
    truth = [place("red_block", -0.2, -0.1), place("pink_cup", 0.05, 0.12), place("tube_rack", 0.25, -0.05)]
    rgb, depth = render_scene(TABLE, [o for _, o in truth], size_hw=(480, 640), table_depth_m=TABLE_Z, hole_frac=0.1)
    detections = {d.class_name: d for d in ColorDetector().detect(rgb)}
    for p_cam, obj in truth:
        det = detections[obj.name]
        z = depth_at(depth, 0.001, mask=det.mask if use_mask else None, box=det.box)
        p_base = transform_point(T_BASE_CAM, deproject(*det.centre, z, INTR))
        np.testing.assert_allclose(p_base, transform_point(T_BASE_CAM, p_cam), atol=0.005, err_msg=obj.name)
        assert p_base[2] == pytest.approx(TABLE.get(obj.name).size_m[2], abs=0.003)
