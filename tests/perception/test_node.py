"""The perception service on the in-process bus: frames in, targets out, the queryable with its refusals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from common import keys
from common.bus import InProcNetwork
from common.config import load_config
from common.images import encode_rgbd
from common.messages import CameraIntrinsics, ObjectTarget, TargetQuery, TargetReply
from common.runtime import start_batch
from services.perception.calibration import CameraCalibration, calibration_path, save_calibration
from services.perception.geometry import Intrinsics, deproject, transform_point
from services.perception.node import Perception, PerceptionConfig
from services.perception.objects import load_object_table
from services.perception.synthetic import render_scene, task_scene

SITE = "sim"
INTR = Intrinsics(width=640, height=480, fx=600.0, fy=600.0, ppx=320.0, ppy=240.0)
WIRE_INTR = CameraIntrinsics(width=640, height=480, fx=600.0, fy=600.0, ppx=320.0, ppy=240.0)


def _transform(rotvec, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


TRANSFORMS = {
    "left": _transform([np.pi, 0, 0.1], [0.3, 0.25, 0.8]),
    "right": _transform([np.pi, 0, -0.1], [0.3, -0.25, 0.8]),
}


@pytest.fixture
def perception(tmp_path):
    for pair, T in TRANSFORMS.items():
        cal = CameraCalibration(
            camera_id="overhead",
            pair_id=pair,
            T_base_cam=tuple(tuple(float(v) for v in row) for row in T),
            rms_m=0.0,
            residuals_m=(),
            created="t",
        )
        save_calibration(cal, calibration_path(tmp_path, "overhead", pair))
    cfg = load_config(None, PerceptionConfig, [f"calibration_dir={str(tmp_path)!r}", "runtime.health_period_s=10.0"])
    net = InProcNetwork(SITE)
    svc = start_batch(Perception, cfg, net)
    probe = net.session()
    targets: dict[tuple[str, str], ObjectTarget] = {}
    probe.subscribe(
        keys.object_target(SITE, "*", "*"), ObjectTarget, lambda k, m: targets.__setitem__((m.object_name, m.pair), m)
    )
    return net, svc, probe, targets


def _publish_scene(net, probe, objects, seq=0):
    table = load_object_table()
    color, depth = render_scene(table, objects, rng=np.random.default_rng(seq), hole_frac=0.02)
    frame = encode_rgbd(net.clock.now_ns(), "overhead", color, depth, 0.001, WIRE_INTR, color_format="png", seq=seq)
    probe.publish(keys.sim_rgbd_camera(SITE, "overhead"), frame)
    net.run_for(0.01)


def _query(probe, obj, pair, max_age=None) -> TargetReply:
    (reply,) = probe.query(
        keys.target_query(SITE, obj, pair),
        TargetQuery(t_ns=0, object_name=obj, pair=pair, max_age_s=max_age),
        TargetReply,
    )
    return reply[1]


def test_every_task_object_is_localized_in_each_pair_frame_within_10_mm(perception):
    net, _svc, probe, targets = perception
    scene = task_scene(load_object_table(), INTR)
    _publish_scene(net, probe, scene)
    singles = [o for o in scene if o.name != "test_tube"]
    for obj in singles:
        truth_cam = deproject(obj.centre_px[0], obj.centre_px[1], obj.depth_m, INTR)
        for pair, T in TRANSFORMS.items():
            got = np.array(targets[(obj.name, pair)].p_base)
            assert np.linalg.norm(got - transform_point(T, truth_cam)) < 0.010, (obj.name, pair)
    tubes = sorted(o.centre_px[0] for o in scene if o.name == "test_tube")
    assert {k[0] for k in targets} >= {f"test_tube_{i}" for i in range(len(tubes))}


def test_fresh_target_is_answered_with_its_age_and_a_stale_one_is_refused(perception):
    net, _svc, probe, _ = perception
    _publish_scene(net, probe, task_scene(load_object_table(), INTR))
    reply = _query(probe, "red_block", "left")
    assert reply.ok and len(reply.p_base) == 3 and 0.0 <= reply.age_s < 0.5
    net.run_for(0.8)
    stale = _query(probe, "red_block", "left")
    assert not stale.ok
    assert stale.reason.startswith("target 'red_block' is 0.8") and stale.reason.endswith("old (limit 0.50 s)")
    strict = _query(probe, "pink_cup", "right", max_age=0.1)
    assert not strict.ok and "limit 0.10 s" in strict.reason


def test_unknown_and_unseen_objects_and_unknown_pairs_are_refused(perception):
    net, _svc, probe, _ = perception
    _publish_scene(net, probe, [o for o in task_scene(load_object_table(), INTR) if o.name != "blue_block"])
    assert "unknown object 'banana'" in _query(probe, "banana", "left").reason
    assert _query(probe, "blue_block", "left").reason == "object 'blue_block' has not been seen"
    assert "unknown pair 'middle'" in _query(probe, "red_block", "middle").reason


def test_an_object_leaving_the_view_keeps_its_last_position_until_it_goes_stale(perception):
    net, _svc, probe, _ = perception
    scene = task_scene(load_object_table(), INTR)
    _publish_scene(net, probe, scene)
    first = _query(probe, "green_block", "left")
    for i in range(1, 8):  # the block is gone (picked up and out of view); the other objects keep arriving
        _publish_scene(net, probe, [o for o in scene if o.name != "green_block"], seq=i)
        net.run_for(0.1)
    assert _query(probe, "red_block", "left").ok
    gone = _query(probe, "green_block", "left")
    assert not gone.ok and "old" in gone.reason and first.ok


def test_depth_holes_under_an_object_are_counted_not_localized(perception):
    net, svc, probe, targets = perception
    table = load_object_table()
    scene = task_scene(table, INTR)
    color, depth = render_scene(table, scene, rng=np.random.default_rng(0), hole_frac=0.0)
    red = next(o for o in scene if o.name == "red_block")
    u, v = map(int, red.centre_px)
    depth[v - 30 : v + 30, u - 30 : u + 30] = 0  # no depth anywhere under the block
    probe.publish(
        keys.sim_rgbd_camera(SITE, "overhead"),
        encode_rgbd(net.clock.now_ns(), "overhead", color, depth, 0.001, WIRE_INTR, color_format="png"),
    )
    net.run_for(0.01)
    assert ("red_block", "left") not in targets and ("pink_cup", "left") in targets
    assert svc.service.localizer.missing_depth == 1


def test_perception_refuses_to_start_without_a_calibration(tmp_path):
    cfg = load_config(None, PerceptionConfig, [f"calibration_dir={str(tmp_path)!r}"])
    with pytest.raises(FileNotFoundError, match="no calibration for camera 'overhead' and pair 'left'"):
        start_batch(Perception, cfg, InProcNetwork(SITE))


def test_a_class_seen_several_times_is_answered_with_its_fresh_instance_nearest_the_pairs_base(perception):
    # a task's sub-goal names the class ("test_tube"); the cache holds the tubes as test_tube_0, test_tube_1, …
    net, _svc, probe, targets = perception
    _publish_scene(net, probe, task_scene(load_object_table(), INTR))
    tubes = {k[0]: np.array(v.p_base) for k, v in targets.items() if k[0].startswith("test_tube_") and k[1] == "left"}
    assert len(tubes) >= 2
    reply = _query(probe, "test_tube", "left")
    nearest = min(tubes, key=lambda n: np.linalg.norm(tubes[n]))
    assert reply.ok and reply.object_name == nearest
    assert np.allclose(reply.p_base, tubes[nearest], atol=1e-6)
    assert _query(probe, "test_tube_1", "left").object_name == "test_tube_1"  # an instance asked by name
    net.run_for(0.8)
    stale = _query(probe, "test_tube", "left")
    assert not stale.ok and stale.reason.startswith("target 'test_tube' is 0.8")


def _publish_covered(net, probe, objects, hidden, seq, depth_m=0.5):
    """A frame without `hidden`, something grey at `depth_m` over its place (a gripper hovering above it)."""
    table = load_object_table()
    color, depth = render_scene(table, [o for o in objects if o.name != hidden.name], rng=np.random.default_rng(seq))
    u, v = (round(c) for c in hidden.centre_px)
    color[v - 25 : v + 25, u - 25 : u + 25] = 90
    depth[v - 25 : v + 25, u - 25 : u + 25] = int(depth_m / 0.001)
    frame = encode_rgbd(net.clock.now_ns(), "overhead", color, depth, 0.001, WIRE_INTR, color_format="png", seq=seq)
    probe.publish(keys.sim_rgbd_camera(SITE, "overhead"), frame)
    net.run_for(0.01)


def test_an_object_covered_by_something_nearer_stays_valid_until_its_place_shows_the_table(perception):
    net, _svc, probe, _ = perception
    scene = task_scene(load_object_table(), INTR)
    block = next(o for o in scene if o.name == "green_block")
    _publish_scene(net, probe, scene)
    seen = _query(probe, "green_block", "left")
    for i in range(1, 9):  # 1.6 s of an arm hovering over the block
        net.run_for(0.2)
        _publish_covered(net, probe, scene, block, seq=i)
    held = _query(probe, "green_block", "left")
    assert held.ok and held.p_base == seen.p_base and held.covered_s > 1.5 and held.age_s < 0.5
    _publish_scene(net, probe, [o for o in scene if o.name != "green_block"], seq=20)  # its place: the table
    net.run_for(0.6)
    _publish_scene(net, probe, [o for o in scene if o.name != "green_block"], seq=21)
    gone = _query(probe, "green_block", "left")
    assert not gone.ok and "old" in gone.reason


def test_a_place_covered_for_longer_than_the_hold_lets_the_object_go_stale(perception):
    net, _svc, probe, _ = perception
    scene = task_scene(load_object_table(), INTR)
    block = next(o for o in scene if o.name == "red_block")
    _publish_scene(net, probe, scene)
    for i in range(1, 60):  # 11.8 s covered, beyond the 10 s hold
        net.run_for(0.2)
        _publish_covered(net, probe, scene, block, seq=i)
    stale = _query(probe, "red_block", "left")
    assert not stale.ok and "old" in stale.reason
