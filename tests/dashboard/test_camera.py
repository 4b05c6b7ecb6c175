"""The task camera for the page: downscaled JPEG, small JPEGs passed on, bad payloads refused."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from common.images import ImageDecodeError, decode_jpeg
from services.dashboard.camera import view_jpeg
from tests.dashboard.samples import T0, camera_frame


def test_a_wide_frame_is_downscaled_keeping_its_aspect():
    jpeg, w, h = view_jpeg(camera_frame(T0, 1, width=1280, height=720), max_width=640, quality=70)
    assert (w, h) == (640, 360)
    assert decode_jpeg(jpeg).shape == (360, 640, 3)


def test_a_small_jpeg_is_passed_on_as_it_came():
    frame = camera_frame(T0, 1)
    jpeg, w, h = view_jpeg(frame, max_width=640, quality=70)
    assert jpeg is frame.color and (w, h) == (320, 240)


def test_raw_rgb_frames_are_encoded():
    frame = camera_frame(T0, 1)
    rgb = np.full((240, 320, 3), 128, np.uint8)
    raw = msgspec.structs.replace(frame, color_format="rgb8", color=rgb.tobytes())
    jpeg, w, h = view_jpeg(raw, max_width=160, quality=80)
    assert (w, h) == (160, 120)
    assert abs(int(decode_jpeg(jpeg)[60, 80, 0]) - 128) <= 3


@pytest.mark.parametrize(
    "change",
    [{"color": b"\xff\xd8 not a jpeg"}, {"width": 321}, {"color_format": "rgb8", "color": b"\x00" * 10}],
    ids=["corrupt-jpeg", "wrong-size", "short-rgb8"],
)
def test_bad_colour_payloads_are_refused_with_the_reason(change):
    with pytest.raises(ImageDecodeError):
        view_jpeg(msgspec.structs.replace(camera_frame(T0, 1), **change), max_width=640, quality=70)
