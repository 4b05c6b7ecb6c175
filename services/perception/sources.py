"""RGB-D sources behind one interface: the simulator's camera (over the bus), a RealSense (pyrealsense2,
optional extra), and frames replayed from a recording (the same RgbdFrame messages on the bus)."""

from __future__ import annotations

import logging
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Literal

import msgspec
import numpy as np

from common import keys
from common.images import decode_rgbd
from common.messages import CameraIntrinsics, RgbdFrame
from common.runtime import ServiceContext
from services.perception.geometry import Intrinsics

log = logging.getLogger("asa.perception")

FrameHandler = Callable[[int, np.ndarray, np.ndarray, float, Intrinsics], None]


class CameraSourceConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    type: Literal["sim", "replay", "realsense"] = "sim"
    camera_id: str = "overhead"
    width: int = 640
    height: int = 480
    fps: int = 15
    serial: str = ""  # RealSense serial number; empty = the first device found


def intrinsics_from_wire(c: CameraIntrinsics) -> Intrinsics:
    return Intrinsics(
        width=c.width, height=c.height, fx=c.fx, fy=c.fy, ppx=c.ppx, ppy=c.ppy, model=c.model, coeffs=tuple(c.coeffs)
    )


class RgbdSource(ABC):
    """Delivers aligned frames to `handler(t_ns, color_rgb, depth_u16, depth_scale, intrinsics)` on the
    service thread."""

    @abstractmethod
    def start(self, ctx: ServiceContext, handler: FrameHandler) -> None: ...

    def stop(self) -> None:  # noqa: B027 - bus-fed sources hold nothing
        """Releases the device."""


class BusFrameSource(RgbdSource):
    """RgbdFrame messages on a key: the simulator's camera link, or `asa replay` of a recording."""

    def __init__(self, config: CameraSourceConfig):
        self.config = config
        self.decode_errors = 0

    def key(self, site: str) -> str:
        if self.config.type == "sim":
            return keys.sim_rgbd_camera(site, self.config.camera_id)
        return keys.rgbd(site, self.config.camera_id)

    def start(self, ctx: ServiceContext, handler: FrameHandler) -> None:
        def on_frame(_key: str, frame: RgbdFrame) -> None:
            try:
                color, depth = decode_rgbd(frame)
                intr = intrinsics_from_wire(frame.intrinsics)
            except ValueError as exc:
                self.decode_errors += 1
                log.warning("dropped RGB-D frame %d: %s", frame.seq, exc)
                return
            handler(frame.t_ns, color, depth, frame.depth_scale, intr)

        # capacity 1: when detection falls behind the camera, the newest frame wins
        ctx.subscribe(self.key(ctx.site), RgbdFrame, on_frame, capacity=1)


_RS_MODELS = {"none": "none", "brown_conrady": "brown_conrady", "inverse_brown_conrady": "inverse_brown_conrady"}


def distortion_model(name: str, coeffs: tuple[float, ...]) -> str:
    """The deprojection model for librealsense's distortion `name` (`rs.distortion.X` or X). A model this
    package does not undo (modified Brown–Conrady, Kannala–Brandt, F-theta) is refused unless its
    coefficients are all zero: deprojecting through it as a pinhole would misplace every target, silently."""
    model = str(name).rsplit(".", 1)[-1]
    if model in _RS_MODELS:
        return _RS_MODELS[model]
    if any(coeffs):
        raise ValueError(
            f"the camera reports distortion model {model!r} with coefficients {list(coeffs)}: perception undoes "
            f"only {', '.join(_RS_MODELS)}; use a stream whose intrinsics use one of them"
        )
    return "none"


class RealSenseSource(RgbdSource):
    """An Intel RealSense (D455/D455f): depth aligned to colour, colour intrinsics, depth scale, timestamps.

    The device's frame timestamps (ms, global time domain when available) become `t_ns`."""

    def __init__(self, config: CameraSourceConfig):
        try:
            import pyrealsense2 as rs
        except ImportError as exc:
            raise RuntimeError(
                "the realsense camera source needs pyrealsense2: pip install 'affective-shared-autonomy[realsense]'"
            ) from exc
        self.rs = rs
        self.config = config
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, ctx: ServiceContext, handler: FrameHandler) -> None:
        rs, c = self.rs, self.config
        pipeline, rs_config = rs.pipeline(), rs.config()
        if c.serial:
            rs_config.enable_device(c.serial)
        rs_config.enable_stream(rs.stream.color, c.width, c.height, rs.format.rgb8, c.fps)
        rs_config.enable_stream(rs.stream.depth, c.width, c.height, rs.format.z16, c.fps)
        profile = pipeline.start(rs_config)
        depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()
        align = rs.align(rs.stream.color)  # usual practice: depth aligned to colour, colour intrinsics
        ci = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        coeffs = tuple(float(v) for v in ci.coeffs)
        intr = Intrinsics(
            width=ci.width, height=ci.height, fx=ci.fx, fy=ci.fy, ppx=ci.ppx, ppy=ci.ppy,
            model=distortion_model(str(ci.model), coeffs), coeffs=coeffs,
        )  # fmt: skip

        def run() -> None:
            try:
                while not self._stop.is_set():
                    frames = align.process(pipeline.wait_for_frames(1000))
                    color, depth = frames.get_color_frame(), frames.get_depth_frame()
                    if not color or not depth:
                        continue
                    t_ns = int(color.get_timestamp() * 1e6)
                    rgb = np.asanyarray(color.get_data()).copy()
                    z16 = np.asanyarray(depth.get_data()).copy()
                    ctx.call_soon(lambda t=t_ns, a=rgb, d=z16: handler(t, a, d, depth_scale, intr))
            finally:
                pipeline.stop()

        self._thread = threading.Thread(target=run, name="realsense", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)


def make_source(config: CameraSourceConfig) -> RgbdSource:
    if config.type == "realsense":
        return RealSenseSource(config)
    return BusFrameSource(config)
