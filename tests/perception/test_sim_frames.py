"""Perception on the simulator's own camera frames: every task object localized within 10 mm in each pair's
base frame (detector → depth → deprojection → the committed sim calibration files)."""

from __future__ import annotations

import numpy as np
import pytest

from common.images import decode_rgbd, encode_rgbd
from common.labels import PAIRS
from services.perception.calibration import calibration_path, load_calibration
from services.perception.detectors import make_detector
from services.perception.localizer import Localizer
from services.perception.node import REPO_ROOT
from services.perception.sources import intrinsics_from_wire
from sim.calibration import sim_calibrations
from sim.camera.config import load_camera_config
from sim.camera.rgbd import RgbdCamera
from sim.tasks.config import load_tasks_config
from sim.tasks.trial import TaskTrial
from sim.world.config import load_world_config
from sim.world.world import World

CAL_DIR = REPO_ROOT / "deploy" / "calibration" / "sim"


def test_the_committed_sim_calibration_files_match_the_simulators_geometry():
    for cal in sim_calibrations():
        on_disk = load_calibration(calibration_path(CAL_DIR, cal.camera_id, cal.pair_id))
        assert np.allclose(on_disk.matrix, cal.matrix, atol=1e-9), "rerun `asa sim calibration`"


@pytest.mark.parametrize("task", [1, 2, 3])
def test_every_task_object_is_localized_within_10_mm_on_simulator_frames(task):
    world = World(load_world_config())
    camera = RgbdCamera(load_camera_config(), world.base_poses())
    trial = TaskTrial(load_tasks_config().task(task), load_tasks_config(), world, np.random.default_rng(task))
    color, depth = camera.render(world.state(*trial.bodies()))
    frame = encode_rgbd(1, "overhead", color, depth, camera.depth_scale, camera.intrinsics)  # JPEG on the wire
    color, depth = decode_rgbd(frame)
    T = {p: load_calibration(calibration_path(CAL_DIR, "overhead", p)).matrix for p in PAIRS}
    localizer = Localizer(make_detector("color"), T)
    found = {
        t.object_name: t
        for t in localizer.localize(1, color, depth, camera.depth_scale, intrinsics_from_wire(frame.intrinsics))
    }
    singles = [n for n, o in trial.objects.items() if sum(x.kind == o.kind for x in trial.objects.values()) == 1]
    assert singles
    for name in singles:
        kind = trial.objects[name].kind
        assert kind in found, f"{kind} not localized in task {task}; found {sorted(found)}"
        for pair in PAIRS:
            truth = trial.object_point(name, "surface", pair)
            err = np.linalg.norm(found[kind].p_base[pair] - truth)
            assert err < 0.010, f"{kind} in the {pair} frame is {1000 * err:.1f} mm off"
