"""Task trials: grasp and release rules, errors, progress and sub-goals, driven through the slave arms."""

import numpy as np
import pytest

from services.perception.objects import load_object_table
from sim.tasks import TaskTrial, load_tasks_config
from sim.world import World, load_world_config

TASKS = load_tasks_config()
WORLD = load_world_config()
OPEN, CLOSED = 0.07, 0.0
DT = 0.01
# TCP height for carrying: top-down reachable over the whole work area (the PiPER points straight down only
# close to the table), high enough to lift a held tube or block clear of it
LOW_Z = 0.05


@pytest.fixture(scope="module")
def kinematics():
    return World(WORLD).kinematics


def new_trial(kinematics, task: int, seed: int = 1) -> tuple[World, TaskTrial]:
    world = World(WORLD, kinematics, table_rgb=(128, 128, 128))
    trial = TaskTrial(TASKS.task(task), TASKS, world, np.random.default_rng(seed), load_object_table())
    return world, trial


def run(world, trial, seconds):
    records = []
    for _ in range(round(seconds / DT)):
        world.step(DT)
        records += trial.update()
    return records


def ready(world, trial, pair, gripper=OPEN):
    """Joint move from the rest pose to tool-down above the pair's side of the table."""
    base = world.T_world_base(pair)[:3, 3]
    q = world.kinematics.ik_top_down(world.to_base(pair, np.add(base, (0.28, 0.0, LOW_Z))), world.slaves[pair].q)
    world.slaves[pair].command(q, gripper)
    return run(world, trial, 2.0)


def line(world, trial, pair, target, gripper=None, speed=0.3):
    """Streams top-down IK targets along a straight TCP line (like the teleop relay), then settles."""
    start = world.tcp_position(pair)
    target = np.asarray(target, dtype=float)
    n = max(1, round(np.linalg.norm(target - start) / (speed * DT)))
    records = []
    for k in range(1, n + 1):
        p = start + (target - start) * k / n
        q = world.kinematics.ik_top_down(world.to_base(pair, p), world.slaves[pair].q)
        assert q is not None, f"{p} is not reachable top-down by the {pair} slave"
        world.slaves[pair].command(q, gripper)
        world.step(DT)
        records += trial.update()
    return records + run(world, trial, 0.6)


def grip(world, trial, pair, opening):
    world.slaves[pair].command(world.slaves[pair].q, opening)
    return run(world, trial, 1.0)


def go(world, trial, pair, xy, z, gripper=None):
    """Down to the carrying height, across to `xy`, then to height `z`."""
    here = world.tcp_position(pair)
    records = line(world, trial, pair, (*here[:2], LOW_Z), gripper)
    records += line(world, trial, pair, (*xy, LOW_Z), gripper)
    return records + line(world, trial, pair, (*xy, z), gripper)


def pick(world, trial, pair, name, dz=0.0):
    grasp = trial.object_point(name, "grasp")
    records = ready(world, trial, pair) if world.slaves[pair].q[1] == 0.0 else []
    records += go(world, trial, pair, grasp[:2], grasp[2] + dz)
    records += grip(world, trial, pair, CLOSED)
    return records + line(world, trial, pair, (*grasp[:2], LOW_Z))


def put(world, trial, pair, xy, tcp_z):
    records = go(world, trial, pair, xy, tcp_z)
    return records + grip(world, trial, pair, OPEN)


def kinds(records, kind):
    return [r for r in records if r.kind == kind]


def test_closing_within_tolerance_attaches_the_object_and_it_follows_the_tcp(kinematics):
    world, trial = new_trial(kinematics, 1)
    pair = trial.pending.pair
    name = trial.pending.item
    pick(world, trial, pair, name)
    obj = trial.objects[name]
    assert obj.status == "held" and obj.holder == pair
    assert world.slaves[pair].gripper_m == pytest.approx(obj.width)  # the fingers stop on the block
    grasp_offset = trial.object_point(name, "grasp") - world.tcp_position(pair)
    np.testing.assert_allclose(grasp_offset, 0.0, atol=3e-3)
    line(world, trial, pair, world.tcp_position(pair) - (0.03, 0.0, 0.0))
    np.testing.assert_allclose(trial.object_point(name, "grasp") - world.tcp_position(pair), grasp_offset, atol=1e-9)


def test_closing_outside_the_tolerance_grasps_nothing_and_is_a_misgrasp(kinematics):
    world, trial = new_trial(kinematics, 1)
    pair, name = trial.pending.pair, trial.pending.item
    before = trial.object_point(name, "base")
    records = pick(world, trial, pair, name, dz=TASKS.grasp.tolerance_m + 0.01)
    assert trial.objects[name].status == "free"
    np.testing.assert_allclose(trial.object_point(name, "base"), before)
    assert trial.progress == 0.0
    errors = kinds(records, "error")
    assert [(e.error, e.pair, e.object_name) for e in errors] == [("misgrasp", pair, trial.objects[name].kind)]
    assert "30 mm" in errors[0].detail and trial.errors["misgrasp"] == 1


def test_closing_on_nothing_far_from_every_item_is_no_error(kinematics):
    world, trial = new_trial(kinematics, 1)
    pair, name = trial.pending.pair, trial.pending.item
    far = TASKS.errors.misgrasp_factor * TASKS.grasp.tolerance_m + 0.01
    records = pick(world, trial, pair, name, dz=far)
    assert trial.objects[name].status == "free" and kinds(records, "error") == []


def test_moving_a_closed_gripper_onto_an_object_grasps_nothing(kinematics):
    world, trial = new_trial(kinematics, 1)
    pair, name = trial.pending.pair, trial.pending.item
    ready(world, trial, pair, gripper=CLOSED)
    grasp = trial.object_point(name, "grasp")
    records = go(world, trial, pair, grasp[:2], grasp[2], CLOSED)
    records += grip(world, trial, pair, CLOSED)
    assert trial.objects[name].status == "free"
    assert kinds(records, "error") == []  # no closing stroke near it: not a misgrasp either


def test_release_over_the_goal_places_and_elsewhere_drops(kinematics):
    world, trial = new_trial(kinematics, 1)
    pair, name = trial.pending.pair, trial.pending.item
    records = pick(world, trial, pair, name)
    assert trial.progress == pytest.approx(1 / 6)
    assert trial.pending.action == "place" and trial.pending.target == "pink_cup"
    slot = trial.slots("cup")[0][0]
    records += put(world, trial, pair, slot.xy, slot.entry_z + 0.012 + 0.01)
    assert trial.objects[name].status == "placed"
    np.testing.assert_allclose(trial.object_point(name, "base"), (*slot.xy, slot.support_z), atol=1e-9)
    assert trial.progress == pytest.approx(2 / 6)
    assert not kinds(records, "error")

    pair, name = trial.pending.pair, trial.pending.item
    pick(world, trial, pair, name)
    elsewhere = np.add(trial.object_point(name, "base")[:2], (0.0, 0.05 if pair == "left" else -0.05))
    line(world, trial, pair, (*elsewhere, LOW_Z))
    records = grip(world, trial, pair, OPEN)
    errors = kinds(records, "error")
    assert [e.error for e in errors] == ["drop"] and errors[0].object_name == trial.objects[name].kind
    assert trial.objects[name].status == "free"
    assert trial.object_point(name, "base")[2] == 0.0  # it fell to the table
    assert trial.progress == pytest.approx(2 / 6)  # the drop took back the grasp's share
    assert trial.errors["drop"] == 1


def test_a_release_at_the_cup_but_off_its_slot_is_a_misplacement_not_a_drop(kinematics):
    world, trial = new_trial(kinematics, 1)
    pair, name = trial.pending.pair, trial.pending.item
    pick(world, trial, pair, name)
    slot = trial.slots("cup")[0][0]
    tolerance = next(g.tolerance_xy_m for g in TASKS.task(1).goals if g.name == "cup")
    toward_pair = np.sign(world.T_world_base(pair)[1, 3] - slot.xy[1])
    off = np.add(slot.xy, (0.0, 2.0 * tolerance * toward_pair))  # twice the tolerance: what a hurried hand does
    records = put(world, trial, pair, off, slot.entry_z + 0.012 + 0.01)
    errors = kinds(records, "error")
    assert [e.error for e in errors] == ["misplacement"]
    assert "released 50 mm from a cup slot (tolerance 25 mm)" in errors[0].detail
    assert trial.objects[name].status == "free" and trial.errors["misplacement"] == 1


def test_a_tube_in_an_occupied_rack_hole_is_a_misplacement(kinematics):
    world, trial = new_trial(kinematics, 2)
    slot = trial.slots("rack")[1][0]
    tcp_z = slot.entry_z + TASKS.kinds["test_tube"].grasp_height_m + 0.005
    first = trial.pending
    pick(world, trial, first.pair, first.item)
    put(world, trial, first.pair, slot.xy, tcp_z)
    assert trial.objects[first.item].status == "placed" and trial.objects[first.item].slot == ("rack", 1)
    second = trial.pending
    assert second.action == "grasp" and second.item != first.item
    pick(world, trial, second.pair, second.item)
    records = put(world, trial, second.pair, slot.xy, tcp_z)
    errors = kinds(records, "error")
    assert [e.error for e in errors] == ["misplacement"]
    assert "full" in errors[0].detail
    assert trial.objects[second.item].status == "free"
    assert trial.object_point(second.item, "base")[2] == pytest.approx(slot.entry_z)  # resting on the rack


def present_tube(world, trial, tcp_z):
    """The left slave holds the tube with its open end (pointing at the right pair) near the middle."""
    pick(world, trial, "left", "test_tube")
    line(world, trial, "left", (0.26, 0.10, tcp_z))
    return trial.slots("tube_opening")[0][0]


def test_block_released_at_the_tube_opening_needs_the_tube_held_up(kinematics):
    world, trial = new_trial(kinematics, 3)
    assert trial.pending.item == "test_tube" and trial.pending.pair == "left"
    pick(world, trial, "right", "red_block")
    assert trial.pending.action == "grasp" and trial.pending.item == "test_tube"  # the goal is not open yet
    opening = present_tube(world, trial, tcp_z=0.028)  # held, but only 20 mm off the table (lift: 30 mm)
    block_tcp = opening.entry_z - 0.02 + TASKS.kinds["red_block"].grasp_height_m
    records = put(world, trial, "right", opening.xy, block_tcp)
    errors = kinds(records, "error")
    assert [e.error for e in errors] == ["misplacement"] and "not held" in errors[0].detail
    assert trial.objects["red_block"].status == "free"


def test_task3_succeeds_when_the_block_goes_into_the_lifted_tube(kinematics):
    world, trial = new_trial(kinematics, 3)
    opening = present_tube(world, trial, tcp_z=LOW_Z)
    assert trial.progress == pytest.approx(0.5)  # grasped and lifted
    assert trial.pending.action == "grasp" and trial.pending.pair == "right"
    records = pick(world, trial, "right", "red_block")
    assert trial.pending.action == "place" and trial.pending.target == "test_tube"
    z = opening.entry_z - 0.02 + TASKS.kinds["red_block"].grasp_height_m
    records += go(world, trial, "right", opening.xy, z)
    records += grip(world, trial, "right", OPEN)
    assert trial.done and trial.success
    end = kinds(records, "end")
    assert len(end) == 1 and end[0].success and end[0].progress == 1.0
    assert not kinds(records, "error")
    # the block went into the tube and moves with it
    block = trial.object_point("red_block", "base")
    np.testing.assert_allclose(block[:2], opening.xy, atol=1e-9)


def run_task(world, trial, slot_of):
    """Does whatever the pending sub-goal says until none is left."""
    records = []
    while trial.pending is not None and not trial.done:
        sub = trial.pending
        if sub.action == "grasp":
            records += pick(world, trial, sub.pair, sub.item)
        else:
            slot, z = slot_of(trial, sub)
            records += put(world, trial, sub.pair, slot.xy, z)
    return records


def test_task1_progress_rises_with_each_subgoal_and_ends_successful(kinematics):
    world, trial = new_trial(kinematics, 1, seed=5)

    def cup(trial, sub):
        slot = trial.slots("cup")[0][0]
        return slot, slot.entry_z + TASKS.kinds[sub.item].grasp_height_m + 0.01

    records = run_task(world, trial, cup)
    progress = [r.progress for r in kinds(records, "progress")]
    assert progress == pytest.approx([k / 6 for k in range(1, 7)])
    assert trial.done and trial.success and trial.progress == 1.0
    assert [r.kind for r in records][-1] == "end"
    assert all(trial.objects[n].status == "placed" for n in ("red_block", "green_block", "blue_block"))


def test_task2_fills_three_rack_holes(kinematics):
    world, trial = new_trial(kinematics, 2, seed=2)
    grasp_h = TASKS.kinds["test_tube"].grasp_height_m

    def free_hole(trial, sub):
        slot = next(s for s, n in trial.slots("rack") if n == 0)
        return slot, slot.entry_z + grasp_h + 0.005

    records = run_task(world, trial, free_hole)
    assert trial.success and not kinds(records, "error")
    assert sum(n for _, n in trial.slots("rack")) == 3


def test_subgoal_pair_follows_the_side_of_the_table(kinematics):
    for seed in range(6):
        _, trial = new_trial(kinematics, 1, seed)
        sub = trial.pending
        side = "left" if trial.object_point(sub.item)[1] >= 0.0 else "right"
        assert sub.pair == side


def test_table_collision_is_reported_once_per_contact(kinematics):
    world, trial = new_trial(kinematics, 1)
    ready(world, trial, "left")
    base = world.T_world_base("left")[:3, 3]
    line(world, trial, "left", np.add(base, (0.3, 0.0, 0.002)))
    q = world.slaves["left"].q.copy()
    while world.kinematics.fk(q)[2, 3] > -0.02:
        q[1] += 0.005  # shoulder further down: the TCP goes through the table
    world.slaves["left"].command(q)
    records = run(world, trial, 1.0)
    errors = kinds(records, "error")
    assert [e.error for e in errors] == ["collision"] and errors[0].pair == "left"
    assert "below the table top" in errors[0].detail
    world.slaves["left"].command(q - (0.0, 0.3, 0.0, 0.0, 0.0, 0.0))
    run(world, trial, 1.0)
    world.slaves["left"].command(q)
    assert [e.error for e in kinds(run(world, trial, 1.0), "error")] == ["collision"]


def test_trial_times_out_unsuccessful(kinematics):
    world, trial = new_trial(kinematics, 2)
    trial.update()
    world.step(TASKS.task(2).timeout_s - 0.5)
    assert not trial.update() and not trial.done
    world.step(0.5)
    records = trial.update()
    assert [(r.kind, r.error) for r in records] == [("error", "timeout"), ("end", None)]
    assert records[-1].success is False and trial.done and trial.success is False
    world.step(1.0)
    assert trial.update() == []


def test_start_records_then_abort(kinematics):
    _, trial = new_trial(kinematics, 1)
    first = trial.update()
    assert [r.kind for r in first] == ["start", "subgoal"]
    assert first[1].subgoal == f"grasp {trial.pending.item}" and first[1].pair == trial.pending.pair
    records = trial.abort("experimenter stop")
    assert [r.kind for r in records] == ["stop", "end"] and records[-1].success is False


def test_records_map_to_task_events_with_the_error_kind_first(kinematics):
    world, trial = new_trial(kinematics, 2)
    trial.update()
    world.step(TASKS.task(2).timeout_s)
    error = trial.update()[0]
    event = error.as_task_event(t_ns=5, participant="P07", group="C", task=2, trial=3)
    assert event.kind == "error" and event.detail.startswith("timeout: ")
    assert (event.participant, event.group, event.task, event.trial, event.t_ns) == ("P07", "C", 2, 3, 5)
