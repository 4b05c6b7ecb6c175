"""The synthetic face renderer: determinism, frame format, and expression/pose where they belong."""

import numpy as np

from sim.face_render import FaceParams, render_face


def _diff_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row indices where two frames differ."""
    return np.flatnonzero((a != b).any(axis=(1, 2)))


def test_render_is_deterministic_for_a_seed() -> None:
    p = FaceParams(smile=0.3, tilt_deg=4, gaze_x=0.5)
    a = render_face(p, rng=np.random.default_rng(11))
    b = render_face(p, rng=np.random.default_rng(11))
    c = render_face(p, rng=np.random.default_rng(12))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(render_face(p), render_face(p))


def test_frame_is_rgb_uint8_of_the_requested_size() -> None:
    frame = render_face(FaceParams())
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert render_face(FaceParams(), size=(320, 240)).shape == (240, 320, 3)


def test_face_is_a_bright_oval_of_about_320_px_on_a_darker_background() -> None:
    gray = render_face(FaceParams())[..., 0]
    rows = np.flatnonzero((gray > 110).sum(axis=1) > 20)
    assert 280 < rows.max() - rows.min() < 360
    assert gray[5, 5] < 80 and gray[240, 320] > 120


def test_smile_changes_only_the_lower_face() -> None:
    rows = _diff_rows(render_face(FaceParams()), render_face(FaceParams(smile=1.0)))
    assert rows.size and rows.min() > 240 + 30  # below the nose


def test_brows_change_only_the_upper_face() -> None:
    rows = _diff_rows(render_face(FaceParams()), render_face(FaceParams(brow_inner=-1.0, brow_lower=0.5)))
    assert rows.size and rows.max() < 240


def test_head_offset_moves_the_face() -> None:
    def centroid_x(frame: np.ndarray) -> float:
        return float(np.argwhere(frame[..., 0] > 110)[:, 1].mean())

    shift = centroid_x(render_face(FaceParams(head_dx=40))) - centroid_x(render_face(FaceParams()))
    assert abs(shift - 40) < 2


def test_zero_expressiveness_keeps_a_neutral_face() -> None:
    neutral = render_face(FaceParams())
    muted = render_face(FaceParams(smile=1.0, brow_inner=-1.0, brow_lower=1.0, expressiveness=0.0))
    np.testing.assert_array_equal(neutral, muted)


def test_closed_eyes_and_gaze_change_the_eye_region() -> None:
    base = render_face(FaceParams())
    for p in (FaceParams(eye_open=0.0), FaceParams(gaze_x=1.0)):
        rows = _diff_rows(base, render_face(p))
        assert rows.size and rows.min() > 170 and rows.max() < 240


def test_the_grey_frame_is_the_rgb_frames_channel() -> None:
    from sim.face_render import render_no_face

    p = FaceParams(smile=0.6, tilt_deg=-5, brow_inner=-0.4)
    rgb = render_face(p, (320, 240), rng=np.random.default_rng(4))
    grey = render_face(p, (320, 240), rng=np.random.default_rng(4), gray=True)
    assert grey.shape == (240, 320) and grey.dtype == np.uint8
    for c in range(3):
        np.testing.assert_array_equal(rgb[..., c], grey)
    no_face = render_no_face((320, 240), np.random.default_rng(4))
    np.testing.assert_array_equal(no_face[..., 1], render_no_face((320, 240), np.random.default_rng(4), gray=True))
