"""All capsules of a frame (arm links, fingers, lying tubes) ray-cast in one flat vectorized pass.

Each capsule's pixels are its footprint on a (possibly downsampled) ray grid: per grid row, the columns within
the bound of its projected radius of its projected axis, a band a little wider than the capsule's image and
far narrower than its bounding rectangle for a slanted link. The footprints are concatenated so that the ~55
array operations of a capsule hit run once per frame instead of once per capsule. The math is
`raycast._capsule`'s with per-pixel capsule parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sim.camera.raycast import Light
from sim.world import Capsule

# columns of the per-capsule parameter table
_OX, _OY, _OZ, _UX, _UY, _UZ, _OU, _PERP, _OA, _LEN, _OB, _OL, _UL, _INVR = range(14)


def _parameters(cap: Capsule, c: tuple[float, float, float], light: Light) -> list[float]:
    ux, uy, uz = (cap.b[k] - cap.a[k] for k in range(3))
    length = math.sqrt(ux * ux + uy * uy + uz * uz)
    if length < 1e-9:
        ux, uy, uz, length = 0.0, 0.0, 1.0, 0.0
    else:
        ux, uy, uz = ux / length, uy / length, uz / length
    ox, oy, oz = c[0] - cap.a[0], c[1] - cap.a[1], c[2] - cap.a[2]
    o_u = ox * ux + oy * uy + oz * uz
    rr = cap.radius**2
    lx, ly, lz = light.direction
    return [
        ox, oy, oz, ux, uy, uz, o_u,
        (ox - o_u * ux) ** 2 + (oy - o_u * uy) ** 2 + (oz - o_u * uz) ** 2 - rr,
        ox * ox + oy * oy + oz * oz - rr,
        length,
        (ox - length * ux) ** 2 + (oy - length * uy) ** 2 + (oz - length * uz) ** 2 - rr,
        ox * lx + oy * ly + oz * lz,
        ux * lx + uy * ly + uz * lz,
        1.0 / cap.radius,
    ]  # fmt: skip


class Footprints:
    """Grid pixels that may see each capsule, capsule by capsule: flat grid index, capsule index, and per
    capsule its pixel count and bounding rectangle in grid pixels (row0, row1, col0, col1; None: no pixel)."""

    def __init__(
        self, idx: np.ndarray, which: np.ndarray, sizes: np.ndarray, rects: list[tuple[int, int, int, int] | None]
    ) -> None:
        self.idx, self.which, self.sizes, self.rects = idx, which, sizes, rects


def footprints(
    caps: Sequence[Capsule],
    T_cam_world: np.ndarray,
    intrinsics: tuple[float, float, float, float],
    scale: int,
    grid_shape: tuple[int, int],
) -> Footprints:
    """The pixels of the 1/scale ray grid (pixel centres) that can see each capsule.

    A sphere of radius r whose centre projects to m = (x/z, y/z) reaches at most f·r·√(1+|m|²)/(z − r) px from
    that projection; along the axis |m| peaks and z bottoms out at an end, so that bound at the ends holds the
    whole capsule within a band around its projected axis. A row's span covers the part of the axis within
    the band's half-width of the row, widened by it. A capsule reaching near the camera plane gets every pixel.
    """
    fx, fy, ppx, ppy = intrinsics
    rows_n, cols_n = grid_shape
    ends = np.array([(cap.a, cap.b) for cap in caps], dtype=np.float64) @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    radius = np.array([cap.radius for cap in caps])
    z = ends[..., 2]
    near = z.min(axis=1) - radius
    ok = near > 1e-3
    zs = np.where(ok[:, None], z, 1.0)
    mx, my = ends[..., 0] / zs, ends[..., 1] / zs
    half = max(fx, fy) * radius * np.sqrt(1.0 + (mx * mx + my * my).max(axis=1)) / np.where(ok, near, 1.0)
    # grid coordinates: grid pixel k's centre is full-resolution pixel k·scale + (scale − 1)/2
    u = (fx * mx + ppx - (scale - 1) / 2) / scale
    v = (fy * my + ppy - (scale - 1) / 2) / scale
    half = half / scale + 0.05  # + a margin for rounding
    top = np.where(ok, np.ceil(v.min(axis=1) - half), 0).clip(0, rows_n).astype(np.intp)
    bottom = np.where(ok, np.floor(v.max(axis=1) + half) + 1, rows_n).clip(0, rows_n).astype(np.intp)
    counts = np.maximum(bottom - top, 0)
    cap_of_row = np.repeat(np.arange(len(caps)), counts)
    row = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts - top, counts)
    lo, hi = _row_spans(u[cap_of_row], v[cap_of_row], half[cap_of_row], row)
    c0, c1 = np.ceil(lo).clip(0, cols_n), (np.floor(hi) + 1).clip(0, cols_n)
    whole = ~ok[cap_of_row]
    c0, c1 = np.where(whole, 0, c0).astype(np.intp), np.where(whole, cols_n, c1).astype(np.intp)
    width = np.maximum(c1 - c0, 0)
    which = np.repeat(cap_of_row, width)
    idx = np.arange(width.sum()) + np.repeat(row * cols_n + c0 - (np.cumsum(width) - width), width)
    sizes = np.bincount(which, minlength=len(caps))
    return Footprints(idx, which, sizes, _bounding_rects(counts, row, c0, c1, cols_n))


def _row_spans(u: np.ndarray, v: np.ndarray, h: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row: the columns of row y within h of the segment (u[:, 0], v[:, 0])–(u[:, 1], v[:, 1]), as
    [lo, hi] (lo > hi: none). That set is convex: the span from the two end discs and the band between them."""
    inf = np.inf
    lo, hi = np.full(len(y), inf), np.full(len(y), -inf)
    for k in (0, 1):
        w2 = h * h - (y - v[:, k]) ** 2
        w = np.sqrt(np.maximum(w2, 0.0))
        lo = np.where(w2 >= 0, np.minimum(lo, u[:, k] - w), lo)
        hi = np.where(w2 >= 0, np.maximum(hi, u[:, k] + w), hi)
    du, dv = u[:, 1] - u[:, 0], v[:, 1] - v[:, 0]
    length = np.hypot(du, dv)
    y0 = y - v[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        # across the axis: |(−dv·x′ + du·y0)/L| ≤ h; along it: 0 ≤ (du·x′ + dv·y0)/L ≤ L, with x′ = x − u0
        a1, a2 = (du * y0 - h * length) / dv, (du * y0 + h * length) / dv
        b1, b2 = -dv * y0 / du, (length * length - dv * y0) / du
    level = np.abs(dv) < 1e-9  # across is all or nothing
    across = np.abs(du * y0) <= h * length
    band_lo = np.where(level, np.where(across, -inf, inf), np.minimum(a1, a2))
    band_hi = np.where(level, np.where(across, inf, -inf), np.maximum(a1, a2))
    upright = np.abs(du) < 1e-9  # along is all or nothing
    along = (dv * y0 >= 0) & (dv * y0 <= length * length)
    band_lo = np.maximum(band_lo, np.where(upright, np.where(along, -inf, inf), np.minimum(b1, b2)))
    band_hi = np.minimum(band_hi, np.where(upright, np.where(along, inf, -inf), np.maximum(b1, b2)))
    band = (band_lo <= band_hi) & (length > 1e-9)
    lo = np.where(band, np.minimum(lo, u[:, 0] + band_lo), lo)
    hi = np.where(band, np.maximum(hi, u[:, 0] + band_hi), hi)
    return lo, hi


def _bounding_rects(
    counts: np.ndarray, row: np.ndarray, c0: np.ndarray, c1: np.ndarray, cols_n: int
) -> list[tuple[int, int, int, int] | None]:
    """Per capsule (its rows are `counts` consecutive entries), the rectangle around its non-empty spans."""
    rects: list[tuple[int, int, int, int] | None] = [None] * len(counts)
    some = np.flatnonzero(counts)
    if not len(some):
        return rects
    starts = (np.cumsum(counts) - counts)[some]
    used = c1 > c0
    big = np.iinfo(np.intp).max
    r0 = np.minimum.reduceat(np.where(used, row, big), starts)
    r1 = np.maximum.reduceat(np.where(used, row + 1, 0), starts)
    col0 = np.minimum.reduceat(np.where(used, c0, cols_n), starts)
    col1 = np.maximum.reduceat(np.where(used, c1, 0), starts)
    for k, a, b, c, d in zip(some.tolist(), r0.tolist(), r1.tolist(), col0.tolist(), col1.tolist(), strict=True):
        if a < b:
            rects[k] = (a, b, c, d)
    return rects


def cast_capsules(
    caps: Sequence[Capsule], pixels: Footprints, grid: np.ndarray, c: tuple[float, float, float], light: Light
) -> tuple[np.ndarray, np.ndarray]:
    """(t, shade) for every footprint pixel of the flat ray grid against its capsule; t is nan where the ray
    misses it. `grid` is (5, n) with the rows D_x, D_y, D_z, D·D, D·light."""
    table = np.array([_parameters(cap, c, light) for cap in caps], dtype=np.float32)
    p = np.repeat(table.T, pixels.sizes, axis=1)  # each capsule's parameters over its pixels
    dx, dy, dz, dd, dl = np.take(grid, pixels.idx, axis=1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        du = dx * p[_UX] + dy * p[_UY] + dz * p[_UZ]
        do = dx * p[_OX] + dy * p[_OY] + dz * p[_OZ]
        dm = do - p[_OU] * du
        aq = dd - du * du
        t_cyl = (-dm - np.sqrt(dm * dm - aq * p[_PERP])) / aq
        s = p[_OU] + t_cyl * du
        t_cyl[(s < 0.0) | (s > p[_LEN])] = np.nan
        t_a = (-do - np.sqrt(do * do - dd * p[_OA])) / dd
        do_b = do - p[_LEN] * du
        t_b = (-do_b - np.sqrt(do_b * do_b - dd * p[_OB])) / dd
        # a sphere hit inside the cylinder part lies behind the capsule's surface, so the nearest hit is right
        t = np.fmin(np.fmin(t_cyl, t_a), t_b)
        axial = np.minimum(np.maximum(p[_OU] + t * du, 0.0), p[_LEN])
        n_l = (p[_OL] + t * dl - axial * p[_UL]) * p[_INVR]
    return t, light.shade(n_l)
