"""One trial of a task: its objects on the world's table, the grasp/place/error rules, progress, records.

Call `update()` after each world step. A slave's gripper closing (opening below an object's width plus
`close_margin_m`, and falling) with its TCP within `tolerance_m` of the object's grasp point attaches the
object; it then follows the TCP and the fingers stop at its width. Opening past the width plus
`release_margin_m` releases it: over a goal slot that takes it → placed; over a slot that does not (wrong
kind, full, host not held up) → misplacement error; elsewhere → drop error. Both errors leave the item where
it falls (straight down, onto the table or a block or rack). A gripper that closes on nothing (its opening
falls below `empty_close_m` with no object attached) within `misgrasp_factor` grasp tolerances of an item's
grasp point is a misgrasp error; closing on nothing far from every item is no error. A TCP or held object more
than `table_margin_m` below the table top is a collision error (once per contact). At `timeout_s` the trial
ends unsuccessful; when every stage holds it ends successful.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Literal

import numpy as np

from services.arm_controller.top_down_ik import tool_yaw
from services.perception.objects import ObjectTable, load_object_table
from sim.tasks import rules
from sim.tasks.config import GoalSpec, TasksConfig, TaskSpec
from sim.tasks.layout import lay_out
from sim.tasks.objects import Slot, TaskObject
from sim.tasks.records import ErrorKind, RecordKind, Subgoal, TaskRecord
from sim.world import PAIRS, Body, Pair, World, apply_pose, invert_pose

Point = Literal["base", "top", "surface", "grasp"]
Frame = Literal["world", "left", "right"]


class TaskTrial:
    """A running trial on `world` (whose time it reads). Records queue up from construction on; `update` and
    `abort` hand them out."""

    def __init__(
        self,
        spec: TaskSpec,
        config: TasksConfig,
        world: World,
        rng: np.random.Generator,
        table: ObjectTable | None = None,
    ) -> None:
        self.spec = spec
        self._cfg = config
        self._world = world
        self.objects: dict[str, TaskObject] = {
            o.name: o for o in lay_out(spec, config, table or load_object_table(), world, rng)
        }
        self._items = {i.name: i for i in spec.items}
        self._occupants: dict[tuple[str, int], list[str]] = {}
        self._centre_y = float(np.mean([world.T_world_base(p)[1, 3] for p in PAIRS]))
        for pair in PAIRS:  # nothing is in any gripper when a trial begins
            world.slaves[pair].set_gripper_stop(None)
        self._grip = {p: world.slaves[p].gripper_m for p in PAIRS}
        self._touching = dict.fromkeys(PAIRS, False)
        self.t_start = world.t_s
        self.errors: Counter[str] = Counter()
        self.done = False
        self.success: bool | None = None
        self._inputs: tuple | None = None
        self._done_stages = rules.satisfied(self._items, self.objects, self._lift)
        self.progress = rules.progress(self._items, self._done_stages)
        self.pending: Subgoal | None = self._pending()
        self._out: list[TaskRecord] = []
        self._emit("start", detail=f"task {spec.id} {spec.name}")
        self._emit_subgoal()

    @property
    def _lift(self) -> float:
        return self._cfg.grasp.lift_height_m

    def update(self) -> list[TaskRecord]:
        """Apply the rules to the world as it is now; the records since the last call."""
        world = self._world
        if not self.done:
            self._follow(world)
            for pair in PAIRS:
                self._gripper_rules(pair, world)
                self._collision_rule(pair, world)
            self._refresh()
            if not self.done and world.t_s - self.t_start >= self.spec.timeout_s:
                self._emit("error", error="timeout", detail=f"trial reached its {self.spec.timeout_s:.0f} s limit")
                self._end(False)
        return self._drain()

    def abort(self, reason: str) -> list[TaskRecord]:
        """End the trial now, unsuccessful (experimenter or operator stop)."""
        if not self.done:
            self._emit("stop", detail=reason)
            self._end(False)
        return self._drain()

    def bodies(self) -> tuple[tuple[Body, ...], tuple[Body, ...]]:
        """(fixed, moving) shapes of the objects: held ones, and those resting on a held one, move."""
        fixed, moving = [], []
        for obj in self.objects.values():
            (moving if self._carried(obj) else fixed).append(obj.body())
        return tuple(fixed), tuple(moving)

    def object_point(self, name: str, point: Point = "top", frame: Frame = "world") -> np.ndarray:
        """Ground truth: a point of object `name` in the world frame or a pair's base frame (m)."""
        obj = self._object(name)
        p = (
            obj.base.copy()
            if point == "base"
            else {"top": obj.top, "surface": obj.surface, "grasp": obj.grasp_point}[point]()
        )
        return p if frame == "world" else self._world.to_base(frame, p)

    def slots(self, goal: str) -> list[tuple[Slot, int]]:
        """Every slot of `goal` (world frame) with how many items are in it."""
        spec = self._goal(goal)
        return [(s, len(self._occupants.get((goal, s.index), []))) for s in self.objects[spec.host].slots(goal)]

    # rules

    def _follow(self, world: World) -> None:
        for obj in self.objects.values():
            if obj.status == "held":
                T = world.tcp_pose(obj.holder)  # type: ignore[arg-type]
                obj.base = apply_pose(T, obj.offset)
                obj.yaw = tool_yaw(T[:3, :3]) + obj.yaw_offset
        for obj in self.objects.values():
            host = self._host(obj)
            if host is not None and host.status != "fixture":
                c, s = math.cos(host.yaw), math.sin(host.yaw)
                dx, dy, dz = obj.offset
                obj.base = host.base + np.array([c * dx - s * dy, s * dx + c * dy, dz])
                obj.yaw = host.yaw + obj.yaw_offset

    def _gripper_rules(self, pair: Pair, world: World) -> None:
        opening, before = world.slaves[pair].gripper_m, self._grip[pair]
        self._grip[pair] = opening
        held = next((o for o in self.objects.values() if o.holder == pair), None)
        if held is None and opening < before - 1e-9:
            grasped = self._try_grasp(pair, world, before, opening)
            empty = self._cfg.errors.empty_close_m
            if not grasped and before >= empty > opening:
                self._misgrasp_rule(pair, world)
        elif held is not None and opening > held.width + self._cfg.grasp.release_margin_m:
            self._release(pair, held, world)

    def _try_grasp(self, pair: Pair, world: World, before: float, opening: float) -> bool:
        g = self._cfg.grasp
        tcp = world.tcp_pose(pair)
        best: tuple[float, TaskObject] | None = None
        for name in self._items:
            obj = self.objects[name]
            if not obj.graspable or opening > obj.width + g.close_margin_m or before < obj.width - g.close_margin_m:
                continue
            d = float(np.linalg.norm(tcp[:3, 3] - obj.grasp_point()))
            if d <= g.tolerance_m and (best is None or d < best[0]):
                best = (d, obj)
        if best is None:
            return False
        obj = best[1]
        self._leave_slot(obj)
        obj.status, obj.holder, obj.last_holder = "held", pair, pair
        obj.offset = apply_pose(invert_pose(tcp), obj.base)
        obj.yaw_offset = obj.yaw - tool_yaw(tcp[:3, :3])
        world.slaves[pair].set_gripper_stop(obj.width)
        return True

    def _misgrasp_rule(self, pair: Pair, world: World) -> None:
        """The gripper just closed on nothing: a misgrasp if an item was within reach of the fingers."""
        tcp = world.tcp_pose(pair)[:3, 3]
        reach = self._cfg.errors.misgrasp_factor * self._cfg.grasp.tolerance_m
        near = [
            (float(np.linalg.norm(tcp - o.grasp_point())), o)
            for o in (self.objects[name] for name in self._items)
            if o.graspable
        ]
        d, obj = min(near, key=lambda x: x[0], default=(math.inf, None))
        if obj is not None and d <= reach:
            why = f"{pair} gripper closed {d * 1000:.0f} mm from the {obj.kind}'s grasp point (tolerance "
            self._emit(
                "error",
                error="misgrasp",
                obj=obj,
                pair=pair,
                detail=f"{why}{self._cfg.grasp.tolerance_m * 1000:.0f} mm)",
            )

    def _release(self, pair: Pair, obj: TaskObject, world: World) -> None:
        world.slaves[pair].set_gripper_stop(None)
        obj.status, obj.holder = "free", None
        found = rules.slot_under(obj, self.spec.goals, self.objects, self._cfg.errors.table_margin_m)
        if found is None:
            missed = rules.slot_missed(obj, self.spec.goals, self.objects, self._cfg.errors.misplace_factor)
            z = self._fall(obj)
            if missed is not None:
                goal, d = missed
                why = (f"{obj.name} released {1000 * d:.0f} mm from a {goal.name} slot (tolerance "
                       f"{1000 * goal.tolerance_xy_m:.0f} mm); it fell to z = {z:.3f} m")  # fmt: skip
                self._emit("error", error="misplacement", obj=obj, pair=pair, detail=why)
            else:
                why = f"{obj.name} dropped; it fell to z = {z:.3f} m"
                self._emit("error", error="drop", obj=obj, pair=pair, detail=why)
            return
        goal, slot = found
        host = self.objects[goal.host]
        occupants = self._occupants.setdefault((goal.name, slot.index), [])
        why = rules.refusal(goal, slot, obj, host, len(occupants), self._lift)
        if why is not None:
            self._fall(obj)
            self._emit("error", error="misplacement", obj=obj, pair=pair, detail=why)
            return
        stacked = sum(self.objects[n].height for n in occupants)
        z = slot.entry_z - obj.height / 2.0 if slot.at_point else slot.support_z + stacked
        obj.base = np.array([slot.xy[0], slot.xy[1], z])
        obj.status, obj.slot = "placed", (goal.name, slot.index)
        occupants.append(obj.name)
        c, s = math.cos(host.yaw), math.sin(host.yaw)
        d = obj.base - host.base
        obj.offset = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
        obj.yaw_offset = obj.yaw - host.yaw

    def _fall(self, obj: TaskObject) -> float:
        z = rules.support_height(obj.base[:2], self.objects.values(), obj)
        obj.base = np.array([obj.base[0], obj.base[1], z])
        return z

    def _leave_slot(self, obj: TaskObject) -> None:
        if obj.slot is not None:
            self._occupants[obj.slot].remove(obj.name)
            obj.slot = None

    def _collision_rule(self, pair: Pair, world: World) -> None:
        margin = self._cfg.errors.table_margin_m
        tcp_z = float(world.tcp_position(pair)[2])
        held = next((o for o in self.objects.values() if o.holder == pair), None)
        what, depth = ("TCP", -tcp_z)
        if held is not None and -held.base[2] > depth:
            what, depth = (held.name, -float(held.base[2]))
        touching = depth > margin
        if touching and not self._touching[pair]:
            self._emit(
                "error", error="collision", obj=held, pair=pair,
                detail=f"{pair} {what} {depth * 1000:.0f} mm below the table top (margin {margin * 1000:.0f} mm)",
            )  # fmt: skip
        self._touching[pair] = touching

    # progress, sub-goals, records

    def _refresh(self) -> None:
        # the stages and the pending sub-goal are functions of what this key holds: skip them while it stands
        key = self._rule_inputs()
        if key == self._inputs:
            return
        self._inputs = key
        done = rules.satisfied(self._items, self.objects, self._lift)
        gained, lost = done - self._done_stages, self._done_stages - done
        self._done_stages = done
        self.progress = rules.progress(self._items, done)
        for (name, stage), achieved in sorted([(k, True) for k in gained] + [(k, False) for k in lost]):
            obj = self.objects[name]
            self._emit(
                "progress", obj=obj, pair=obj.holder or obj.last_holder or "", subgoal=f"{stage} {name}",
                detail="achieved" if achieved else "undone",
            )  # fmt: skip
        pending = self._pending()
        if pending != self.pending:
            self.pending = pending
            self._emit_subgoal()
        if len(done) == sum(len(i.stages) for i in self._items.values()):
            self._end(True)

    def _rule_inputs(self) -> tuple:
        """What stages, progress and the pending sub-goal depend on: each object's status, holder and slot,
        whether it is held high enough to count as lifted, and which side of the table it is on."""
        lift, centre = self._lift, self._centre_y
        return tuple(
            (o.status, o.holder, o.slot, o.status == "held" and o.base[2] >= lift, o.base[1] >= centre)
            for o in self.objects.values()
        )

    def _pending(self) -> Subgoal | None:
        return rules.pending(self._items, self.objects, self._done_stages, self._open_goal, self._handler)

    def _open_goal(self, item: TaskObject) -> GoalSpec | None:
        for goal in self.spec.goals:
            if item.kind not in goal.accepts:
                continue
            host = self.objects[goal.host]
            for slot in host.slots(goal.name):
                n = len(self._occupants.get((goal.name, slot.index), []))
                if rules.refusal(goal, slot, item, host, n, self._lift) is None:
                    return goal
        return None

    def _handler(self, obj: TaskObject) -> Pair:
        rule = self._items[obj.name].pair
        return rules.side_of(float(obj.base[1]), self._centre_y) if rule == "side" else rule

    def _end(self, success: bool) -> None:
        self.done, self.success = True, success
        for pair in PAIRS:
            self._world.slaves[pair].set_gripper_stop(None)
        self._emit("end", success=success, detail=f"progress {self.progress:.2f}")

    def _emit(
        self,
        kind: RecordKind,
        *,
        obj: TaskObject | None = None,
        pair: str = "",
        subgoal: str = "",
        success: bool | None = None,
        error: ErrorKind | None = None,
        detail: str = "",
    ) -> None:
        if error is not None:
            self.errors[error] += 1
        record = TaskRecord(
            self._world.t_s, kind, self.progress, subgoal, obj.kind if obj else "", pair, success, error, detail
        )
        self._out.append(record)

    def _emit_subgoal(self) -> None:
        p = self.pending
        if p is None:
            self._emit("subgoal", detail="none open")
        else:
            self._out.append(TaskRecord(self._world.t_s, "subgoal", self.progress, p.text, p.target_kind, p.pair))

    def _drain(self) -> list[TaskRecord]:
        out, self._out = self._out, []
        return out

    def _carried(self, obj: TaskObject) -> bool:
        host = self._host(obj)
        return obj.status == "held" or (host is not None and host.status == "held")

    def _host(self, obj: TaskObject) -> TaskObject | None:
        if obj.status != "placed" or obj.slot is None:
            return None
        return self.objects[self._goal(obj.slot[0]).host]

    def _goal(self, name: str) -> GoalSpec:
        for goal in self.spec.goals:
            if goal.name == name:
                return goal
        raise KeyError(f"task {self.spec.id} has no goal {name!r}; it has {[g.name for g in self.spec.goals]}")

    def _object(self, name: str) -> TaskObject:
        try:
            return self.objects[name]
        except KeyError:
            raise KeyError(f"task {self.spec.id} has no object {name!r}; it has {sorted(self.objects)}") from None
