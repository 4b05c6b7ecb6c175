"""Moving capsules (arm links, fingers) ray-cast in blocks: they are most of the pixels that change between
frames, so they are cast at 1/downsample resolution, one ray through each block's centre, in one compiled
loop (numba; in numpy the arms were a fifth of the simulator's time).

A block is drawn when the ray through its centre passes within r + δ of the capsule's axis segment, δ being
how far apart the rays through a block's centre and its farthest pixel centre get at the capsule's far end:
so every pixel whose own ray meets the capsule lies in a drawn block, and a drawn block is at most one block
from the capsule's exact image. Where the centre ray meets the capsule itself, the block takes that hit's Z
(exact, like `raycast`) and its Lambert shade; at the rim (within δ only) it takes the grown capsule's.
Candidate blocks per row come from a bound on the image (f·R·√(1 + |m|²)/(z − R) around each end's
projection m, and the band between them), so a slanted link costs its image, not its bounding rectangle.

Blocks are resolved against the pass's own Z-buffer (overlapping links) and then painted as
downsample×downsample pixels of the frame where nearer than its Z, with the fixed colour noise of the block's
centre pixel.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np

from sim.camera.raycast import Light
from sim.world import Capsule


class BlockCast:
    """The capsule pass of one camera: its low-resolution Z-buffer, capsule ids and shades (inf, 0 between
    frames), the colour noise at the centre of each downsample×downsample block (what it adds, what it takes),
    and the blocks the last frame painted."""

    def __init__(
        self, size: tuple[int, int], downsample: int, noise_u8: tuple[np.ndarray, np.ndarray], depth_scale: float
    ) -> None:
        h, w = size
        if h % downsample or w % downsample:
            raise ValueError(f"image {w}×{h} is not divisible by the downsample {downsample}")
        self.downsample = downsample
        self._low_z = np.full((h // downsample, w // downsample), np.inf, np.float32)
        self._ids = np.zeros((h // downsample, w // downsample), np.int32)
        self._shade = np.zeros((h // downsample, w // downsample), np.float32)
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
        if not caps:
            _restore(self._painted, self._low_z, ds, *clean, *frame)
            self._painted = self._painted[:0]
            return
        ends = np.array([(*c.a, *c.b, c.radius) for c in caps], dtype=np.float64)
        rgb = np.array([c.rgb for c in caps], dtype=np.float64)
        centre = (ds - 1) / 2.0  # a block's centre in full-resolution pixels, from its first pixel
        fx, fy, ppx, ppy = intrinsics
        # a block's farthest pixel centre from its centre, in low-resolution pixels
        reach = np.sqrt(2.0) * centre / ds
        low = np.array([fx / ds, fy / ds, (ppx - centre) / ds, (ppy - centre) / ds, reach])
        T = np.ascontiguousarray(T_cam_world[:3])
        # the light in the camera frame: n_cam · (R l) = n_world · l
        light_cam = T[:, :3] @ np.asarray(light.direction, dtype=np.float64)
        shading = np.array([*light_cam, light.ambient, light.diffuse])
        n = _draw(ends, T, low, shading, self._low_z, self._ids, self._shade, self._covered)
        _restore(self._painted, self._low_z, ds, *clean, *frame)  # the blocks this frame does not paint again
        _paint(
            self._covered[:n], self._low_z, self._ids, self._shade, rgb, self._brighten, self._darken, ds,
            self._units, *clean, *frame,
        )  # fmt: skip
        self._painted = self._covered[:n].copy()


@numba.njit(cache=True, nogil=True, inline="always")
def _hit(dx, dy, dz, ox, oy, oz, ux, uy, uz, o_u, length, perp, oo_a, oo_b):  # pragma: no cover - compiled
    """Ray parameter t of the ray t·d's first hit with a capsule around the segment a + s·u, 0 ≤ s ≤ length
    (inf: a miss), from the ray's origin relative to a (o), o·u, and per radius R: |o − (o·u)u|² − R² and
    |o − s·u|² − R² at each end. The ray enters the infinite cylinder first; otherwise the end sphere on the
    side it enters beyond is what it meets first."""
    dd = dx * dx + dy * dy + dz * dz
    du = dx * ux + dy * uy + dz * uz
    do = dx * ox + dy * oy + dz * oz
    aq = dd - du * du
    if aq > 1e-12:
        dm = do - o_u * du
        disc = dm * dm - aq * perp
        if disc < 0.0:
            return np.inf  # misses the infinite cylinder, and so the capsule inside it
        t = (-dm - np.sqrt(disc)) / aq
        s = o_u + t * du
        if 0.0 <= s <= length:
            return t if t > 0.0 else np.inf
        far_end = s > length
    else:  # the ray runs along the axis: it meets the nearer end sphere
        far_end = du < 0.0
    if far_end:
        do -= length * du
        oo = oo_b
    else:
        oo = oo_a
    disc = do * do - dd * oo
    if disc < 0.0:
        return np.inf
    t = (-do - np.sqrt(disc)) / dd
    return t if t > 0.0 else np.inf


@numba.njit(cache=True, nogil=True)
def _draw(ends, T, low, shading, low_z, ids, shades, covered):  # pragma: no cover - compiled
    """Casts each capsule (rows of `ends`: a, b, radius in the world frame) into the low-resolution Z-buffer
    `low_z`, `ids` (capsule index + 1) and `shades`; each block it draws first goes into `covered` (row,
    column), whose count it returns."""
    fx, fy, ppx, ppy, reach = low[0], low[1], low[2], low[3], low[4]
    lx, ly, lz, ambient, diffuse = shading[0], shading[1], shading[2], shading[3], shading[4]
    h, w = low_z.shape
    inv_fx, inv_fy = 1.0 / fx, 1.0 / fy
    n = 0
    a = np.empty(3)
    b = np.empty(3)
    quad = np.empty((4, 2))
    for k in range(ends.shape[0]):
        for i in range(3):
            a[i] = T[i, 0] * ends[k, 0] + T[i, 1] * ends[k, 1] + T[i, 2] * ends[k, 2] + T[i, 3]
            b[i] = T[i, 0] * ends[k, 3] + T[i, 1] * ends[k, 4] + T[i, 2] * ends[k, 5] + T[i, 3]
        r = ends[k, 6]
        # rays through a block's centre and through its farthest pixel centre are at most this far apart at
        # the capsule's far end
        grown = r + reach / min(fx, fy) * (max(a[2], b[2]) + r)
        near = min(a[2], b[2]) - grown
        if near <= 1e-3:
            continue  # reaching the camera plane: no overhead view has one
        ax, ay, az = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        length = np.sqrt(ax * ax + ay * ay + az * az)
        if length > 1e-9:
            ux, uy, uz = ax / length, ay / length, az / length
        else:
            ux, uy, uz, length = 0.0, 0.0, 1.0, 0.0
        # the ray's origin (the camera centre) relative to a, and the terms of `_hit` per radius
        ox, oy, oz = -a[0], -a[1], -a[2]
        o_u = ox * ux + oy * uy + oz * uz
        px, py, pz = ox - o_u * ux, oy - o_u * uy, oz - o_u * uz
        off_axis = px * px + py * py + pz * pz
        from_a = ox * ox + oy * oy + oz * oz
        bx, by, bz = ox - length * ux, oy - length * uy, oz - length * uz
        from_b = bx * bx + by * by + bz * bz
        perp_r, oo_a_r, oo_b_r = off_axis - r * r, from_a - r * r, from_b - r * r
        perp_g, oo_a_g, oo_b_g = off_axis - grown * grown, from_a - grown * grown, from_b - grown * grown
        # the image lies within `half` px of the projected axis (a sphere of radius R whose centre projects to
        # m reaches at most f·R·√(1 + |m|²)/(z − R) px from that projection; |m| and 1/z peak at an end)
        ua, va = fx * a[0] / a[2] + ppx, fy * a[1] / a[2] + ppy
        ub, vb = fx * b[0] / b[2] + ppx, fy * b[1] / b[2] + ppy
        m2 = max((a[0] / a[2]) ** 2 + (a[1] / a[2]) ** 2, (b[0] / b[2]) ** 2 + (b[1] / b[2]) ** 2)
        half = max(fx, fy) * grown * np.sqrt(1.0 + m2) / near + 0.5
        r0 = max(0, int(np.floor(min(va, vb) - half)))
        r1 = min(h, int(np.ceil(max(va, vb) + half)) + 1)
        if r0 >= r1:
            continue
        # the band's corners: `half` across the projected axis from each end
        du, dv = ub - ua, vb - va
        span = np.sqrt(du * du + dv * dv)
        nu, nv = (-dv / span, du / span) if span > 1e-9 else (0.0, 0.0)
        quad[0, 0], quad[0, 1] = ua + nu * half, va + nv * half
        quad[1, 0], quad[1, 1] = ub + nu * half, vb + nv * half
        quad[2, 0], quad[2, 1] = ub - nu * half, vb - nv * half
        quad[3, 0], quad[3, 1] = ua - nu * half, va - nv * half
        for row in range(r0, r1):
            # the row's columns within `half` of the projected axis segment: the end discs and the band
            lo, hi = np.inf, -np.inf
            for uc, vc in ((ua, va), (ub, vb)):
                dy = row - vc
                if abs(dy) <= half:
                    x = np.sqrt(half * half - dy * dy)
                    lo, hi = min(lo, uc - x), max(hi, uc + x)
            if span > 1e-9:
                for e in range(4):
                    pu, pv, qu, qv = quad[e, 0], quad[e, 1], quad[(e + 1) % 4, 0], quad[(e + 1) % 4, 1]
                    if min(pv, qv) <= row <= max(pv, qv):
                        if qv == pv:
                            lo, hi = min(lo, pu, qu), max(hi, pu, qu)
                        else:
                            c = pu + (row - pv) * (qu - pu) / (qv - pv)
                            lo, hi = min(lo, c), max(hi, c)
            if not lo <= hi:
                continue
            y = (row - ppy) * inv_fy
            for col in range(max(0, int(np.floor(lo))), min(w, int(np.ceil(hi)) + 1)):
                x = (col - ppx) * inv_fx
                # the capsule itself, and failing that (the rim) the grown one
                t, radius = _hit(x, y, 1.0, ox, oy, oz, ux, uy, uz, o_u, length, perp_r, oo_a_r, oo_b_r), r
                if t == np.inf:
                    t, radius = _hit(x, y, 1.0, ox, oy, oz, ux, uy, uz, o_u, length, perp_g, oo_a_g, oo_b_g), grown
                if not t < low_z[row, col]:
                    continue
                # the surface normal there: from the nearest axis point to the hit
                px, py, pz = t * x - a[0], t * y - a[1], t - a[2]
                s = min(max(px * ux + py * uy + pz * uz, 0.0), length)
                n_l = ((px - s * ux) * lx + (py - s * uy) * ly + (pz - s * uz) * lz) / radius
                if low_z[row, col] == np.inf:
                    covered[n, 0], covered[n, 1] = row, col
                    n += 1
                low_z[row, col] = np.float32(t)  # the ray's Z: its direction has a Z of 1
                ids[row, col] = k + 1
                shades[row, col] = ambient + diffuse * max(0.0, n_l)
    return n


@numba.njit(cache=True, nogil=True)
def _paint(
    covered, low_z, ids, shades, rgb, brighten, darken, ds, units, clean_color, clean_z, clean_depth, color, z, depth
):  # pragma: no cover - compiled
    """Paints each `covered` low-resolution pixel (row, column) as a ds×ds block of the frame: the capsule where
    nearer than the clean image, the clean image elsewhere. Leaves the low-resolution buffers clear (inf, 0)
    for the next frame."""
    for i in range(covered.shape[0]):
        row, col = covered[i, 0], covered[i, 1]
        t = low_z[row, col]
        which = ids[row, col] - 1
        value = t * units
        d16 = np.uint16(np.rint(value)) if value < 65535.0 else np.uint16(0)
        shade = shades[row, col]
        s0 = _noisy(shade * rgb[which, 0], brighten[row, col, 0], darken[row, col, 0])
        s1 = _noisy(shade * rgb[which, 1], brighten[row, col, 1], darken[row, col, 1])
        s2 = _noisy(shade * rgb[which, 2], brighten[row, col, 2], darken[row, col, 2])
        for fr in range(row * ds, row * ds + ds):
            for fc in range(col * ds, col * ds + ds):
                if t < clean_z[fr, fc]:
                    z[fr, fc] = t
                    depth[fr, fc] = d16
                    color[fr, fc, 0] = s0
                    color[fr, fc, 1] = s1
                    color[fr, fc, 2] = s2
                else:
                    z[fr, fc] = clean_z[fr, fc]
                    depth[fr, fc] = clean_depth[fr, fc]
                    color[fr, fc, 0] = clean_color[fr, fc, 0]
                    color[fr, fc, 1] = clean_color[fr, fc, 1]
                    color[fr, fc, 2] = clean_color[fr, fc, 2]
        low_z[row, col] = np.inf
        ids[row, col] = 0


@numba.njit(cache=True, nogil=True)
def _restore(blocks, low_z, ds, clean_color, clean_z, clean_depth, color, z, depth):  # pragma: no cover
    """Copies the ds×ds `blocks` (row, column) of the clean image into the frame, but for those this frame
    paints (finite `low_z`): painting writes every pixel of its blocks."""
    for i in range(blocks.shape[0]):
        if low_z[blocks[i, 0], blocks[i, 1]] < np.inf:
            continue
        for fr in range(blocks[i, 0] * ds, blocks[i, 0] * ds + ds):
            for fc in range(blocks[i, 1] * ds, blocks[i, 1] * ds + ds):
                z[fr, fc] = clean_z[fr, fc]
                depth[fr, fc] = clean_depth[fr, fc]
                for c in range(3):
                    color[fr, fc, c] = clean_color[fr, fc, c]


@numba.njit(cache=True, inline="always")
def _noisy(value, add, take):  # pragma: no cover - compiled
    """A shaded colour channel (rounded, at most 255), plus the noise it adds, then minus what it takes, each
    saturating as uint8."""
    c = min(int(min(np.rint(value), 255.0)) + int(add), 255) - int(take)
    return np.uint8(max(c, 0))
