"""Scene randomization and the task catalogue: reachability, clearance, determinism, ground truth, validation."""

import msgspec
import numpy as np
import pytest

from services.perception.objects import load_object_table
from sim.tasks import LayoutError, TaskTrial, load_tasks_config
from sim.tasks.config import TasksConfig, validate_tasks
from sim.tasks.layout import lay_out
from sim.world import World, load_world_config

TASKS = load_tasks_config()
TABLE = load_object_table()
SEEDS = range(8)


@pytest.fixture(scope="module")
def world():
    return World(load_world_config())


def test_every_item_starts_reachable_top_down_by_the_pair_that_handles_it(world):
    for task in TASKS.tasks:
        for seed in SEEDS:
            for obj in lay_out(task, TASKS, TABLE, world, np.random.default_rng(seed)):
                if obj.status == "fixture":
                    continue
                p = world.to_base(obj.handler, obj.grasp_point())
                q = world.kinematics.ik_top_down(p, np.zeros(6))
                assert q is not None, f"task {task.id} seed {seed}: {obj.name} unreachable by {obj.handler}"
                np.testing.assert_allclose(world.kinematics.fk(q)[:3, 3], p, atol=1e-5)


def test_items_lie_in_their_pairs_half_and_clear_of_each_other(world):
    gap = TASKS.layout.min_gap_m
    for task in TASKS.tasks:
        for seed in SEEDS:
            objs = lay_out(task, TASKS, TABLE, world, np.random.default_rng(seed))
            for obj in objs:
                if obj.handler is not None:
                    assert (obj.base[1] > 0.0) == (obj.handler == "left")
                for other in objs:
                    if other is not obj:
                        d = np.hypot(*(obj.base[:2] - other.base[:2]))
                        assert d >= obj.footprint_radius + other.footprint_radius + gap - 1e-12


def test_same_seed_gives_the_same_scene_and_another_seed_another(world):
    def scene(seed):
        objs = lay_out(TASKS.task(1), TASKS, TABLE, world, np.random.default_rng(seed))
        return [(o.name, o.base.tolist(), o.yaw) for o in objs]

    assert scene(11) == scene(11)
    assert scene(11) != scene(12)


def test_ground_truth_in_each_pairs_base_frame_is_the_world_point_seen_from_that_base(world):
    trial = TaskTrial(TASKS.task(2), TASKS, world, np.random.default_rng(4), TABLE)
    for name in trial.objects:
        top = trial.object_point(name, "top")
        for pair in ("left", "right"):
            in_base = trial.object_point(name, "top", pair)
            np.testing.assert_allclose(
                world.T_world_base(pair)[:3, :3] @ in_base + world.T_world_base(pair)[:3, 3], top
            )
        assert trial.object_point(name, "top")[2] == pytest.approx(trial.objects[name].height)


def test_cup_surface_is_its_inside_floor(world):
    trial = TaskTrial(TASKS.task(1), TASKS, world, np.random.default_rng(0), TABLE)
    assert trial.object_point("pink_cup", "surface")[2] == pytest.approx(TASKS.kinds["pink_cup"].floor_m)
    assert trial.object_point("pink_cup", "top")[2] == pytest.approx(TASKS.kinds["pink_cup"].size_m[2])


def test_an_unreachable_region_fails_with_the_object_named(world):
    far = msgspec.structs.replace(
        TASKS.task(1),
        regions={"left": msgspec.convert({"x_m": [0.8, 0.9], "y_m": [0.5, 0.6]}, type(TASKS.task(1).regions["left"])),
                 "right": TASKS.task(1).regions["right"]},
        items=tuple(msgspec.structs.replace(i, pair="left") for i in TASKS.task(1).items),
    )  # fmt: skip
    config = msgspec.structs.replace(TASKS, layout=msgspec.structs.replace(TASKS.layout, max_tries=5))
    with pytest.raises(LayoutError, match="red_block"):
        lay_out(far, config, TABLE, world, np.random.default_rng(0))


def catalogue_with(task_changes: dict) -> dict:
    raw = msgspec.to_builtins(TASKS)
    raw["tasks"][0].update(task_changes)
    return raw


def test_catalogue_refuses_an_unknown_kind_and_a_place_stage_without_a_goal():
    raw = catalogue_with({})
    raw["tasks"][0]["items"][0]["kind"] = "purple_block"
    with pytest.raises(ValueError, match="purple_block"):
        validate_tasks(msgspec.convert(raw, TasksConfig), TABLE)
    with pytest.raises(ValueError, match="no goal accepts"):
        validate_tasks(msgspec.convert(catalogue_with({"goals": []}), TasksConfig), TABLE)


def test_catalogue_refuses_a_form_that_does_not_fit_the_object_tables_shape():
    raw = msgspec.to_builtins(TASKS)
    raw["kinds"]["red_block"] = {"form": "tube", "grasp_height_m": 0.02}
    with pytest.raises(ValueError, match="red_block.*needs a cylinder"):
        validate_tasks(msgspec.convert(raw, TasksConfig), TABLE)


def test_packaged_catalogue_has_the_three_tasks_with_documented_weights():
    assert [t.id for t in TASKS.tasks] == [1, 2, 3]
    assert [(i.stages, i.weights) for i in TASKS.task(3).items] == [
        (("grasp", "lift"), (1.0, 1.0)),
        (("grasp", "place"), (1.0, 1.0)),
    ]
    assert all(i.weights == (1.0, 1.0) for t in TASKS.tasks[:2] for i in t.items)
