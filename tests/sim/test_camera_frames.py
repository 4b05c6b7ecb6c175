"""Rendered frames as RgbdFrame messages and back; the camera's frame clock."""

import numpy as np
import pytest

from common.codec import decode, encode
from sim.camera import FrameClock, RgbdCamera, frame_arrays, load_camera_config, to_rgbd_frame
from sim.tasks import TaskTrial, load_tasks_config
from sim.world import World, load_world_config


@pytest.fixture(scope="module")
def rendered():
    world = World(load_world_config())
    camera = RgbdCamera(load_camera_config(), world.base_poses())
    tasks = load_tasks_config()
    trial = TaskTrial(tasks.task(1), tasks, world, np.random.default_rng(0))
    return camera, *camera.render(world.state(*trial.bodies()))


def test_png_frame_round_trips_colour_and_depth_exactly(rendered):
    camera, color, depth = rendered
    frame = to_rgbd_frame(camera, color, depth, t_ns=42, seq=7, color_format="png")
    assert (frame.width, frame.height, frame.depth_format, frame.depth_scale) == (640, 480, "png16", 0.001)
    assert frame.intrinsics == camera.intrinsics and frame.camera_id == "overhead" and frame.seq == 7
    color2, depth2 = frame_arrays(frame)
    assert np.array_equal(color2, color) and np.array_equal(depth2, depth)


def test_jpeg_frame_keeps_depth_exact_and_colour_close(rendered):
    camera, color, depth = rendered
    frame = to_rgbd_frame(camera, color, depth, t_ns=1)
    assert frame.color_format == "jpeg"
    color2, depth2 = frame_arrays(frame)
    assert np.array_equal(depth2, depth)
    assert np.abs(color2.astype(int) - color).mean() < 3.0


def test_frame_survives_the_wire_codec(rendered):
    camera, color, depth = rendered
    frame = to_rgbd_frame(camera, color, depth, t_ns=3)
    assert np.array_equal(frame_arrays(decode(encode(frame), type(frame)))[1], depth)


def test_a_frame_of_the_wrong_size_is_refused(rendered):
    camera, color, depth = rendered
    with pytest.raises(ValueError, match="uint8 480×640×3"):
        to_rgbd_frame(camera, color[:100], depth, t_ns=0)


def test_frame_clock_ticks_once_per_period_and_skips_missed_frames():
    clock = FrameClock(15.0)
    ticks = [k * 0.001 for k in range(1000) if clock.due(k * 0.001)]
    assert len(ticks) == 15
    np.testing.assert_allclose(np.diff(ticks), 1 / 15, atol=0.001)
    late = FrameClock(10.0)
    assert late.due(0.0) and late.due(0.35) and not late.due(0.36) and late.due(0.4)
