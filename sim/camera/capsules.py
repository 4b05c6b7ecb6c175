"""All capsules of a frame (arm links, fingers, lying tubes) ray-cast in one flat vectorized pass.

Each capsule's pixels are its projected rectangle on a (possibly downsampled) ray grid; the rectangles are
concatenated so that the ~55 array operations of a capsule hit run once per frame instead of once per
capsule. The math is `raycast._capsule`'s with per-pixel capsule parameters.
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


def cast_capsules(
    caps: Sequence[Capsule],
    rects: Sequence[tuple[int, int, int, int]],
    grid: np.ndarray,
    grid_width: int,
    c: tuple[float, float, float],
    light: Light,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(flat grid index, capsule index, t, shade) for every pixel of every capsule's rectangle.

    `grid` is (5, n) with the rows D_x, D_y, D_z, D·D, D·light of the flat ray grid; `rects` are in grid
    pixels (row0, row1, col0, col1). t is nan where a ray misses its capsule.
    """
    idx = np.concatenate(
        [(np.arange(r0, r1)[:, np.newaxis] * grid_width + np.arange(c0, c1)).ravel() for r0, r1, c0, c1 in rects]
    )
    sizes = [(r1 - r0) * (c1 - c0) for r0, r1, c0, c1 in rects]
    which = np.repeat(np.arange(len(caps)), sizes)
    table = np.array([_parameters(cap, c, light) for cap in caps], dtype=np.float32)
    p = np.repeat(table.T, sizes, axis=1)  # each capsule's parameters over its pixels
    rows = grid.reshape(5, -1, grid_width)
    dx, dy, dz, dd, dl = np.concatenate([rows[:, r0:r1, c0:c1].reshape(5, -1) for r0, r1, c0, c1 in rects], axis=1)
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
    return idx, which, t, light.shade(n_l)
