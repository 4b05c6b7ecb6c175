"""The overhead RGB-D camera: per-pixel ray casting of the world's shapes into colour and Z16 depth.

The table and the fixed bodies (objects not held) are drawn once into a cached layer (colour, float Z, Z16),
redrawn when one of them changes. Each frame starts from it and casts only the moving bodies, each within the
pixel rectangle its bounding box projects to, against a float Z-buffer. Depth is exact up to its 1 mm
quantization there, so deprojecting a pixel with its depth gives the point its ray hit. Moving capsules (arm
links, fingers) are cast a ray per 2×2 block instead (sim/camera/blockcast.py), exact at each block's
centre.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import lru_cache

import cv2
import numpy as np

from common.messages import CameraIntrinsics
from sim.camera.blockcast import BlockCast
from sim.camera.capsules import cast_capsules, footprints
from sim.camera.config import CameraConfig
from sim.camera.raycast import Light, Rays, cast
from sim.world import Body, Capsule, TableTop, WorldState, invert_pose
from sim.world.bodies import RGB

Rect = tuple[int, int, int, int]  # row0, row1, col0, col1 (half-open, full-resolution pixels)
# the 8 corners of a bounding box (lo, hi): which of lo (0) or hi (1) each coordinate takes
_CORNERS = np.array([[(i >> 2) & 1, (i >> 1) & 1, i & 1] for i in range(8)])


def camera_pose(position, look_at, image_up) -> np.ndarray:
    """T_world_cam for a camera at `position` looking at `look_at`, `image_up` pointing to the image's top.

    Camera axes as librealsense has them: x right, y down, z forward (the viewing direction).
    """
    z = np.subtract(look_at, position).astype(float)
    z /= np.linalg.norm(z)
    up = np.asarray(image_up, dtype=float)
    y = -(up - (up @ z) * z)
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    T[:3, 3] = position
    return T


class _Layer:
    """A rendered image: colour (RGB uint8), float Z (m, inf = nothing) and Z16."""

    def __init__(self, color: np.ndarray, z: np.ndarray, depth: np.ndarray) -> None:
        self.color, self.z, self.depth = color, z, depth


class RgbdCamera:
    """Renders `WorldState`s as (colour RGB uint8 H×W×3, depth Z16 uint16 H×W) from its configured pose."""

    def __init__(self, config: CameraConfig, base_poses: Mapping[str, np.ndarray]) -> None:
        self.config = config
        sh = config.shading
        self.T_world_cam = camera_pose(config.position_m, config.look_at_m, config.image_up)
        self._T_cam_world = invert_pose(self.T_world_cam)
        self._base_poses = {p: np.asarray(T, dtype=float).copy() for p, T in base_poses.items()}
        light = np.asarray(sh.light, dtype=float) / np.linalg.norm(sh.light)
        self._light = Light((float(light[0]), float(light[1]), float(light[2])), sh.ambient, sh.diffuse)
        self._centre = (float(self.T_world_cam[0, 3]), float(self.T_world_cam[1, 3]), float(self.T_world_cam[2, 3]))
        self._grids = {1: self._ray_grid(1)}
        noise = np.random.default_rng(sh.seed).normal(0.0, sh.noise_rgb, (config.height, config.width, 3))
        self._noise = np.clip(np.rint(noise), -127, 127).astype(np.float32)
        # the noise of the capsule pass split into what it adds and what it takes (uint8)
        self._noise_u8 = (np.maximum(self._noise, 0).astype(np.uint8), np.maximum(-self._noise, 0).astype(np.uint8))
        # the capsule pass: Z-buffer (kept at inf between frames) and colour (RGBX) of its ray grid
        self._scratch = (
            np.full(config.height * config.width, np.inf, np.float32),
            np.zeros((config.height * config.width, 4), np.uint8),
        )
        # the moving capsules, cast a ray per capsule_downsample × capsule_downsample block
        self._blocks = BlockCast(
            (config.height, config.width), sh.capsule_downsample, self._noise_u8, config.depth_scale
        )
        self._table: tuple[TableTop, _Layer] | None = None
        self._fixed: tuple[tuple[TableTop, tuple[Body, ...]], _Layer] | None = None
        # the last frame, reused: each frame restores what the last one drew over from the fixed layer (the capsule
        # pass the blocks it painted, the other moving bodies their rectangles `_dirty`)
        shape = (config.height, config.width)
        self._frame = _Layer(np.empty((*shape, 3), np.uint8), np.empty(shape, np.float32), np.empty(shape, np.uint16))
        self._dirty: list[Rect] = []
        self._last: WorldState | None = None

    @property
    def intrinsics(self) -> CameraIntrinsics:
        c = self.config
        return CameraIntrinsics(width=c.width, height=c.height, fx=c.fx, fy=c.fy, ppx=c.ppx, ppy=c.ppy, model="none")

    @property
    def depth_scale(self) -> float:
        return self.config.depth_scale

    def T_base_cam(self, pair: str) -> np.ndarray:
        """Camera → base frame of `pair` (eq. object_position_transform's ᴮT_C), 4×4."""
        if pair not in self._base_poses:
            raise KeyError(f"no base pose for pair {pair!r}; the camera knows {sorted(self._base_poses)}")
        return invert_pose(self._base_poses[pair]) @ self.T_world_cam

    def render(self, state: WorldState, *, copy: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Colour (RGB uint8, H×W×3) and aligned depth (uint16 Z in depth_scale units, 0 = no data).

        With copy=False they are the camera's own buffers, read-only and valid until the next render: for a
        caller that encodes the frame at once (a fresh 1.5 MB pair per frame costs more than casting the arms).
        """
        frame = self._frame
        if self._last is not None and (self._last.table, self._last.fixed, self._last.moving) == (
            state.table, state.fixed, state.moving
        ):  # fmt: skip
            return self._out(copy)
        base = self._fixed_layer(state)
        for r0, r1, c0, c1 in self._dirty:
            for mine, clean in ((frame.z, base.z), (frame.color, base.color), (frame.depth, base.depth)):
                mine[r0:r1, c0:c1] = clean[r0:r1, c0:c1]
        # the capsule pass puts back the blocks its last frame painted, then casts and paints the capsules
        c = self.config
        caps = [b for b in state.moving if isinstance(b, Capsule)]
        layers = ((frame.color, frame.z, frame.depth), (base.color, base.z, base.depth))
        self._blocks.draw(caps, self._T_cam_world, (c.fx, c.fy, c.ppx, c.ppy), self._light, *layers)
        drawn = [rect for b in state.moving if not isinstance(b, Capsule) and (rect := self._draw(b, frame))]
        for r0, r1, c0, c1 in drawn:
            frame.depth[r0:r1, c0:c1] = self._to_z16(frame.z[r0:r1, c0:c1])
        self._dirty = drawn
        self._last = state
        return self._out(copy)

    def _out(self, copy: bool) -> tuple[np.ndarray, np.ndarray]:
        color, depth = self._frame.color, self._frame.depth
        if copy:
            return color.copy(), depth.copy()
        color, depth = color.view(), depth.view()
        color.flags.writeable = depth.flags.writeable = False
        return color, depth

    def _fixed_layer(self, state: WorldState) -> _Layer:
        key = (state.table, state.fixed)
        if self._fixed is not None and self._fixed[0] == key:
            return self._fixed[1]
        table = self._table_layer(state.table)
        layer = _Layer(table.color.copy(), table.z.copy(), table.depth.copy())
        for body in state.fixed:
            if not isinstance(body, Capsule):
                self._draw(body, layer)
        self._draw_capsules([b for b in state.fixed if isinstance(b, Capsule)], layer)
        layer.depth = self._to_z16(layer.z)
        self._fixed = (key, layer)
        self._frame.color[:], self._frame.z[:], self._frame.depth[:] = layer.color, layer.z, layer.depth
        self._dirty = []
        return layer

    def _table_layer(self, table: TableTop) -> _Layer:
        if self._table is not None and self._table[0] == table:
            return self._table[1]
        c = self.config
        shape = (c.height, c.width)
        layer = _Layer(np.empty((*shape, 3), np.uint8), np.full(shape, np.inf, np.float32), np.zeros(shape, np.uint16))
        layer.color[:] = c.shading.background_rgb
        whole = (0, c.height, 0, c.width)
        self._composite(whole, *cast(table, self._rays(1, whole), self._light), np.float32(table.rgb), layer)
        self._table = (table, layer)
        return layer

    def _draw(self, body: Body, layer: _Layer) -> Rect | None:
        rect = self._rect(body, 1)
        if rect is not None:
            t, shade = cast(body, self._rays(1, rect), self._light)  # type: ignore[arg-type]
            self._composite(rect, t, shade, np.float32(body.rgb), layer)
        return rect

    def _draw_capsules(self, caps: Sequence[Capsule], layer: _Layer) -> None:
        """Ray-casts capsules (fixed ones: drawn once) over their footprints, resolves their overlaps and
        shades them there, then draws them into `layer`'s colour and Z."""
        if not caps:
            return
        c = self.config
        grid, width = self._grids[1]
        fp = footprints(caps, self._T_cam_world, (c.fx, c.fy, c.ppx, c.ppy), 1, (c.height, width))
        t, shade = cast_capsules(caps, fp, grid, self._centre, self._light)
        hit = np.flatnonzero(t < np.inf)  # nan (a miss) compares False
        idx, which, t, shade = fp.idx.take(hit), fp.which.take(hit), t.take(hit), shade.take(hit)
        z, color = self._scratch
        np.fmin.at(z, idx, t)
        won = t == z[idx]
        lut = _shade_table(tuple(cap.rgb for cap in caps))
        level = np.rint(shade[won] * 255.0).astype(np.intp)
        color.view(np.uint32)[idx[won], 0] = lut.take(which[won] * 256 + level)  # a pixel's RGBX as one word
        z2, color2 = z.reshape(-1, width), color.reshape(-1, width, 4)
        brighten, darken = self._noise_u8
        for r0, r1, c0, c1 in _merge(list(filter(None, fp.rects))):
            block = np.s_[r0:r1, c0:c1]
            rgb = cv2.cvtColor(color2[block], cv2.COLOR_RGBA2RGB)
            rgb = cv2.subtract(cv2.add(rgb, brighten[block]), darken[block])
            self._paint((r0, r1, c0, c1), z2[block], rgb, layer)
        z[idx] = np.inf  # leave the scratch Z-buffer clear for the next frame

    def _paint(
        self, rect: Rect, t: np.ndarray, rgb: np.ndarray, layer: _Layer, depth: np.ndarray | None = None
    ) -> None:
        """Writes hits nearer than the Z-buffer into it and their colour (and Z16 `depth`, if given) into the
        image."""
        r0, r1, c0, c1 = rect
        z = layer.z[r0:r1, c0:c1]
        nearer = (t < z).view(np.uint8)  # nan (a miss) compares False
        np.fmin(z, t, out=z)
        cv2.copyTo(rgb, nearer, layer.color[r0:r1, c0:c1])  # in place, much faster than np.copyto
        if depth is not None:
            cv2.copyTo(depth, nearer, layer.depth[r0:r1, c0:c1])

    def _composite(self, rect: Rect, t: np.ndarray, shade: np.ndarray, rgb: np.ndarray, layer: _Layer) -> None:
        """Writes hits nearer than the Z-buffer into it and their shaded, noisy colour into the image."""
        r0, r1, c0, c1 = rect
        color = shade[..., np.newaxis] * rgb + self._noise[r0:r1, c0:c1]
        np.clip(color, 0.0, 255.0, out=color)
        self._paint(rect, t, color.astype(np.uint8), layer)

    def _to_z16(self, z: np.ndarray) -> np.ndarray:
        units = z * np.float32(1.0 / self.config.depth_scale)
        units[~(units < 65535.0)] = 0.0  # nothing hit (inf) or out of Z16 range: no data
        return np.rint(units).astype(np.uint16)

    def _rect(self, body: Body, scale: int) -> Rect | None:
        return self._rects([body], scale)[0]

    def _rects(self, bodies: Sequence[Body], scale: int) -> list[Rect | None]:
        """Pixel rectangles (aligned to `scale`) that the bodies' bounding boxes project into (None: off-image)."""
        c = self.config
        bounds = np.array([b.bounds() for b in bodies])  # (n, 2, 3): lo, hi
        corners = bounds[:, _CORNERS, [0, 1, 2]]  # (n, 8, 3)
        p = corners @ self._T_cam_world[:3, :3].T + self._T_cam_world[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = c.fx * p[..., 0] / p[..., 2] + c.ppx
            v = c.fy * p[..., 1] / p[..., 2] + c.ppy
        with np.errstate(invalid="ignore"):
            cols = np.stack([np.floor(u.min(axis=1)) - 1, np.ceil(u.max(axis=1)) + 2], axis=1)
            rows = np.stack([np.floor(v.min(axis=1)) - 1, np.ceil(v.max(axis=1)) + 2], axis=1)
        behind = np.any(p[..., 2] <= 1e-6, axis=1)  # reaches behind the camera: cast everywhere
        rects: list[Rect | None] = []
        for (c0, c1), (r0, r1), whole in zip(cols.tolist(), rows.tolist(), behind.tolist(), strict=True):
            if whole:
                c0, c1, r0, r1 = 0, c.width, 0, c.height
            c0, r0 = max(0, int(c0) // scale * scale), max(0, int(r0) // scale * scale)
            c1, r1 = min(c.width, -(-int(c1) // scale) * scale), min(c.height, -(-int(r1) // scale) * scale)
            rects.append((r0, r1, c0, c1) if r0 < r1 and c0 < c1 else None)
        return rects

    def _rays(self, scale: int, rect: Rect) -> Rays:
        r0, r1, c0, c1 = rect
        grid, width = self._grids[scale]
        rows = grid.reshape(5, -1, width)[:, r0 // scale : r1 // scale, c0 // scale : c1 // scale]
        return Rays(self._centre, *rows)

    def _ray_grid(self, scale: int) -> tuple[np.ndarray, int]:
        """(5, n) rows D_x, D_y, D_z, D·D, D·light (world frame) over the centres of scale×scale pixel blocks."""
        c = self.config
        u = np.arange(c.width // scale) * scale + (scale - 1) / 2.0
        v = np.arange(c.height // scale) * scale + (scale - 1) / 2.0
        x = ((u - c.ppx) / c.fx)[np.newaxis, :]
        y = ((v - c.ppy) / c.fy)[:, np.newaxis]
        R = self.T_world_cam[:3, :3]
        d = [R[k, 0] * x + R[k, 1] * y + R[k, 2] for k in range(3)]
        L = self._light.direction
        rows = [*d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2], d[0] * L[0] + d[1] * L[1] + d[2] * L[2]]
        return np.stack([r.ravel() for r in rows]).astype(np.float32), c.width // scale


@lru_cache(maxsize=64)
def _shade_table(rgbs: tuple[RGB, ...]) -> np.ndarray:
    """Each colour at every shade level (1/255 steps) as RGBX words, flat: entry k·256 + level, looked up
    rather than computed per pixel."""
    levels = np.arange(256, dtype=np.float32)[np.newaxis, :, np.newaxis] / 255.0
    rgb = np.rint(levels * np.array(rgbs, np.float32)[:, np.newaxis]).astype(np.uint8)
    rgbx = np.concatenate([rgb, np.zeros((*rgb.shape[:2], 1), np.uint8)], axis=2)
    return np.ascontiguousarray(rgbx).view(np.uint32).reshape(-1)


def _merge(rects: list[Rect]) -> list[Rect]:
    """Groups overlapping rectangles into their bounding rectangles (each pixel is composited once)."""
    merged = list(rects)
    changed = True
    while changed:
        changed = False
        for i in range(len(merged)):
            for j in range(i + 1, len(merged)):
                a, b = merged[i], merged[j]
                if a[0] < b[1] and b[0] < a[1] and a[2] < b[3] and b[2] < a[3]:
                    merged[i] = (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))
                    del merged[j]
                    changed = True
                    break
            if changed:
                break
    return merged


class FrameClock:
    """Frame times at a fixed rate from `t0_s`: `due(t_s)` is True once per frame period (missed ones skipped)."""

    def __init__(self, rate_hz: float, t0_s: float = 0.0) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"frame rate must be finite and > 0 Hz, got {rate_hz!r}")
        self._period = 1.0 / rate_hz
        self._t0 = t0_s
        self._next = 0

    def due(self, t_s: float) -> bool:
        k = math.floor((t_s - self._t0) / self._period + 1e-9)
        if k < self._next:
            return False
        self._next = k + 1
        return True
