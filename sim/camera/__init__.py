"""The simulated overhead RGB-D camera: ray-cast colour and Z16 depth of the world, RgbdFrame helpers."""

from sim.camera.config import CameraConfig, load_camera_config
from sim.camera.frames import frame_arrays, to_rgbd_frame
from sim.camera.rgbd import FrameClock, RgbdCamera, camera_pose

__all__ = [
    "CameraConfig",
    "FrameClock",
    "RgbdCamera",
    "camera_pose",
    "frame_arrays",
    "load_camera_config",
    "to_rgbd_frame",
]
