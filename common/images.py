"""Image payloads of wire messages: JPEG/PNG colour and PNG16/raw16 depth for RgbdFrame, JPEG for FaceFrame.

Shared by every camera driver (RealSense, simulator) and every consumer (perception, estimator, recorder).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import cv2
import numpy as np

from common.messages import CameraIntrinsics, FaceFrame, RgbdFrame


@contextmanager
def opencv_single_thread() -> Iterator[None]:
    """OpenCV runs in the calling thread only inside the block (and as before after it).

    Its thread pool splits a warp or a blur of a small frame over the cores, and its workers spin
    (sched_yield) for a while after every call: in the simulator that is ~10 % more CPU time than one
    thread needs, on a second core. A benchmark that reports one core, or a pool of one process per core
    (the study), wants none of it.
    """
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def single_thread_worker() -> None:
    """A process pool's initializer: the worker's OpenCV runs in its own thread only (`opencv_single_thread`)."""
    cv2.setNumThreads(1)


class ImageDecodeError(ValueError):
    """An image payload that cannot be decoded into the size its message states."""


def encode_jpeg(image: np.ndarray, quality: int = 90) -> bytes:
    """RGB uint8 (H, W, 3) → a colour JPEG; grey uint8 (H, W) → a one-channel JPEG (a monochrome camera's:
    it decodes to the same luma as the colour JPEG of that grey as RGB, in two thirds of the encoding time)."""
    if image.ndim == 2:
        bgr = image
    elif image.ndim == 3 and image.shape[2] == 3:
        bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    else:
        raise ValueError(f"JPEG encoding takes RGB (H, W, 3) or grey (H, W) images, got shape {image.shape}")
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError(f"JPEG encoding failed for an image of shape {image.shape}")
    return buf.tobytes()


def decode_jpeg(data: bytes, width: int | None = None, height: int | None = None) -> np.ndarray:
    """JPEG or PNG bytes → RGB uint8 (H, W, 3); checks the size when given."""
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ImageDecodeError(f"colour image payload ({len(data)} bytes) is not a decodable JPEG/PNG")
    _check_size(bgr, width, height, "colour image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _check_size(img: np.ndarray, width: int | None, height: int | None, what: str) -> None:
    if width is not None and height is not None and img.shape[:2] != (height, width):
        raise ImageDecodeError(f"{what} is {img.shape[1]}×{img.shape[0]}, the message says {width}×{height}")


def encode_rgbd(
    t_ns: int,
    camera_id: str,
    color_rgb: np.ndarray,
    depth_u16: np.ndarray,
    depth_scale: float,
    intrinsics: CameraIntrinsics,
    *,
    color_format: str = "jpeg",
    seq: int = 0,
    depth_raw: bool = False,
) -> RgbdFrame:
    """Builds an RgbdFrame: colour as JPEG (or PNG / raw RGB8), depth as lossless PNG16 (or raw16, for
    in-process links where compression only costs time)."""
    if depth_u16.dtype != np.uint16 or depth_u16.shape != color_rgb.shape[:2]:
        raise ValueError(f"depth must be uint16 of the colour's size {color_rgb.shape[:2]}, got {depth_u16.dtype}")
    if color_format == "jpeg":
        color = encode_jpeg(color_rgb)
    elif color_format == "png":
        color = cv2.imencode(".png", cv2.cvtColor(color_rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    elif color_format == "rgb8":
        color = np.ascontiguousarray(color_rgb, dtype=np.uint8).tobytes()
    else:
        raise ValueError(f"colour format {color_format!r} is not jpeg, png or rgb8")
    if depth_raw:
        depth_bytes = np.ascontiguousarray(depth_u16, dtype="<u2").tobytes()
    else:
        ok, png = cv2.imencode(".png", depth_u16, [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if not ok:
            raise ValueError("PNG16 encoding of the depth image failed")
        depth_bytes = png.tobytes()
    h, w = depth_u16.shape
    return RgbdFrame(
        t_ns=t_ns,
        camera_id=camera_id,
        width=w,
        height=h,
        color_format=color_format,  # type: ignore[arg-type]
        color=color,
        depth_format="raw16" if depth_raw else "png16",
        depth=depth_bytes,
        depth_scale=depth_scale,
        intrinsics=intrinsics,
        seq=seq,
    )


def decode_rgbd(frame: RgbdFrame) -> tuple[np.ndarray, np.ndarray]:
    """RgbdFrame → (colour RGB uint8 (H, W, 3), depth uint16 (H, W))."""
    w, h = frame.width, frame.height
    if frame.color_format == "rgb8":
        if len(frame.color) != w * h * 3:
            raise ImageDecodeError(f"rgb8 colour has {len(frame.color)} bytes, need {w * h * 3} for {w}×{h}")
        color = np.frombuffer(frame.color, np.uint8).reshape(h, w, 3)
    else:
        color = decode_jpeg(frame.color, w, h)
    if frame.depth_format == "raw16":
        if len(frame.depth) != w * h * 2:
            raise ImageDecodeError(f"raw16 depth has {len(frame.depth)} bytes, need {w * h * 2} for {w}×{h}")
        depth = np.frombuffer(frame.depth, "<u2").reshape(h, w)
    else:
        depth = cv2.imdecode(np.frombuffer(frame.depth, np.uint8), cv2.IMREAD_UNCHANGED)
        if depth is None or depth.dtype != np.uint16:
            raise ImageDecodeError(f"depth payload ({len(frame.depth)} bytes) is not a 16-bit PNG")
        _check_size(depth, w, h, "depth image")
    return color, depth


def encode_face_frame(t_ns: int, camera_id: str, image: np.ndarray, seq: int = 0, quality: int = 85) -> FaceFrame:
    """A FaceFrame of an RGB (H, W, 3) or grey (H, W) image (see `encode_jpeg`)."""
    h, w = image.shape[:2]
    return FaceFrame(t_ns=t_ns, camera_id=camera_id, width=w, height=h, jpeg=encode_jpeg(image, quality), seq=seq)


def decode_face_frame(frame: FaceFrame, *, gray: bool = False) -> np.ndarray:
    """The frame as RGB uint8 (H, W, 3), or with `gray` as its luma (H, W): a grey-input face model needs no
    colour, and the JPEG's Y plane alone decodes in under half the time."""
    if not gray:
        return decode_jpeg(frame.jpeg, frame.width, frame.height)
    luma = cv2.imdecode(np.frombuffer(frame.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    if luma is None:
        raise ImageDecodeError(f"face frame payload ({len(frame.jpeg)} bytes) is not a decodable JPEG/PNG")
    _check_size(luma, frame.width, frame.height, "face frame")
    return luma
