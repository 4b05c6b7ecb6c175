"""Camera geometry: RealSense-style deprojection, robust depth at a detection, camera → base transform.

Deprojection follows librealsense `rs2_deproject_pixel_to_point` (REFERENCE.md §RGB-D): depth is Z, the
distance from the imager plane, and the distortion is undone by 10 fixed-point iterations.
"""

from __future__ import annotations

import math
from typing import Literal

import msgspec
import numpy as np

DistortionModel = Literal["none", "brown_conrady", "inverse_brown_conrady"]
DISTORTION_MODELS: tuple[str, ...] = ("none", "brown_conrady", "inverse_brown_conrady")
_UNDISTORT_ITERATIONS = 10


class Intrinsics(msgspec.Struct, frozen=True, kw_only=True):
    """Pinhole intrinsics of one stream, as librealsense reports them (pixels; coeffs k1, k2, p1, p2, k3)."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    model: DistortionModel = "none"
    coeffs: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"intrinsics size must be positive, got {self.width}×{self.height}")
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"intrinsics {name} must be a finite focal length > 0 px, got {value}")
        for name in ("ppx", "ppy"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"intrinsics {name} must be finite, got {getattr(self, name)}")
        if self.model not in DISTORTION_MODELS:
            raise ValueError(f"intrinsics model {self.model!r} is not one of {', '.join(DISTORTION_MODELS)}")
        if len(self.coeffs) != 5 or not all(math.isfinite(c) for c in self.coeffs):
            raise ValueError(f"intrinsics coeffs must be 5 finite numbers (k1, k2, p1, p2, k3), got {self.coeffs}")

    @property
    def distorted(self) -> bool:
        """Whether deprojection has to undo a lens model (a model with all-zero coefficients is pinhole)."""
        return self.model != "none" and any(c != 0.0 for c in self.coeffs)


def deproject_pixels(uv: np.ndarray, depth_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixels (n, 2) with depths (n,) in metres → camera-frame points (n, 3) in metres."""
    uv = np.asarray(uv, dtype=np.float64)
    depth_m = np.asarray(depth_m, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"uv must have shape (n, 2), got {uv.shape}")
    if depth_m.shape != (uv.shape[0],):
        raise ValueError(f"depth must have shape ({uv.shape[0]},) to match uv, got {depth_m.shape}")
    x = (uv[:, 0] - intr.ppx) / intr.fx
    y = (uv[:, 1] - intr.ppy) / intr.fy
    if intr.distorted:
        x, y = _undistort(x, y, intr)
    return np.stack([depth_m * x, depth_m * y, depth_m], axis=1)


def _undistort(x0: np.ndarray, y0: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    k1, k2, p1, p2, k3 = intr.coeffs
    inverse = intr.model == "inverse_brown_conrady"
    x, y = x0, y0
    for _ in range(_UNDISTORT_ITERATIONS):
        r2 = x * x + y * y
        icd = 1.0 / (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2)
        # the inverse variant evaluates the tangential terms at the radially distorted point
        xt, yt = (x / icd, y / icd) if inverse else (x, y)
        dx = 2.0 * p1 * xt * yt + p2 * (r2 + 2.0 * xt * xt)
        dy = 2.0 * p2 * xt * yt + p1 * (r2 + 2.0 * yt * yt)
        x = (x0 - dx) * icd
        y = (y0 - dy) * icd
    return x, y


def deproject(u: float, v: float, depth_m: float, intrinsics: Intrinsics) -> np.ndarray:
    """One pixel (u, v) at depth Z (metres) → camera-frame point, shape (3,)."""
    return deproject_pixels(np.array([[u, v]]), np.array([depth_m]), intrinsics)[0]


def project(point: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pinhole projection of camera-frame points (3,) or (n, 3) → pixels (2,) or (n, 2)."""
    if intr.distorted:
        raise ValueError(f"project() is pinhole only; intrinsics use model {intr.model!r} with {intr.coeffs}")
    p = np.asarray(point, dtype=np.float64)
    if p.shape[-1] != 3:
        raise ValueError(f"point must have shape (3,) or (n, 3), got {p.shape}")
    z = p[..., 2]
    if np.any(z <= 0):
        raise ValueError("cannot project a point at or behind the camera (Z <= 0)")
    return np.stack([intr.fx * p[..., 0] / z + intr.ppx, intr.fy * p[..., 1] / z + intr.ppy], axis=-1)


def depth_at(
    depth_u16: np.ndarray,
    depth_scale: float,
    mask: np.ndarray | None = None,
    box: tuple[float, float, float, float] | None = None,
    core_frac: float = 0.5,
    min_valid: int = 10,
) -> float | None:
    """Median depth in metres over a detection, ignoring holes (0 = no data); None when too few valid pixels.

    With `mask` (a boolean image the size of the depth frame) the object's own pixels are used; otherwise
    the central `core_frac` of `box` (x, y, w, h in pixels), which keeps background at the box edges out.
    """
    if depth_u16.ndim != 2:
        raise ValueError(f"depth frame must be 2-D (H, W), got shape {depth_u16.shape}")
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise ValueError(f"depth_scale must be > 0 m per unit, got {depth_scale}")
    if mask is not None:
        if mask.shape != depth_u16.shape:
            raise ValueError(f"mask shape {mask.shape} does not match depth frame {depth_u16.shape}")
        values = depth_u16[mask.astype(bool, copy=False)]
    elif box is not None:
        values = _core(depth_u16, box, core_frac).ravel()
    else:
        raise ValueError("depth_at needs a mask or a box")
    values = values[values > 0]
    if values.size < max(1, min_valid):
        return None
    return float(np.median(values)) * depth_scale


def _core(image: np.ndarray, box: tuple[float, float, float, float], core_frac: float) -> np.ndarray:
    if not 0.0 < core_frac <= 1.0:
        raise ValueError(f"core_frac must be in (0, 1], got {core_frac}")
    x, y, w, h = box
    if not (w > 0 and h > 0):
        raise ValueError(f"box must have positive size, got w={w}, h={h}")
    cx, cy = x + w / 2.0, y + h / 2.0
    hw, hh = max(w * core_frac / 2.0, 0.5), max(h * core_frac / 2.0, 0.5)
    rows, cols = image.shape[:2]
    x0, x1 = max(0, math.floor(cx - hw)), min(cols, math.ceil(cx + hw))
    y0, y1 = max(0, math.floor(cy - hh)), min(rows, math.ceil(cy + hh))
    return image[y0:y1, x0:x1]


def check_transform(T: np.ndarray, name: str = "transform", tol: float = 1e-6) -> np.ndarray:
    """Validates a 4×4 rigid transform (finite, proper rotation, bottom row 0 0 0 1); returns it as float64."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be 4×4, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name} has non-finite entries")
    if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0), atol=tol):
        raise ValueError(f"{name} bottom row must be 0 0 0 1, got {T[3].tolist()}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=tol) or np.linalg.det(R) < 0:
        raise ValueError(f"{name} rotation is not a proper rotation (RᵀR ≠ I or det R < 0)")
    return T


def transform_point(T_base_cam: np.ndarray, p_cam: np.ndarray) -> np.ndarray:
    """Camera-frame point(s) (3,) or (n, 3) → base frame of one pair (eq. object_position_transform)."""
    T = np.asarray(T_base_cam, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T_base_cam must be 4×4, got shape {T.shape}")
    p = np.asarray(p_cam, dtype=np.float64)
    if p.shape[-1] != 3:
        raise ValueError(f"p_cam must have shape (3,) or (n, 3), got {p.shape}")
    # eq. object_position_transform: [p_B; 1] = T_BC [p_C; 1]
    return p @ T[:3, :3].T + T[:3, 3]
