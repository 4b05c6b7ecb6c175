"""Moving capsules (arm links, fingers) rasterised instead of ray-cast: they are most of the pixels that change
between frames, and they need to look and occlude right, not be ray-exact.

A capsule's image is its two end discs and the band between them (projected radius f·r/√(z² − r²) at each
end): a pixel is covered when its centre lies in either disc, or over the axis segment within the radius
interpolated between the ends. Its depth is a ramp along the projected axis between the Z at which the ray
through each end's image meets the cylinder (r·D_z/sin θ before the axis, θ the angle between ray and axis),
interpolated perspective-correct (1/Z is affine in the image) and clamped to the capsule's nearest Z and to
its far end sphere's top. Across the axis it is flat, so a link's edge is drawn up to its radius in front of
where it is. Each capsule is flat-shaded (Lambert at its surface normal that faces the camera).

The pass runs at 1/downsample resolution against its own Z-buffer (overlaps are resolved there) and then
paints each covered low-resolution pixel (one whose outline, grown by the distance from a block's centre to
its farthest pixel centre, holds the block's centre) as a downsample×downsample block of the frame, against the frame's
Z-buffer, with the fixed colour noise of the block's centre. It is one compiled loop (numba): in numpy it was
~60 small array operations per capsule, a fifth of the simulator's time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np

from sim.camera.raycast import Light
from sim.world import Capsule

Rect = tuple[int, int, int, int]  # row0, row1, col0, col1 (half-open pixels)


class RasterPass:
    """The capsule pass of one camera: its low-resolution Z-buffer and capsule ids (inf and 0 between frames),
    the colour noise at the centre of each downsample×downsample block (what it adds, what it takes), and the
    blocks the last frame painted."""

    def __init__(
        self, size: tuple[int, int], downsample: int, noise_u8: tuple[np.ndarray, np.ndarray], depth_scale: float
    ) -> None:
        h, w = size
        if h % downsample or w % downsample:
            raise ValueError(f"image {w}×{h} is not divisible by the downsample {downsample}")
        self.downsample = downsample
        self._low_z = np.full((h // downsample, w // downsample), np.inf, np.float32)
        self._ids = np.zeros((h // downsample, w // downsample), np.int32)
        # the blocks a frame draws (row, column), this frame's and the last one's
        self._covered = np.empty((self._ids.size, 2), np.int64)
        self._painted = np.empty((0, 2), np.int64)
        half = downsample // 2
        self._brighten, self._darken = (np.ascontiguousarray(n[half::downsample, half::downsample]) for n in noise_u8)
        self._units = np.float32(1.0 / depth_scale)

    def draw(
        self,
        caps: Sequence[Capsule],
        T_cam_world: np.ndarray,
        intrinsics: tuple[float, float, float, float],
        light: Light,
        frame: tuple[np.ndarray, np.ndarray, np.ndarray],
        clean: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> None:
        """Puts the `clean` image back where the last frame's capsules were painted, then draws `caps` into the
        frame where they are nearer than its Z. Both are (colour RGB uint8, Z float32 m, Z16); `intrinsics` are
        the full-resolution ones."""
        ds = self.downsample
        _restore(self._painted, ds, *clean, *frame)
        if not caps:
            self._painted = self._painted[:0]
            return
        ends = np.array([(*c.a, *c.b, c.radius) for c in caps], dtype=np.float64)
        rgb = np.array([c.rgb for c in caps], dtype=np.float64)
        centre = (ds - 1) / 2.0  # a block's centre in full-resolution pixels, from its first pixel
        fx, fy, ppx, ppy = intrinsics
        # a block is drawn when the outline holds any of its pixels' centres: the outline grown by the distance
        # from a block's centre to its farthest pixel centre, in blocks
        grow = np.sqrt(2.0) * centre / ds
        low = np.array([fx / ds, fy / ds, (ppx - centre) / ds, (ppy - centre) / ds, grow])
        shading = np.array([*light.direction, light.ambient, light.diffuse])
        T = np.ascontiguousarray(T_cam_world[:3])
        n = _draw(ends, rgb, T, low, shading, self._low_z, self._ids, self._covered)
        _paint(self._covered[:n], self._low_z, self._ids, rgb, self._brighten, self._darken, ds, self._units, *frame)
        self._painted = self._covered[:n].copy()


@numba.njit(cache=True, nogil=True)
def _draw(ends, rgb, T, low, shading, low_z, ids, covered):  # pragma: no cover - compiled
    """Rasterises each capsule (rows of `ends`: a, b, radius in the world frame) into the low-resolution
    Z-buffer `low_z` and `ids` (capsule index + 1), and its shaded colour into `rgb`; each pixel it draws
    first into `covered` (row, column), whose count it returns."""
    fx, fy, ppx, ppy, grow = low[0], low[1], low[2], low[3], low[4]
    lx, ly, lz, ambient, diffuse = shading[0], shading[1], shading[2], shading[3], shading[4]
    h, w = low_z.shape
    n = 0
    for k in range(ends.shape[0]):
        a = np.empty(3)
        b = np.empty(3)
        for i in range(3):
            a[i] = T[i, 0] * ends[k, 0] + T[i, 1] * ends[k, 1] + T[i, 2] * ends[k, 2] + T[i, 3]
            b[i] = T[i, 0] * ends[k, 3] + T[i, 1] * ends[k, 4] + T[i, 2] * ends[k, 5] + T[i, 3]
        r = ends[k, 6]
        z_min = min(a[2], b[2]) - r
        if z_min <= 1e-3:
            continue  # reaching the camera plane: no overhead view has one
        ax, ay, az = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        length = np.sqrt(ax * ax + ay * ay + az * az)
        if length > 1e-9:
            ux, uy, uz = ax / length, ay / length, az / length
        else:
            ux, uy, uz = 0.0, 0.0, 1.0
        # per end: image centre, image radius, and where the ray through it meets the cylinder
        img = np.empty(4)
        radii = np.empty(2)
        zs = np.empty(2)
        for e in range(2):
            p = a if e == 0 else b
            x, y, zz = p[0], p[1], p[2]
            img[2 * e] = fx * x / zz + ppx
            img[2 * e + 1] = fy * y / zz + ppy
            radii[e] = max(fx, fy) * r / np.sqrt(zz * zz - r * r)
            norm = np.sqrt(x * x + y * y + zz * zz)
            cx, cy, cz = y * uz - zz * uy, zz * ux - x * uz, x * uy - y * ux
            sin_theta = np.sqrt(cx * cx + cy * cy + cz * cz) / norm  # |D × u|
            zs[e] = max(zz - r * (zz / norm) / max(sin_theta, 1e-6), 1e-3)
        ua, va, ub, vb = img[0], img[1], img[2], img[3]
        ra, rb = radii[0] + grow, radii[1] + grow
        c0 = max(0, int(np.floor(min(ua - ra, ub - rb))) - 1)
        c1 = min(w, int(np.ceil(max(ua + ra, ub + rb))) + 2)
        r0 = max(0, int(np.floor(min(va - ra, vb - rb))) - 1)
        r1 = min(h, int(np.ceil(max(va + ra, vb + rb))) + 2)
        if r0 >= r1 or c0 >= c1:
            continue
        # the surface normal facing the camera: the view direction's part across the axis, towards the camera
        mx, my, mz = (a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0, (a[2] + b[2]) / 2.0
        along = mx * ux + my * uy + mz * uz
        nx, ny, nz = ux * along - mx, uy * along - my, uz * along - mz
        norm = max(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-12)
        n_l = (
            (T[0, 0] * lx + T[1, 0] * ly + T[2, 0] * lz) * nx
            + (T[0, 1] * lx + T[1, 1] * ly + T[2, 1] * lz) * ny
            + (T[0, 2] * lx + T[1, 2] * ly + T[2, 2] * lz) * nz
        ) / norm
        shade = ambient + diffuse * max(0.0, n_l)
        for i in range(3):
            rgb[k, i] = min(255.0, np.rint(shade * rgb[k, i]))
        far = max(zs[0], zs[1], max(a[2], b[2]) - r)
        # 1/Z, not Z, is affine in the image; clamped to the nearest Z before the near end and to the far end
        # sphere's top beyond the far end (a steep link's image jumps there)
        du, dv = ub - ua, vb - va
        span2 = du * du + dv * dv
        ia, ib = 1.0 / zs[0], 1.0 / zs[1]
        slope = (ib - ia) / span2 if span2 > 1e-12 else 0.0
        inv_lo, inv_hi = 1.0 / far, 1.0 / z_min
        ra2, rb2 = ra * ra, rb * rb
        # the band's corners, across the projected axis from each end (a trapezoid)
        quad = np.empty((4, 2))
        if span2 > 1e-12:
            span = np.sqrt(span2)
            nu, nv = -dv / span, du / span
            quad[0, 0], quad[0, 1] = ua + nu * ra, va + nv * ra
            quad[1, 0], quad[1, 1] = ub + nu * rb, vb + nv * rb
            quad[2, 0], quad[2, 1] = ub - nu * rb, vb - nv * rb
            quad[3, 0], quad[3, 1] = ua - nu * ra, va - nv * ra
        for row in range(r0, r1):
            y = row - va
            # the row's columns that the discs or the band may reach (a pixel or two of margin), tested below
            lo, hi = np.inf, -np.inf
            for uc, vc, rr in ((ua, va, ra), (ub, vb, rb)):
                dy = row - vc
                if abs(dy) <= rr:
                    reach = np.sqrt(rr * rr - dy * dy)
                    lo, hi = min(lo, uc - reach), max(hi, uc + reach)
            if span2 > 1e-12:
                for e in range(4):
                    pu, pv, qu, qv = quad[e, 0], quad[e, 1], quad[(e + 1) % 4, 0], quad[(e + 1) % 4, 1]
                    if min(pv, qv) <= row <= max(pv, qv):
                        if qv == pv:
                            lo, hi = min(lo, pu, qu), max(hi, pu, qu)
                        else:
                            u = pu + (row - pv) * (qu - pu) / (qv - pv)
                            lo, hi = min(lo, u), max(hi, u)
            if not lo <= hi:
                continue
            for col in range(max(c0, int(np.floor(lo)) - 1), min(c1, int(np.ceil(hi)) + 2)):
                x = col - ua
                inside = x * x + y * y <= ra2 or (col - ub) ** 2 + (row - vb) ** 2 <= rb2
                if not inside and span2 > 1e-12:
                    s = (x * du + y * dv) / span2
                    if 0.0 <= s <= 1.0:
                        across = (x * dv - y * du) ** 2 / span2
                        half = ra + s * (rb - ra)
                        inside = across <= half * half
                if not inside:
                    continue
                inv = ia + (x * du + y * dv) * slope
                depth = np.float32(1.0 / min(max(inv, inv_lo), inv_hi))
                if depth < low_z[row, col]:
                    if low_z[row, col] == np.inf:
                        covered[n, 0], covered[n, 1] = row, col
                        n += 1
                    low_z[row, col] = depth
                    ids[row, col] = k + 1
    return n


@numba.njit(cache=True, nogil=True)
def _paint(covered, low_z, ids, rgb, brighten, darken, ds, units, color, z, depth):  # pragma: no cover - compiled
    """Paints each `covered` low-resolution pixel (row, column) as a ds×ds block of the frame where nearer than
    its `z`, and leaves the low-resolution buffers clear (inf, 0) for the next frame."""
    for i in range(covered.shape[0]):
        row, col = covered[i, 0], covered[i, 1]
        t = low_z[row, col]
        which = ids[row, col] - 1
        value = t * units
        d16 = np.uint16(np.rint(value)) if value < 65535.0 else np.uint16(0)
        s0 = _noisy(rgb[which, 0], brighten[row, col, 0], darken[row, col, 0])
        s1 = _noisy(rgb[which, 1], brighten[row, col, 1], darken[row, col, 1])
        s2 = _noisy(rgb[which, 2], brighten[row, col, 2], darken[row, col, 2])
        for fr in range(row * ds, row * ds + ds):
            for fc in range(col * ds, col * ds + ds):
                if t < z[fr, fc]:
                    z[fr, fc] = t
                    depth[fr, fc] = d16
                    color[fr, fc, 0] = s0
                    color[fr, fc, 1] = s1
                    color[fr, fc, 2] = s2
        low_z[row, col] = np.inf
        ids[row, col] = 0


@numba.njit(cache=True, nogil=True)
def _restore(blocks, ds, clean_color, clean_z, clean_depth, color, z, depth):  # pragma: no cover - compiled
    """Copies the ds×ds `blocks` (row, column) of the clean image into the frame."""
    for i in range(blocks.shape[0]):
        for fr in range(blocks[i, 0] * ds, blocks[i, 0] * ds + ds):
            for fc in range(blocks[i, 1] * ds, blocks[i, 1] * ds + ds):
                z[fr, fc] = clean_z[fr, fc]
                depth[fr, fc] = clean_depth[fr, fc]
                for c in range(3):
                    color[fr, fc, c] = clean_color[fr, fc, c]


@numba.njit(cache=True, inline="always")
def _noisy(value, add, take):  # pragma: no cover - compiled
    """A colour channel plus the noise it adds, then minus what it takes, each saturating as uint8."""
    c = min(int(value) + int(add), 255) - int(take)
    return np.uint8(max(c, 0))
