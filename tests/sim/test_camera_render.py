"""The overhead RGB-D camera: depth against the scene's geometry, coverage, determinism, caching, occlusion."""

import cv2
import msgspec
import numpy as np
import pytest

from services.perception.detectors.color import ColorDetector
from services.perception.geometry import Intrinsics, deproject, project
from sim.camera import RgbdCamera, load_camera_config
from sim.camera.capsules import Footprints, cast_capsules, footprints
from sim.camera.raycast import cast
from sim.tasks import TaskTrial, load_tasks_config
from sim.world import Box, Capsule, Cup, Cylinder, Rack, World, WorldState, load_world_config

TASKS = load_tasks_config()
CAMERA = load_camera_config()
TOLERANCE_M = 0.005


@pytest.fixture(scope="module")
def world():
    return World(load_world_config())


@pytest.fixture(scope="module")
def camera(world):
    return RgbdCamera(CAMERA, world.base_poses())


def intrinsics(camera) -> Intrinsics:
    return msgspec.convert(msgspec.to_builtins(camera.intrinsics), Intrinsics)


def scene(world, task, seed):
    trial = TaskTrial(TASKS.task(task), TASKS, world, np.random.default_rng(seed))
    return trial, world.state(*trial.bodies())


def pixel_of(camera, p_world):
    T_cam_world = np.linalg.inv(camera.T_world_cam)
    return project(T_cam_world[:3, :3] @ np.asarray(p_world) + T_cam_world[:3, 3], intrinsics(camera))


def localize(camera, depth, p_world):
    """Projects a known point, reads the depth at its pixel, deprojects: the camera-frame point seen there."""
    uv = pixel_of(camera, p_world)
    u, v = (round(float(c)) for c in uv)
    z = depth[v, u] * camera.depth_scale
    assert z > 0, f"no depth at pixel {(u, v)}"
    return deproject(u, v, z, intrinsics(camera))


@pytest.mark.parametrize("task", [1, 2, 3])
def test_deprojected_centre_pixel_of_every_object_is_its_surface_within_5_mm(world, camera, task):
    for seed in range(4):
        trial, state = scene(world, task, seed)
        _, depth = camera.render(state)
        for name in trial.objects:
            p_cam = localize(camera, depth, trial.object_point(name, "surface"))
            p_world = camera.T_world_cam[:3, :3] @ p_cam + camera.T_world_cam[:3, 3]
            err = np.linalg.norm(p_world - trial.object_point(name, "surface"))
            assert err <= TOLERANCE_M, f"task {task} seed {seed} {name}: {err * 1000:.1f} mm in the world frame"
            for pair in ("left", "right"):
                T = camera.T_base_cam(pair)
                p_base = T[:3, :3] @ p_cam + T[:3, 3]
                err = np.linalg.norm(p_base - trial.object_point(name, "surface", pair))
                assert err <= TOLERANCE_M, f"task {task} {name}: {err * 1000:.1f} mm in the {pair} base frame"


def test_depth_has_data_everywhere_because_the_table_fills_the_view(world, camera):
    for task in (1, 2, 3):
        _, state = scene(world, task, 0)
        color, depth = camera.render(state)
        assert depth.dtype == np.uint16 and depth.shape == (CAMERA.height, CAMERA.width)
        assert color.dtype == np.uint8 and color.shape == (CAMERA.height, CAMERA.width, 3)
        assert depth.min() > 0


def test_table_depth_is_the_z_of_the_table_plane(world, camera):
    _, state = scene(world, 1, 0)
    _, depth = camera.render(state)
    corner = (5, 5)
    p = deproject(*corner, depth[corner[1], corner[0]] * camera.depth_scale, intrinsics(camera))
    p_world = camera.T_world_cam[:3, :3] @ p + camera.T_world_cam[:3, 3]
    assert p_world[2] == pytest.approx(0.0, abs=0.001)


def test_same_seed_renders_identical_bytes(world):
    frames = []
    for _ in range(2):
        fresh = World(load_world_config(), world.kinematics)
        trial = TaskTrial(TASKS.task(1), TASKS, fresh, np.random.default_rng(21))
        color, depth = RgbdCamera(CAMERA, fresh.base_poses()).render(fresh.state(*trial.bodies()))
        frames.append((color.tobytes(), depth.tobytes()))
    assert frames[0] == frames[1]


def test_colour_detector_finds_every_rendered_object(world, camera):
    detector = ColorDetector()
    for task in (1, 2, 3):
        trial, state = scene(world, task, 3)
        color, _ = camera.render(state)
        found = [d.class_name for d in detector.detect(color)]
        expected = sorted(o.kind for o in trial.objects.values())
        assert sorted(found) == expected, f"task {task}"


def test_a_moved_object_is_drawn_where_it_now_is(world, camera):
    trial, state = scene(world, 1, 2)
    camera.render(state)
    block = trial.objects["red_block"]
    old = block.top().copy()
    block.base = np.add(block.base, (0.0, 0.06 if block.base[1] < 0 else -0.06, 0.0))
    _, depth = camera.render(world.state(*trial.bodies()))
    table_z = camera.T_world_cam[2, 3]  # every table point's Z for a camera looking straight down
    assert localize(camera, depth, old)[2] == pytest.approx(table_z, abs=0.002)
    assert localize(camera, depth, block.top())[2] == pytest.approx(table_z - block.height, abs=0.002)


def test_an_arm_over_an_object_hides_it(world, camera):
    world = World(load_world_config(), world.kinematics)
    trial, _ = scene(world, 1, 2)
    name = "red_block"
    top = trial.object_point(name, "top")
    pair = trial.objects[name].handler
    q = world.kinematics.ik_top_down(world.to_base(pair, np.add(top, (0.0, 0.0, 0.03))), np.zeros(6))
    world.slaves[pair].command(q)
    for _ in range(300):
        world.step(0.01)
    _, depth = camera.render(world.state(*trial.bodies()))
    seen = localize(camera, depth, top)
    surface_z = camera.T_world_cam[2, 3] - top[2]
    assert seen[2] < surface_z - 0.02  # the gripper is in front of the block


def test_base_transforms_and_intrinsics_are_consistent(world, camera):
    for pair in ("left", "right"):
        np.testing.assert_allclose(
            camera.T_base_cam(pair), np.linalg.inv(world.T_world_base(pair)) @ camera.T_world_cam, atol=1e-12
        )
    ci = camera.intrinsics
    assert (ci.width, ci.height, ci.fx, ci.fy, ci.ppx, ci.ppy, ci.model) == (
        640,
        480,
        600.0,
        600.0,
        319.5,
        239.5,
        "none",
    )
    # straight down, the image's top is the world's +x and its left the world's +y (the left pair)
    np.testing.assert_allclose(camera.T_world_cam[:3, 2], (0.0, 0.0, -1.0), atol=1e-12)
    assert pixel_of(camera, (0.5, 0.0, 0.0))[1] < CAMERA.ppy
    assert pixel_of(camera, (0.25, 0.3, 0.0))[0] < CAMERA.ppx


def first_hit(inside, c, d, t_max=2.0, step=2e-4):
    """The first t along c + t·d inside the shape, by marching then bisection (reference for the casts)."""
    ts = np.arange(0.0, t_max, step)
    pts = c + ts[:, np.newaxis] * d
    hits = np.flatnonzero(inside(pts))
    if hits.size == 0:
        return np.inf
    lo, hi = ts[max(hits[0] - 1, 0)], ts[hits[0]]
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if inside((c + mid * d)[np.newaxis])[0] else (mid, hi)
    return hi


def yaw_local(p, centre, yaw):
    q = p - centre
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1], q[:, 2]], axis=1)


SHAPES = {
    "box": (
        Box((0.30, 0.10, 0.02), (0.02, 0.03, 0.02), 0.5, (200, 30, 30)),
        lambda b: lambda p: np.all(np.abs(yaw_local(p, np.array(b.centre), b.yaw)) <= b.half, axis=1),
    ),
    "cylinder": (
        Cylinder((0.20, -0.25, 0.0), 0.02, 0.10, (230, 200, 40)),
        lambda b: lambda p: (np.hypot(p[:, 0] - b.base[0], p[:, 1] - b.base[1]) <= b.radius)
        & (p[:, 2] >= b.base[2]) & (p[:, 2] <= b.base[2] + b.height),
    ),
    "cup": (
        Cup((0.25, 0.05, 0.0), 0.04, 0.036, 0.06, 0.005, (235, 70, 200)),
        lambda b: lambda p: (lambda rho: (rho <= b.radius) & (p[:, 2] >= 0) & (p[:, 2] <= b.height)
                             & ((rho >= b.inner_radius) | (p[:, 2] <= b.floor)))(
            np.hypot(p[:, 0] - b.base[0], p[:, 1] - b.base[1])),
    ),
    "rack": (
        Rack((0.25, 0.0, 0.0125), (0.10, 0.04, 0.0125), 1.2, ((-0.075, 0.0), (0.025, 0.0)), 0.011, 0.02,
             (40, 180, 180)),
        lambda b: lambda p: (lambda q: np.all(np.abs(q) <= b.half, axis=1) & ~(
            np.any([np.hypot(q[:, 0] - hx, q[:, 1] - hy) < b.hole_radius for hx, hy in b.holes], axis=0)
            & (q[:, 2] > b.half[2] - b.hole_depth)))(yaw_local(p, np.array(b.centre), b.yaw)),
    ),
}  # fmt: skip


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_cast_depth_matches_a_marched_reference(camera, shape):
    body, make_inside = SHAPES[shape]
    inside = make_inside(body)
    rect = camera._rect(body, 1)
    rays = camera._rays(1, rect)
    t, _ = cast(body, rays, camera._light)
    rng = np.random.default_rng(0)
    c = np.array(rays.c)
    checked = 0
    for i, j in zip(rng.integers(0, t.shape[0], 60), rng.integers(0, t.shape[1], 60), strict=True):
        d = np.array([rays.dx[i, j], rays.dy[i, j], rays.dz[i, j]], dtype=float)
        ref = first_hit(inside, c, d)
        if np.isfinite(ref) or np.isfinite(t[i, j]):
            assert t[i, j] == pytest.approx(ref, abs=5e-4), f"{shape} pixel {(i, j)}"
            checked += 1
    assert checked > 10


def rect_pixels(rect, width) -> Footprints:
    r0, r1, c0, c1 = rect
    idx = (np.arange(r0, r1)[:, np.newaxis] * width + np.arange(c0, c1)).ravel()
    return Footprints(idx, np.zeros(idx.size, np.intp), np.array([idx.size]), [rect])


def test_capsule_pass_matches_a_marched_reference(camera):
    cap = Capsule((0.10, 0.20, 0.30), (0.30, 0.05, 0.15), 0.03, (62, 63, 67))
    grid, width = camera._grids[1]
    pixels = rect_pixels(camera._rect(cap, 1), width)
    t, _ = cast_capsules([cap], pixels, grid, camera._centre, camera._light)
    a, b = np.array(cap.a), np.array(cap.b)

    def inside(p):
        s = np.clip((p - a) @ (b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        return np.linalg.norm(p - (a + s[:, np.newaxis] * (b - a)), axis=1) <= cap.radius

    rng = np.random.default_rng(1)
    checked = 0
    for k in rng.integers(0, pixels.idx.size, 80):
        d = grid[:3, pixels.idx[k]].astype(float)
        ref = first_hit(inside, np.array(camera._centre), d)
        if np.isfinite(ref) or np.isfinite(t[k]):
            assert t[k] == pytest.approx(ref, abs=5e-4)
            checked += 1
    assert checked > 10


@pytest.mark.parametrize("scale", [1, 2])
def test_capsule_footprints_hold_every_pixel_that_sees_the_capsule_and_few_others(camera, scale):
    caps = [
        Capsule((0.10, 0.20, 0.30), (0.30, 0.05, 0.15), 0.03, (62, 63, 67)),  # slanted link
        Capsule((0.45, -0.30, 0.05), (0.45, -0.30, 0.25), 0.025, (62, 63, 67)),  # upright, seen end-on
        Capsule((0.02, 0.35, 0.40), (0.40, 0.34, 0.40), 0.032, (62, 63, 67)),  # level, near the image's edge
        Capsule((0.20, -0.10, 0.10), (0.20, -0.10, 0.10), 0.007, (112, 114, 118)),  # a sphere
    ]
    grid, width = camera._ray_grid(scale)
    c = camera.config
    fp = footprints(caps, camera._T_cam_world, (c.fx, c.fy, c.ppx, c.ppy), scale, (c.height // scale, width))
    for k, cap in enumerate(caps):
        everywhere = rect_pixels((0, c.height // scale, 0, width), width)
        t, _ = cast_capsules([cap], everywhere, grid, camera._centre, camera._light)
        seen = set(everywhere.idx[t < np.inf].tolist())
        mine = fp.idx[fp.which == k]
        assert seen and seen <= set(mine.tolist()), f"capsule {k}: {len(seen - set(mine.tolist()))} pixels left out"
        assert len(mine) < 3 * len(seen) + 400, f"capsule {k}: {len(mine)} footprint pixels for {len(seen)} hits"
        r0, r1, c0, c1 = fp.rects[k]
        rows, cols = np.divmod(mine, width)
        assert (r0, r1, c0, c1) == (rows.min(), rows.max() + 1, cols.min(), cols.max() + 1)


def test_held_object_is_drawn_at_the_gripper(world, camera):
    trial, _ = scene(world, 1, 6)
    name = trial.pending.item
    obj = trial.objects[name]
    obj.status, obj.holder = "held", trial.pending.pair  # as a grasp leaves it
    obj.base = np.add(obj.base, (0.0, 0.0, 0.03))  # lifted 3 cm
    fixed, moving = trial.bodies()
    assert obj.body() in moving and obj.body() not in fixed
    _, depth = camera.render(world.state(fixed, moving))
    seen = localize(camera, depth, obj.top())
    assert seen[2] == pytest.approx(camera.T_world_cam[2, 3] - obj.top()[2], abs=0.002)


def test_an_uncopied_render_is_the_same_frame_read_only(world):
    camera = RgbdCamera(CAMERA, world.base_poses())
    _, state = scene(world, 2, 4)
    color, depth = camera.render(state)
    shared_color, shared_depth = camera.render(state, copy=False)
    np.testing.assert_array_equal(color, shared_color)
    np.testing.assert_array_equal(depth, shared_depth)
    assert not shared_color.flags.writeable and not shared_depth.flags.writeable
    color[:] = 0  # a copy is the caller's own
    np.testing.assert_array_equal(camera.render(state)[1], depth)
    assert camera.render(state)[0].any()


def test_arm_links_are_drawn_along_their_axes_within_12_mm_of_their_surface(world, camera):
    """The arms are cast in 2×2 blocks: every link's projected axis lands on arm pixels, whose depth is within
    12 mm of the exact ray cast there (the nearest link's, where links overlap)."""
    world = World(load_world_config(), world.kinematics)
    trial, _ = scene(world, 1, 2)
    grid, width = camera._grids[1]
    checked, errors = 0, []
    targets = ((0.2, 0.0, 0.1), (0.3, -0.1, 0.05), (0.22, 0.08, 0.06), (0.26, 0.04, 0.04))  # base frame
    for k in range(4):
        for pair, target in (("left", targets[k]), ("right", targets[-1 - k])):
            q = world.kinematics.ik_top_down(np.array(target), np.zeros(6))
            assert q is not None, f"no IK for {target}"
            world.slaves[pair].command(q)
        for _ in range(200):
            world.step(0.01)
        state = world.state(*trial.bodies())
        color, depth = camera.render(state)
        caps = [b for b in state.moving if isinstance(b, Capsule)]
        for cap in caps:
            for s in (0.25, 0.5, 0.75):
                u, v = (round(float(c)) for c in pixel_of(camera, np.add(cap.a, s * np.subtract(cap.b, cap.a))))
                if not (0 <= u < CAMERA.width and 0 <= v < CAMERA.height):
                    continue  # the upper arms rise from just below the image
                ray = rect_pixels((v, v + 1, u, u + 1), width)
                hits = [float(cast_capsules([c], ray, grid, camera._centre, camera._light)[0][0]) for c in caps]
                exact = np.nanmin(hits)  # nan: that capsule missed
                seen = depth[v, u] * camera.depth_scale
                assert seen == pytest.approx(exact, abs=0.012), f"pixel {(u, v)}"
                errors.append(abs(seen - exact))
                rgb = color[v, u].astype(int)
                background = camera._fixed[1].color[v, u].astype(int)  # the frame without the moving bodies
                assert rgb.max() - rgb.min() <= 20 and (rgb != background).any(), f"pixel {(u, v)}: {rgb}, no arm"
                checked += 1
    assert checked > 4 * 12 * 3 * 0.8
    assert np.median(errors) < 0.002


def test_frame_by_frame_rendering_gives_the_frames_a_fresh_camera_renders(world):
    """The camera redraws only what changed since its last frame (the arms; the fixed layer while a block
    slides): every frame must be the one a camera rendering that state from scratch gives."""
    world = World(load_world_config(), world.kinematics)
    trial, _ = scene(world, 1, 2)
    camera = RgbdCamera(CAMERA, world.base_poses())
    block = trial.objects["red_block"]
    pair = block.handler
    q = world.kinematics.ik_top_down(world.to_base(pair, np.add(trial.object_point("red_block", "top"), (0, 0, 0.05))),
                                     np.zeros(6))  # fmt: skip
    world.slaves[pair].command(q)
    moved = 0
    for frame in range(24):
        for _ in range(5):
            world.step(0.01)
        if 8 <= frame < 14:  # the block slides while the arm moves, then lies still again
            block.base = np.add(block.base, (0.01, 0.0, 0.0))
            moved += 1
        state = world.state(*trial.bodies())
        color, depth = camera.render(state)
        fresh_color, fresh_depth = RgbdCamera(CAMERA, world.base_poses()).render(state)
        np.testing.assert_array_equal(depth, fresh_depth, err_msg=f"frame {frame}")
        np.testing.assert_array_equal(color, fresh_color, err_msg=f"frame {frame}")
    assert moved == 6


RASTER_CAPSULES = {
    "slanted": Capsule((0.10, 0.20, 0.30), (0.30, 0.05, 0.15), 0.03, (62, 63, 67)),
    "upright": Capsule((0.45, -0.30, 0.05), (0.45, -0.30, 0.25), 0.025, (62, 63, 67)),  # seen end-on
    "level": Capsule((0.02, 0.35, 0.40), (0.40, 0.34, 0.40), 0.032, (62, 63, 67)),  # near the image's edge
    "sphere": Capsule((0.20, -0.10, 0.10), (0.20, -0.10, 0.10), 0.007, (112, 114, 118)),
}


@pytest.mark.parametrize("name", sorted(RASTER_CAPSULES))
def test_a_moving_capsule_covers_every_pixel_that_sees_it_at_the_depth_its_ray_meets_it(world, name):
    """Moving capsules are ray-cast in 2×2 blocks, a ray through each block's centre against the capsule grown
    by how far that ray and the block's other pixels' rays get apart: every pixel whose own ray meets the
    capsule is drawn, every pixel drawn is within a block of one that sees it, and depth is the exact cast's
    at the block's centre (within the surface's slope across a block elsewhere)."""
    cap = RASTER_CAPSULES[name]
    camera = RgbdCamera(CAMERA, world.base_poses())
    empty = camera.render(WorldState(0.0, world.table, (), ()))[1]
    depth = camera.render(WorldState(0.1, world.table, (), (cap,)))[1]
    drawn = depth != empty
    c = camera.config
    grid, width = camera._grids[1]
    t, _ = cast_capsules([cap], rect_pixels((0, c.height, 0, c.width), width), grid, camera._centre, camera._light)
    seen = (t < np.inf).reshape(c.height, c.width)
    assert seen.sum() > 20
    assert not (seen & ~drawn).any(), f"{(seen & ~drawn).sum()} pixels that see the capsule left out"
    near = cv2.dilate(seen.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)  # within 2 px
    assert not (drawn & ~near).any(), f"{(drawn & ~near).sum()} pixels drawn more than 2 px from the capsule"
    assert drawn.sum() < 1.3 * seen.sum() + 60
    error_mm = np.abs(depth[seen] * camera.depth_scale - t.reshape(seen.shape)[seen]) * 1000
    assert np.median(error_mm) <= 2.0 and np.percentile(error_mm, 99) <= 10.0, f"{np.percentile(error_mm, 99)}"
