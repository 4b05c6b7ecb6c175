import multiprocessing

import cv2
import numpy as np
import pytest

from common.images import (
    ImageDecodeError,
    decode_face_frame,
    decode_rgbd,
    encode_face_frame,
    encode_rgbd,
    opencv_single_thread,
    single_thread_worker,
)
from common.messages import CameraIntrinsics

INTR = CameraIntrinsics(width=64, height=48, fx=60.0, fy=60.0, ppx=32.0, ppy=24.0)


def _frame():
    rng = np.random.default_rng(0)
    color = np.full((48, 64, 3), 128, np.uint8)
    color[10:20, 10:30] = (200, 30, 30)
    depth = rng.integers(0, 2000, size=(48, 64), dtype=np.uint16)
    return color, depth


@pytest.mark.parametrize("fmt", ["jpeg", "png", "rgb8"])
@pytest.mark.parametrize("depth_raw", [False, True])
def test_rgbd_frame_round_trip_keeps_depth_exact(fmt, depth_raw):
    color, depth = _frame()
    msg = encode_rgbd(1, "overhead", color, depth, 0.001, INTR, color_format=fmt, depth_raw=depth_raw)
    got_color, got_depth = decode_rgbd(msg)
    assert np.array_equal(got_depth, depth)  # depth is lossless: millimetres survive exactly
    err = np.abs(got_color.astype(int) - color.astype(int))
    if fmt == "jpeg":  # lossy at edges (chroma subsampling); flat regions keep their colour
        assert err[13:17, 15:25].max() <= 12 and err[30:, 40:].max() <= 12
    else:
        assert err.max() == 0


def test_rgbd_frame_with_wrong_size_or_garbage_is_refused():
    color, depth = _frame()
    msg = encode_rgbd(1, "overhead", color, depth, 0.001, INTR)
    import msgspec

    with pytest.raises(ImageDecodeError, match="the message says 65×48"):
        decode_rgbd(msgspec.structs.replace(msg, width=65))
    with pytest.raises(ImageDecodeError, match="not a 16-bit PNG"):
        decode_rgbd(msgspec.structs.replace(msg, depth=b"nope"))


def test_face_frame_round_trip():
    color, _ = _frame()
    msg = encode_face_frame(5, "face", color)
    assert msg.width == 64 and msg.height == 48
    assert decode_face_frame(msg).shape == (48, 64, 3)


def test_a_face_frame_decodes_to_its_luma_for_a_grey_model():
    import cv2
    import msgspec

    from sim.face_render import FaceParams, render_face

    msg = encode_face_frame(5, "face", render_face(FaceParams(smile=0.4), (320, 240), np.random.default_rng(3)))
    luma = decode_face_frame(msg, gray=True)
    assert luma.shape == (240, 320) and luma.dtype == np.uint8
    via_rgb = cv2.cvtColor(decode_face_frame(msg), cv2.COLOR_RGB2GRAY)
    assert np.abs(luma.astype(int) - via_rgb).max() <= 1  # the JPEG's Y plane is the RGB frame's luma
    with pytest.raises(ImageDecodeError, match="the message says 321×240"):
        decode_face_frame(msgspec.structs.replace(msg, width=321), gray=True)
    with pytest.raises(ImageDecodeError, match="not a decodable"):
        decode_face_frame(msgspec.structs.replace(msg, jpeg=b"nope"), gray=True)


def test_a_grey_face_frame_is_a_one_channel_jpeg_that_decodes_as_the_colour_one_does():
    import cv2

    from sim.face_render import FaceParams, render_face, render_no_face

    frames = [
        render_face(FaceParams(smile=s, tilt_deg=t, head_dx=dx), (320, 240), np.random.default_rng(k), gray=True)
        for k, (s, t, dx) in enumerate([(0.0, 0.0, 0.0), (0.8, 6.0, 20.0), (-0.5, -3.0, -35.0)])
    ]
    frames.append(render_no_face((320, 240), np.random.default_rng(9), gray=True))
    for k, grey in enumerate(frames):
        as_grey = encode_face_frame(5, "face", grey, k)
        as_rgb = encode_face_frame(5, "face", cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB), k)
        assert (as_grey.width, as_grey.height) == (320, 240)
        header = cv2.imdecode(np.frombuffer(as_grey.jpeg, np.uint8), cv2.IMREAD_UNCHANGED)
        assert header.ndim == 2  # one channel on the wire
        # the luma a grey model reads and the RGB HSEmotion reads are the colour JPEG's, pixel for pixel
        np.testing.assert_array_equal(decode_face_frame(as_grey, gray=True), decode_face_frame(as_rgb, gray=True))
        np.testing.assert_array_equal(decode_face_frame(as_grey), decode_face_frame(as_rgb))
    with pytest.raises(ValueError, match=r"RGB \(H, W, 3\) or grey \(H, W\)"):
        encode_face_frame(5, "face", np.zeros((240, 320, 4), np.uint8))


def test_opencv_runs_on_one_thread_inside_the_block_and_as_before_after_it_even_on_an_error():
    before = cv2.getNumThreads()
    with pytest.raises(RuntimeError, match="inside"), opencv_single_thread():
        assert cv2.getNumThreads() == 1
        raise RuntimeError("inside")
    assert cv2.getNumThreads() == before


def test_a_pool_worker_set_up_with_single_thread_worker_runs_opencv_on_one_thread():
    with multiprocessing.get_context("spawn").Pool(1, initializer=single_thread_worker) as pool:
        assert pool.apply(cv2.getNumThreads) == 1
