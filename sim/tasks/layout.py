"""Scene randomization: where a trial's objects start, drawn from a seeded generator.

Fixtures (cup, rack) are jittered about their nominal spot; items are drawn in the region of the pair that
handles them. Every draw keeps `min_gap_m` between footprints and is kept only if the handling pair reaches
it top-down (ArmKinematics.ik_top_down at the grasp point and `approach_height_m` above it). Each slot of a
goal on a fixture must be reachable top-down by every pair that may bring it an item, at the TCP heights of
an accepted item resting in the slot and of one whose bottom is at the slot's entry (over the rim).
"""

from __future__ import annotations

import math

import numpy as np

from services.perception.objects import ObjectTable
from sim.tasks.config import BlockForm, TasksConfig, TaskSpec, TubeForm
from sim.tasks.objects import TaskObject
from sim.world import PAIRS, Pair, World


class LayoutError(RuntimeError):
    """No admissible position was found for an object within the configured number of draws."""


def lay_out(
    spec: TaskSpec, config: TasksConfig, table: ObjectTable, world: World, rng: np.random.Generator
) -> list[TaskObject]:
    """The trial's objects at their initial poses, fixtures first, then items in the task's order."""
    layout = config.layout
    reach = _Reach(world, layout.approach_height_m)
    placed: list[TaskObject] = []
    for fx in spec.fixtures:
        form = config.kinds[fx.kind]
        for _ in range(layout.max_tries):
            xy = np.asarray(fx.at_xy_m) + rng.uniform(-fx.jitter_m, fx.jitter_m, 2)
            yaw = math.radians(fx.yaw_deg)
            obj = TaskObject.create(fx.name, table.get(fx.kind), form, (*xy, 0.0), yaw, fixture=True)
            if _clear(obj, placed, layout.min_gap_m) and _slots_reachable(obj, spec, config, reach):
                placed.append(obj)
                break
        else:
            raise LayoutError(
                f"task {spec.id}: no reachable position for fixture {fx.name!r} within ±{fx.jitter_m} m of "
                f"{list(fx.at_xy_m)} after {layout.max_tries} draws"
            )
    for item in spec.items:
        form = config.kinds[item.kind]
        yaw_range = item.yaw_deg or (-layout.item_yaw_deg, layout.item_yaw_deg)
        for _ in range(layout.max_tries):
            side: Pair = PAIRS[int(rng.integers(2))] if item.pair == "side" else item.pair
            region = spec.regions[side]
            base = (rng.uniform(*region.x_m), rng.uniform(*region.y_m), 0.0)
            yaw = math.radians(rng.uniform(*yaw_range))
            obj = TaskObject.create(item.name, table.get(item.kind), form, base, yaw, fixture=False, lying=item.lying)
            obj.handler = side
            if _clear(obj, placed, layout.min_gap_m) and reach(side, obj.grasp_point(), approach=True):
                placed.append(obj)
                break
        else:
            raise LayoutError(
                f"task {spec.id}: no reachable, clear position for item {item.name!r} in the {item.pair} region(s) "
                f"after {layout.max_tries} draws; widen the region or lower layout.min_gap_m"
            )
    return placed


class _Reach:
    """Top-down reachability of a world point by a pair's slave, at the point and above it."""

    def __init__(self, world: World, approach_m: float) -> None:
        self._world = world
        self._above = np.array([0.0, 0.0, approach_m])
        self._seed = np.asarray(world.config.home_q, dtype=float)

    def __call__(self, pair: Pair, p_world: np.ndarray, approach: bool = False) -> bool:
        kin = self._world.kinematics
        for p in (p_world, p_world + self._above) if approach else (p_world,):
            if kin.ik_top_down(self._world.to_base(pair, p), self._seed) is None:
                return False
        return True


def _clear(obj: TaskObject, others: list[TaskObject], gap: float) -> bool:
    for other in others:
        if np.hypot(*(obj.base[:2] - other.base[:2])) < obj.footprint_radius + other.footprint_radius + gap:
            return False
    return True


def _slots_reachable(host: TaskObject, spec: TaskSpec, config: TasksConfig, reach: _Reach) -> bool:
    for goal in spec.goals:
        if goal.host != host.name:
            continue
        pairs = {p for i in spec.items if i.kind in goal.accepts for p in (PAIRS if i.pair == "side" else (i.pair,))}
        heights = {f.grasp_height_m for k in goal.accepts if isinstance(f := config.kinds[k], BlockForm | TubeForm)}
        for slot in host.slots(goal.name):
            for pair in sorted(pairs):
                for z in {slot.support_z + h for h in heights} | {slot.entry_z + h for h in heights}:
                    if not reach(pair, np.array([*slot.xy, z])):
                        return False
    return True
