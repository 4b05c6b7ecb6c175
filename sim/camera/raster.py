"""Moving capsules (arm links, fingers) rasterised with OpenCV instead of ray-cast: they are most of the pixels
that change between frames, and they need to look and occlude right, not be ray-exact.

A capsule's image is its two end discs and the band between them (projected radius f·r/√(z² − r²) at each
end), filled as two circles and a quadrilateral. Its depth is a ramp along the projected axis between the Z at
which the ray through each end's image meets the cylinder (r·D_z/sin θ before the axis, θ the angle between
ray and axis), interpolated perspective-correct (1/Z is affine in the image) and clamped to the capsule's
nearest Z and to its far end sphere's top. Across the axis it is flat, so a link's edge is drawn up to its
radius in front of where it is. Each capsule is flat-shaded (Lambert at its surface normal that faces the
camera).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sim.camera.raycast import Light
from sim.world import Capsule

SHIFT = 4  # sub-pixel bits of the drawn outlines
_ONE = 1 << SHIFT
_ROWS = np.arange(4096, dtype=np.float32)[:, np.newaxis]  # pixel coordinates within a rectangle
_COLS = np.arange(4096, dtype=np.float32)
Rect = tuple[int, int, int, int]  # row0, row1, col0, col1 (half-open pixels)


@dataclass(frozen=True, slots=True)
class Outline:
    """A capsule in the image: end centres (px), end radii (px), near-surface Z at the ends (m), shade."""

    rect: Rect
    ends: tuple[float, float, float, float]  # u_a, v_a, u_b, v_b
    radii: tuple[float, float]
    z: tuple[float, float]  # where the ray through each end's image meets the cylinder (far up, for a steep link)
    clamp: tuple[float, float]  # the capsule's nearest Z, and its far end sphere's top (or the farther end's Z)
    shade: float


def outline(
    cap: Capsule, T_cam_world: np.ndarray, intrinsics: tuple[float, float, float, float], size: tuple[int, int],
    light: Light,
) -> Outline | None:  # fmt: skip
    """The capsule's image within an image of `size` (height, width); None when off-image or reaching the
    camera plane (no overhead view has one)."""
    fx, fy, ppx, ppy = intrinsics
    (r00, r01, r02, tx), (r10, r11, r12, ty), (r20, r21, r22, tz) = T_cam_world[:3].tolist()
    a = [r00 * cap.a[0] + r01 * cap.a[1] + r02 * cap.a[2] + tx, r10 * cap.a[0] + r11 * cap.a[1] + r12 * cap.a[2] + ty,
         r20 * cap.a[0] + r21 * cap.a[1] + r22 * cap.a[2] + tz]  # fmt: skip
    b = [r00 * cap.b[0] + r01 * cap.b[1] + r02 * cap.b[2] + tx, r10 * cap.b[0] + r11 * cap.b[1] + r12 * cap.b[2] + ty,
         r20 * cap.b[0] + r21 * cap.b[1] + r22 * cap.b[2] + tz]  # fmt: skip
    r = cap.radius
    z_min = min(a[2], b[2]) - r
    if z_min <= 1e-3:
        return None
    axis = [b[k] - a[k] for k in range(3)]
    length = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    ux, uy, uz = (axis[0] / length, axis[1] / length, axis[2] / length) if length > 1e-9 else (0.0, 0.0, 1.0)
    ends, radii, zs = [], [], []
    for x, y, z in (a, b):
        ends += [fx * x / z + ppx, fy * y / z + ppy]
        radii.append(max(fx, fy) * r / math.sqrt(z * z - r * r))
        norm = math.sqrt(x * x + y * y + z * z)
        sin_theta = math.hypot(y * uz - z * uy, z * ux - x * uz, x * uy - y * ux) / norm  # |D × u|
        zs.append(max(z - r * (z / norm) / max(sin_theta, 1e-6), 1e-3))
    ua, va, ub, vb = ends
    h, w = size
    c0 = max(0, math.floor(min(ua - radii[0], ub - radii[1])) - 1)
    c1 = min(w, math.ceil(max(ua + radii[0], ub + radii[1])) + 2)
    r0 = max(0, math.floor(min(va - radii[0], vb - radii[1])) - 1)
    r1 = min(h, math.ceil(max(va + radii[0], vb + radii[1])) + 2)
    if r0 >= r1 or c0 >= c1:
        return None
    # the surface normal facing the camera: the view direction's part across the axis, towards the camera
    mx, my, mz = ((a[k] + b[k]) / 2.0 for k in range(3))
    along = mx * ux + my * uy + mz * uz
    nx, ny, nz = ux * along - mx, uy * along - my, uz * along - mz
    norm = max(math.sqrt(nx * nx + ny * ny + nz * nz), 1e-12)
    lx, ly, lz = light.direction  # world frame: n_world = Rᵀ·n_cam
    n_l = ((r00 * lx + r10 * ly + r20 * lz) * nx + (r01 * lx + r11 * ly + r21 * lz) * ny
           + (r02 * lx + r12 * ly + r22 * lz) * nz) / norm  # fmt: skip
    shade = light.ambient + light.diffuse * max(0.0, n_l)
    z_max = max(zs[0], zs[1], max(a[2], b[2]) - r)
    return Outline((r0, r1, c0, c1), (ua, va, ub, vb), (radii[0], radii[1]), (zs[0], zs[1]), (z_min, z_max), shade)


def draw(o: Outline, z: np.ndarray, ids: np.ndarray, label: np.ndarray, mask: np.ndarray) -> None:
    """Draws outline `o` where it is nearer than the Z-buffer `z` (its rectangle of the image): its Z into `z`,
    `label` (a constant image of the capsule's id) into `ids`; `mask` is scratch of at least the rectangle."""
    r0, r1, c0, c1 = o.rect
    h, w = r1 - r0, c1 - c0
    ua, va, ub, vb = o.ends
    ra, rb = o.radii
    fill = mask[:h, :w]
    fill.fill(0)
    pa, pb = (round((ua - c0) * _ONE), round((va - r0) * _ONE)), (round((ub - c0) * _ONE), round((vb - r0) * _ONE))
    cv2.circle(fill, pa, round(ra * _ONE), 255, -1, cv2.LINE_8, SHIFT)
    cv2.circle(fill, pb, round(rb * _ONE), 255, -1, cv2.LINE_8, SHIFT)
    du, dv = ub - ua, vb - va
    span = math.hypot(du, dv)
    if span > 1e-6:
        nu, nv = -dv / span, du / span  # across the projected axis
        quad = np.array(
            [
                (ua + nu * ra, va + nv * ra), (ub + nu * rb, vb + nv * rb),
                (ub - nu * rb, vb - nv * rb), (ua - nu * ra, va - nv * ra),
            ]
        ) - (c0, r0)  # fmt: skip
        cv2.fillConvexPoly(fill, np.rint(quad * _ONE).astype(np.int32), 255, cv2.LINE_8, SHIFT)
    # eq. ramp: 1/Z, not Z, is affine in the image (perspective-correct); clamped to the nearest Z before the
    # near end and to the far end sphere's top beyond the far end (a steep link's image jumps there)
    za, zb = o.z
    ia, ib = 1.0 / za, 1.0 / zb
    k = (ib - ia) / (span * span) if span > 1e-6 else 0.0
    offset = ia + ((c0 - ua) * du + (r0 - va) * dv) * k
    ramp = np.add(_ROWS[:h] * np.float32(dv * k), _COLS[:w] * np.float32(du * k) + np.float32(offset))
    near, far = o.clamp
    np.maximum(ramp, np.float32(1.0 / far), out=ramp)
    np.minimum(ramp, np.float32(1.0 / near), out=ramp)
    np.reciprocal(ramp, out=ramp)
    zr = z[r0:r1, c0:c1]
    nearer = cv2.compare(ramp, zr, cv2.CMP_LT)
    cv2.bitwise_and(nearer, fill, dst=nearer)
    cv2.copyTo(ramp, nearer, zr)
    cv2.copyTo(label[:h, :w], nearer, ids[r0:r1, c0:c1])


def palette(caps: Sequence[Capsule], outlines: Sequence[Outline | None]) -> np.ndarray:
    """RGBX words by id: 0 (nothing) then each capsule's shaded colour."""
    words = np.zeros((256, 4), np.uint8)
    for k, (cap, o) in enumerate(zip(caps, outlines, strict=True)):
        if o is not None:
            words[k + 1, :3] = [min(255, round(o.shade * c)) for c in cap.rgb]
    return words.view(np.uint32).reshape(-1)
