import math

import msgspec
import numpy as np
import pytest

from services.perception.geometry import (
    Intrinsics,
    check_transform,
    deproject,
    deproject_pixels,
    depth_at,
    project,
    transform_point,
)

D455_COLOR = dict(width=640, height=480, fx=386.2, fy=385.7, ppx=321.4, ppy=238.9)
D455_COLOR_NO_SIZE = {k: v for k, v in D455_COLOR.items() if k not in ("width", "height")}
DISTORTION = (-0.055, 0.066, 0.0009, -0.0006, -0.021)


def reference_deproject(u, v, depth, fx, fy, ppx, ppy, model, coeffs):
    """librealsense rs2_deproject_pixel_to_point written out step by step with scalars."""
    k1, k2, p1, p2, k3 = coeffs
    x = (u - ppx) / fx
    y = (v - ppy) / fy
    xo, yo = x, y
    if model != "none":
        for _ in range(10):
            r2 = x * x + y * y
            icdist = 1.0 / (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2)
            if model == "inverse_brown_conrady":
                xq = x / icdist
                yq = y / icdist
            else:
                xq = x
                yq = y
            delta_x = 2 * p1 * xq * yq + p2 * (r2 + 2 * xq * xq)
            delta_y = 2 * p2 * xq * yq + p1 * (r2 + 2 * yq * yq)
            x = (xo - delta_x) * icdist
            y = (yo - delta_y) * icdist
    return [depth * x, depth * y, depth]


def forward_brown_conrady(x, y, coeffs):
    """Forward Brown–Conrady lens model on normalized coordinates (the model deprojection inverts)."""
    k1, k2, p1, p2, k3 = coeffs
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + 2 * p2 * x * y + p1 * (r2 + 2 * y * y)
    return xd, yd


PIXELS = [(0.0, 0.0), (639.0, 479.0), (321.4, 238.9), (100.5, 400.25), (600.0, 20.0), (320.0, 470.0)]


@pytest.mark.parametrize("model", ["none", "brown_conrady", "inverse_brown_conrady"])
@pytest.mark.parametrize(("u", "v"), PIXELS)
def test_deproject_matches_librealsense_formulas(model, u, v):
    coeffs = (0.0,) * 5 if model == "none" else DISTORTION
    intr = Intrinsics(**D455_COLOR, model=model, coeffs=coeffs)
    expected = reference_deproject(u, v, 0.8, **D455_COLOR_NO_SIZE, model=model, coeffs=coeffs)
    np.testing.assert_allclose(deproject(u, v, 0.8, intr), expected, atol=1e-6, rtol=0)


def test_distortion_changes_the_ray_off_centre():
    plain = deproject(20.0, 20.0, 1.0, Intrinsics(**D455_COLOR))
    bent = deproject(20.0, 20.0, 1.0, Intrinsics(**D455_COLOR, model="brown_conrady", coeffs=DISTORTION))
    assert np.linalg.norm(plain - bent) > 1e-3


def test_brown_conrady_deprojection_inverts_forward_lens_model():
    intr = Intrinsics(**D455_COLOR, model="brown_conrady", coeffs=DISTORTION)
    rays = np.array([[-0.6, -0.45], [0.3, -0.2], [0.55, 0.5], [0.0, 0.0], [-0.1, 0.4]])
    xd, yd = forward_brown_conrady(rays[:, 0], rays[:, 1], DISTORTION)
    uv = np.stack([xd * intr.fx + intr.ppx, yd * intr.fy + intr.ppy], axis=1)
    points = deproject_pixels(uv, np.full(len(rays), 2.0), intr)
    np.testing.assert_allclose(points[:, :2] / 2.0, rays, atol=1e-5)


def test_deprojection_depth_is_z_not_range():
    point = deproject(0.0, 0.0, 0.75, Intrinsics(**D455_COLOR))
    assert point[2] == 0.75
    assert np.linalg.norm(point) > 0.75


def test_vectorized_matches_single_pixel():
    intr = Intrinsics(**D455_COLOR, model="inverse_brown_conrady", coeffs=DISTORTION)
    uv = np.array(PIXELS)
    depth = np.linspace(0.3, 1.5, len(PIXELS))
    batch = deproject_pixels(uv, depth, intr)
    for (u, v), z, row in zip(PIXELS, depth, batch, strict=True):
        np.testing.assert_allclose(row, deproject(u, v, z, intr), atol=1e-12)


def test_project_then_deproject_round_trips():
    intr = Intrinsics(**D455_COLOR)
    points = np.array([[0.1, -0.05, 0.8], [-0.3, 0.2, 1.2], [0.0, 0.0, 0.5]])
    uv = project(points, intr)
    np.testing.assert_allclose(deproject_pixels(uv, points[:, 2], intr), points, atol=1e-12)


def test_project_refuses_distorted_intrinsics_and_points_behind_camera():
    with pytest.raises(ValueError, match="pinhole"):
        project(np.array([0.0, 0.0, 1.0]), Intrinsics(**D455_COLOR, model="brown_conrady", coeffs=DISTORTION))
    with pytest.raises(ValueError, match="behind"):
        project(np.array([0.0, 0.0, -1.0]), Intrinsics(**D455_COLOR))


def test_project_accepts_distortion_model_with_zero_coefficients():
    intr = Intrinsics(**D455_COLOR, model="inverse_brown_conrady")
    np.testing.assert_allclose(project(np.array([0.0, 0.0, 1.0]), intr), [intr.ppx, intr.ppy])


@pytest.mark.parametrize(
    ("change", "field"),
    [({"fx": 0.0}, "fx"), ({"fy": math.nan}, "fy"), ({"ppx": math.inf}, "ppx"), ({"width": 0}, "size")],
)
def test_intrinsics_refuse_invalid_values_by_name(change, field):
    with pytest.raises(ValueError, match=field):
        Intrinsics(**{**D455_COLOR, **change})


def test_intrinsics_refuse_unknown_model_and_short_coeffs():
    with pytest.raises(ValueError, match="model"):
        Intrinsics(**D455_COLOR, model="kannala_brandt")
    with pytest.raises(ValueError, match="coeffs"):
        Intrinsics(**D455_COLOR, coeffs=(0.0, 0.0))


def test_intrinsics_decode_from_json_with_validation():
    raw = msgspec.json.encode({**D455_COLOR, "model": "inverse_brown_conrady", "coeffs": list(DISTORTION)})
    intr = msgspec.json.decode(raw, type=Intrinsics)
    assert intr.coeffs == DISTORTION and intr.distorted
    with pytest.raises(msgspec.ValidationError, match="fx"):
        msgspec.json.decode(msgspec.json.encode({**D455_COLOR, "fx": -1.0}), type=Intrinsics)


def depth_frame(value_mm: int = 800) -> np.ndarray:
    return np.full((480, 640), value_mm, dtype=np.uint16)


def test_depth_at_box_ignores_holes():
    depth = depth_frame(1000)
    depth[200:240, 300:340] = 750
    depth[210:230:2, 300:340] = 0
    assert depth_at(depth, 0.001, box=(300, 200, 40, 40)) == pytest.approx(0.75)


def test_depth_at_box_core_excludes_background_at_box_edges():
    depth = depth_frame(1000)
    depth[205:235, 305:335] = 700  # object fills the central 75 % of its box
    assert depth_at(depth, 0.001, box=(300, 200, 40, 40), core_frac=0.5) == pytest.approx(0.7)
    assert depth_at(depth, 0.001, box=(300, 200, 40, 40), core_frac=1.0) == pytest.approx(0.7)
    depth[205:235, 305:335] = 0
    depth[205:215, 305:335] = 700
    assert depth_at(depth, 0.001, box=(300, 200, 40, 40), core_frac=1.0) == pytest.approx(1.0)


def test_depth_at_mask_uses_only_object_pixels():
    depth = depth_frame(1000)
    mask = np.zeros(depth.shape, dtype=bool)
    rr, cc = np.ogrid[:480, :640]
    mask[(rr - 100) ** 2 + (cc - 500) ** 2 <= 15**2] = True
    depth[mask] = 620
    depth[100, 485:515] = 0
    assert depth_at(depth, 0.001, mask=mask) == pytest.approx(0.62)


def test_depth_at_returns_none_when_too_few_valid_pixels():
    depth = depth_frame(0)
    depth[300, 300:305] = 900
    assert depth_at(depth, 0.001, box=(290, 290, 20, 20), core_frac=1.0) is None
    assert depth_at(depth, 0.001, box=(290, 290, 20, 20), core_frac=1.0, min_valid=5) == pytest.approx(0.9)


def test_depth_at_box_partly_outside_frame_uses_visible_part():
    depth = depth_frame(500)
    assert depth_at(depth, 0.001, box=(630, 470, 40, 40), core_frac=1.0) == pytest.approx(0.5)


def test_depth_at_refuses_mismatched_mask_and_missing_region():
    with pytest.raises(ValueError, match="mask shape"):
        depth_at(depth_frame(), 0.001, mask=np.ones((10, 10), dtype=bool))
    with pytest.raises(ValueError, match="mask or a box"):
        depth_at(depth_frame(), 0.001)


def rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_transform_point_applies_rotation_then_translation():
    T = np.eye(4)
    T[:3, :3] = rotation_z(math.pi / 2)
    T[:3, 3] = (0.5, 0.0, 0.1)
    np.testing.assert_allclose(transform_point(T, np.array([0.2, 0.0, 0.0])), [0.5, 0.2, 0.1], atol=1e-12)
    batch = transform_point(T, np.array([[0.2, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    np.testing.assert_allclose(batch, [[0.5, 0.2, 0.1], [0.5, 0.0, 1.1]], atol=1e-12)


def test_overhead_camera_point_lands_on_table_in_base_frame():
    # camera 0.9 m above the base origin looking straight down: camera z = −base z, camera y = −base y
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (0.3, 0.0, 0.9)
    intr = Intrinsics(**D455_COLOR)
    p_cam = deproject(intr.ppx, intr.ppy, 0.88, intr)
    np.testing.assert_allclose(transform_point(T, p_cam), [0.3, 0.0, 0.02], atol=1e-12)


def test_check_transform_refuses_reflection_and_bad_bottom_row():
    T = np.eye(4)
    T[0, 0] = -1.0
    with pytest.raises(ValueError, match="proper rotation"):
        check_transform(T)
    T = np.eye(4)
    T[3, 0] = 0.1
    with pytest.raises(ValueError, match="bottom row"):
        check_transform(T)


def test_a_realsense_distortion_model_is_undone_or_refused_never_ignored():
    from services.perception.sources import distortion_model

    assert distortion_model("distortion.inverse_brown_conrady", DISTORTION) == "inverse_brown_conrady"
    assert distortion_model("brown_conrady", DISTORTION) == "brown_conrady"
    assert distortion_model("distortion.none", (0.0,) * 5) == "none"
    assert distortion_model("distortion.kannala_brandt4", (0.0,) * 5) == "none"  # nothing to undo
    with pytest.raises(ValueError, match="'modified_brown_conrady' with coefficients"):
        distortion_model("distortion.modified_brown_conrady", DISTORTION)
