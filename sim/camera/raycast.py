"""Exact ray casting of the world's shapes, vectorized over a block of pixels.

Rays start at the camera centre C and run along D = R_wc·((u − ppx)/fx, (v − ppy)/fy, 1), so the ray
parameter t of a hit is its Z depth. Each function returns (t, shade) per pixel: t = inf or nan where the
ray misses, shade = ambient + diffuse·max(0, n·light) at the hit. The camera must be outside every shape and
above the tops of the upright ones (an overhead camera is). Rays also carry D·D and D·light, which the
capsule pass (sim/camera/capsules.py) uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.world import Box, Cup, Cylinder, Rack, TableTop

INF = np.float32(np.inf)


@dataclass(frozen=True, slots=True)
class Light:
    direction: tuple[float, float, float]  # unit vector towards the light
    ambient: float
    diffuse: float

    def shade(self, n_dot_l):
        return self.ambient + self.diffuse * np.fmax(n_dot_l, 0.0)  # fmax: a miss (nan) shades as 0


@dataclass(frozen=True, slots=True)
class Rays:
    """A pixel block's rays: camera centre `c` (world, m) and per-pixel D components, D·D and D·light."""

    c: tuple[float, float, float]
    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    dd: np.ndarray
    dl: np.ndarray


def cast(body: Box | Cylinder | Cup | Rack | TableTop, rays: Rays, light: Light) -> tuple[np.ndarray, np.ndarray]:
    """(t, shade) of `body` for every ray of the block (capsules go through `capsules.cast_capsules`)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if isinstance(body, Box):
            return _box(body.centre, body.half, body.yaw, rays, light)[:2]
        if isinstance(body, Cylinder):
            return _cylinder(body, rays, light)
        if isinstance(body, Cup):
            return _cup(body, rays, light)
        if isinstance(body, Rack):
            return _rack(body, rays, light)
        if isinstance(body, TableTop):
            return _table(body, rays, light)
    raise TypeError(f"cannot ray-cast a {type(body).__name__}")


def _table(table: TableTop, r: Rays, light: Light):
    t = (0.0 - r.c[2]) / r.dz
    x = r.c[0] + t * r.dx
    y = r.c[1] + t * r.dy
    inside = (t > 0) & (x >= table.x_m[0]) & (x <= table.x_m[1]) & (y >= table.y_m[0]) & (y <= table.y_m[1])
    return np.where(inside, t, INF), np.full_like(t, light.shade(light.direction[2]))


def _box(centre, half, yaw: float, r: Rays, light: Light):
    """Slab test in the box's own frame; also returns which face was hit (0..5: +x −x +y −y +z −z)."""
    c, s = math.cos(yaw), math.sin(yaw)
    px, py, pz = (r.c[k] - centre[k] for k in range(3))
    o = (c * px + s * py, -s * px + c * py, pz)
    d = (c * r.dx + s * r.dy, -s * r.dx + c * r.dy, r.dz)
    near, far = [], []
    for k in range(3):
        inv = 1.0 / d[k]
        t1 = (-half[k] - o[k]) * inv
        t2 = (half[k] - o[k]) * inv
        near.append(np.minimum(t1, t2))
        far.append(np.maximum(t1, t2))
    t_near = np.maximum(np.maximum(near[0], near[1]), near[2])
    t_far = np.minimum(np.minimum(far[0], far[1]), far[2])
    t = np.where((t_near <= t_far) & (t_far > 0), t_near, INF)
    on_z = (near[2] >= near[0]) & (near[2] >= near[1])
    on_x = ~on_z & (near[0] >= near[1])
    # a ray travelling towards −axis enters through the +axis face
    face = np.where(on_z, np.where(d[2] < 0, 4, 5), np.where(on_x, np.where(d[0] < 0, 0, 1), np.where(d[1] < 0, 2, 3)))
    lx, ly, lz = light.direction
    l_local = (c * lx + s * ly, -s * lx + c * ly, lz)
    shades = np.array([light.shade(sign * l_local[k]) for k in range(3) for sign in (1.0, -1.0)], dtype=np.float32)
    return t, shades[face], face, o, d


def _cylinder(cyl: Cylinder, r: Rays, light: Light):
    px, py, pz = (r.c[k] - cyl.base[k] for k in range(3))
    a = r.dx * r.dx + r.dy * r.dy
    b = px * r.dx + py * r.dy
    disc = b * b - a * (px * px + py * py - cyl.radius**2)
    t_side = (-b - np.sqrt(disc)) / a
    z_side = pz + t_side * r.dz
    side = (z_side >= 0.0) & (z_side <= cyl.height)
    t_top = (cyl.height - pz) / r.dz
    xt, yt = px + t_top * r.dx, py + t_top * r.dy
    top = (t_top > 0) & (xt * xt + yt * yt <= cyl.radius**2)
    t = np.where(top, t_top, np.where(side, t_side, INF))
    lx, ly, lz = light.direction
    n_side = ((px + t_side * r.dx) * lx + (py + t_side * r.dy) * ly) / cyl.radius
    return t, np.where(top, light.shade(lz), light.shade(n_side))


def _cup(cup: Cup, r: Rays, light: Light):
    px, py, pz = (r.c[k] - cup.base[k] for k in range(3))
    a = r.dx * r.dx + r.dy * r.dy
    b = px * r.dx + py * r.dy
    rho0 = px * px + py * py
    disc_out = b * b - a * (rho0 - cup.radius**2)
    t_out = (-b - np.sqrt(disc_out)) / a
    z_out = pz + t_out * r.dz
    side = (z_out >= 0.0) & (z_out <= cup.height)
    t_top = (cup.height - pz) / r.dz
    xt, yt = px + t_top * r.dx, py + t_top * r.dy
    rho_top = xt * xt + yt * yt
    through_top = (t_top > 0) & (rho_top <= cup.radius**2)
    opening = rho_top < cup.inner_radius**2
    # through the opening the ray meets the inner wall where it leaves the inner cylinder, or the floor
    t_wall = (-b + np.sqrt(b * b - a * (rho0 - cup.inner_radius**2))) / a
    wall = pz + t_wall * r.dz >= cup.floor
    t_floor = (cup.floor - pz) / r.dz
    t_in = np.where(wall, t_wall, t_floor)
    t = np.where(through_top, np.where(opening, t_in, t_top), np.where(side, t_out, INF))
    lx, ly, lz = light.direction
    n_out = ((px + t_out * r.dx) * lx + (py + t_out * r.dy) * ly) / cup.radius
    n_wall = -((px + t_wall * r.dx) * lx + (py + t_wall * r.dy) * ly) / cup.inner_radius
    up = light.shade(lz)
    shade = np.where(through_top, np.where(opening & wall, light.shade(n_wall), up), light.shade(n_out))
    return t, shade


def _rack(rack: Rack, r: Rays, light: Light):
    t, shade, face, o, d = _box(rack.centre, rack.half, rack.yaw, r, light)
    top_z = rack.half[2]
    top = (face == 4) & np.isfinite(t)
    xt, yt = o[0] + t * d[0], o[1] + t * d[1]
    c, s = math.cos(rack.yaw), math.sin(rack.yaw)
    lx, ly, _ = light.direction
    l_local = (c * lx + s * ly, -s * lx + c * ly)
    a = d[0] * d[0] + d[1] * d[1]
    for hx, hy in rack.holes:
        inside = top & ((xt - hx) ** 2 + (yt - hy) ** 2 < rack.hole_radius**2)
        if not inside.any():
            continue
        px, py = o[0] - hx, o[1] - hy
        b = px * d[0] + py * d[1]
        t_wall = (-b + np.sqrt(b * b - a * (px * px + py * py - rack.hole_radius**2))) / a
        wall = o[2] + t_wall * d[2] >= top_z - rack.hole_depth
        t_floor = (top_z - rack.hole_depth - o[2]) / d[2]
        n_wall = -((px + t_wall * d[0]) * l_local[0] + (py + t_wall * d[1]) * l_local[1]) / rack.hole_radius
        t = np.where(inside, np.where(wall, t_wall, t_floor), t)
        shade = np.where(inside & wall, light.shade(n_wall), shade)
    return t, shade
