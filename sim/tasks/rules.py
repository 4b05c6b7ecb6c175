"""The task rules as functions of the objects: where a released item lands, which stages hold, what is next.

Stage satisfaction (progress): grasp = the item is held or placed; lift = held with its lowest point
`lift_height_m` above the table; place = resting in a slot of a goal that accepts it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping

import numpy as np

from sim.tasks.config import BlockForm, GoalSpec, ItemSpec, RackForm, Stage
from sim.tasks.objects import Slot, TaskObject
from sim.tasks.records import Subgoal
from sim.world import Pair


def _slots_around(
    item: TaskObject, goals: Iterable[GoalSpec], objects: Mapping[str, TaskObject]
) -> Iterator[tuple[float, GoalSpec, Slot]]:
    """Every goal slot but the item's own, with its horizontal distance from the item."""
    for goal in goals:
        host = objects[goal.host]
        if host is item:
            continue
        for slot in host.slots(goal.name):
            yield float(np.hypot(item.base[0] - slot.xy[0], item.base[1] - slot.xy[1])), goal, slot


def slot_under(
    item: TaskObject, goals: Iterable[GoalSpec], objects: Mapping[str, TaskObject], margin_m: float
) -> tuple[GoalSpec, Slot] | None:
    """The goal slot a released item is over (within the goal's tolerances), nearest first, or None."""
    best: tuple[float, GoalSpec, Slot] | None = None
    for d, goal, slot in _slots_around(item, goals, objects):
        if d > goal.tolerance_xy_m:
            continue
        if slot.at_point:
            centre_z = item.base[2] + item.height / 2.0
            fits = abs(centre_z - slot.entry_z) <= goal.max_release_height_m
        else:
            fits = slot.support_z - margin_m <= item.base[2] <= slot.entry_z + goal.max_release_height_m
        if fits and (best is None or d < best[0]):
            best = (d, goal, slot)
    return None if best is None else (best[1], best[2])


def slot_missed(
    item: TaskObject, goals: Iterable[GoalSpec], objects: Mapping[str, TaskObject], factor: float
) -> tuple[GoalSpec, float] | None:
    """The goal a released item missed: the nearest slot it is not over, but within `factor` × the goal's
    tolerance of (released at the cup or the rack, off its slot), with its distance; None when it is nowhere
    near one (a drop)."""
    near = [(d, goal) for d, goal, _ in _slots_around(item, goals, objects) if d <= factor * goal.tolerance_xy_m]
    return None if not near else min(near, key=lambda n: n[0])[::-1]


def refusal(
    goal: GoalSpec, slot: Slot, item: TaskObject, host: TaskObject, occupants: int, lift_m: float
) -> str | None:
    """Why `goal` does not take `item` in `slot` (a misplacement), or None when it does."""
    if item.kind not in goal.accepts:
        return f"{item.name} ({item.kind}) released in {goal.name}, which takes {', '.join(goal.accepts)}"
    if occupants >= goal.capacity:
        return f"{item.name} released in {goal.name} slot {slot.index}, which is full ({goal.capacity})"
    if goal.host_lifted and not (host.status == "held" and host.base[2] >= lift_m):
        return f"{item.name} released in {goal.name} while {host.name} is not held {lift_m:.2f} m up"
    return None


def support_height(xy: np.ndarray, objects: Iterable[TaskObject], falling: TaskObject) -> float:
    """Height a released item comes to rest on at `xy`: the table, or the top of a block or rack under it."""
    z = 0.0
    for obj in objects:
        if obj is falling or obj.status == "held" or not isinstance(obj.form, BlockForm | RackForm):
            continue
        if obj.covers(xy):
            z = max(z, float(obj.top()[2]))
    return z


def stage_holds(stage: Stage, item: TaskObject, lift_m: float) -> bool:
    if stage == "grasp":
        return item.status in ("held", "placed")
    if stage == "lift":
        return item.status == "held" and item.base[2] >= lift_m
    return item.status == "placed"


def satisfied(
    items: Mapping[str, ItemSpec], objects: Mapping[str, TaskObject], lift_m: float
) -> set[tuple[str, Stage]]:
    """Every (item, stage) that holds now."""
    return {
        (name, stage)
        for name, spec in items.items()
        for stage in spec.stages
        if stage_holds(stage, objects[name], lift_m)
    }


def progress(items: Mapping[str, ItemSpec], done: set[tuple[str, Stage]]) -> float:
    """Weighted share of satisfied stages, in [0, 1]."""
    total = sum(w for spec in items.values() for w in spec.weights)
    got = sum(
        w for spec in items.values() for s, w in zip(spec.stages, spec.weights, strict=True) if (spec.name, s) in done
    )
    return min(1.0, got / total)


def pending(
    items: Mapping[str, ItemSpec],
    objects: Mapping[str, TaskObject],
    done: set[tuple[str, Stage]],
    open_goal: Callable[[TaskObject], GoalSpec | None],
    handler: Callable[[TaskObject], Pair],
) -> Subgoal | None:
    """The next sub-goal: held items first (finish what is in hand), then items in the task's order.

    `open_goal(item)` gives a goal that can take the item now (or None); `handler(item)` the pair for it.
    An item whose next stage is place but that no goal can take now is passed over.
    """
    order = sorted(items, key=lambda n: objects[n].status != "held")
    for name in order:
        obj = objects[name]
        stage = next((s for s in items[name].stages if (name, s) not in done), None)
        if stage is None:
            continue
        if obj.status != "held":
            return Subgoal("grasp", name, name, obj.kind, handler(obj))
        if stage == "lift":
            return Subgoal("lift", name, name, obj.kind, obj.holder)  # type: ignore[arg-type]
        if stage == "place":
            goal = open_goal(obj)
            if goal is not None:
                host = objects[goal.host]
                return Subgoal("place", name, host.name, host.kind, obj.holder, goal.name)  # type: ignore[arg-type]
    return None


def side_of(y: float, centre_y: float) -> Pair:
    """The pair whose half of the table a point is on (left is +y)."""
    return "left" if y >= centre_y else "right"
