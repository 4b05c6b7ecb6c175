"""The task catalogue's configuration (sim/config/tasks.toml), checked against the perception object table."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import msgspec

from services.perception.objects import ObjectTable, load_object_table
from sim.config import TASKS_TOML, load_sim_config

Stage = Literal["grasp", "lift", "place"]
PairRule = Literal["side", "left", "right"]


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")


Size = tuple[float, float, float]


class BlockForm(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="form", tag="block"):
    """A box the gripper picks up; the TCP grasps it `grasp_height_m` above its bottom."""

    grasp_height_m: float
    size_m: Size | None = None  # the simulator's size where it differs from the object table's


class TubeForm(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="form", tag="tube"):
    """A test tube: upright, grasped `grasp_height_m` above its bottom, or lying, grasped at its middle."""

    grasp_height_m: float
    size_m: Size | None = None


class CupForm(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="form", tag="cup"):
    """An open cylinder with walls `wall_m` thick and an inside floor `floor_m` above its bottom."""

    wall_m: float
    floor_m: float
    size_m: Size | None = None


class RackForm(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="form", tag="rack"):
    """A box with blind holes along its long (x) axis."""

    holes_x_m: tuple[float, ...]
    hole_radius_m: float
    hole_depth_m: float
    size_m: Size | None = None


Form = BlockForm | TubeForm | CupForm | RackForm
ITEM_FORMS = (BlockForm, TubeForm)


class GraspConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    tolerance_m: float
    close_margin_m: float
    release_margin_m: float
    lift_height_m: float


class ErrorConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    table_margin_m: float
    misplace_factor: float  # released within this many goal tolerances of a slot (but not over one): misplaced
    empty_close_m: float  # a gripper that closes below this opening with nothing attached closed on nothing
    misgrasp_factor: float  # ... within this many grasp tolerances of an item's grasp point: a misgrasp


class LayoutConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    min_gap_m: float
    approach_height_m: float
    max_tries: int
    item_yaw_deg: float


class Region(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A rectangle of the table (world frame, m) where a pair's items are placed."""

    x_m: tuple[float, float]
    y_m: tuple[float, float]


class FixtureSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """An object that stays put (cup, rack): nominal position, random jitter (m) and yaw (deg)."""

    name: str
    kind: str
    at_xy_m: tuple[float, float]
    jitter_m: float
    yaw_deg: float


class ItemSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """An object the operator moves, the pair that handles it, its sub-goal stages and their weights."""

    name: str
    kind: str
    pair: PairRule
    stages: tuple[Stage, ...]
    weights: tuple[float, ...]
    lying: bool = False  # a tube lying on the table, its open end at +x of its yaw
    yaw_deg: tuple[float, float] | None = None  # yaw range; None: ±layout.item_yaw_deg


class GoalSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Where items go: the slots of `host` (cup axis, rack holes, tube opening), what they accept, how many.

    An item released with its axis within `tolerance_xy_m` of a slot and its bottom at most
    `max_release_height_m` above the slot's entry lands in it. `host_lifted`: the host must be held and lifted.
    """

    name: str
    host: str
    accepts: tuple[str, ...]
    capacity: int
    tolerance_xy_m: float
    max_release_height_m: float
    host_lifted: bool


class TaskSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    id: int
    name: str
    timeout_s: float
    regions: dict[str, Region]
    fixtures: tuple[FixtureSpec, ...]
    items: tuple[ItemSpec, ...]
    goals: tuple[GoalSpec, ...]

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fixtures) + tuple(i.name for i in self.items)


class TasksConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    grasp: GraspConfig
    errors: ErrorConfig
    layout: LayoutConfig
    kinds: dict[str, Form]
    tasks: tuple[TaskSpec, ...]

    def task(self, task_id: int) -> TaskSpec:
        for spec in self.tasks:
            if spec.id == task_id:
                return spec
        raise KeyError(f"no task {task_id}; the catalogue has tasks {[t.id for t in self.tasks]}")


def validate_tasks(config: TasksConfig, table: ObjectTable) -> TasksConfig:
    """Refuses kinds the object table lacks or whose form does not fit its shape, and inconsistent tasks."""
    for name in ("tolerance_m", "close_margin_m", "release_margin_m", "lift_height_m"):
        _positive(f"grasp {name}", getattr(config.grasp, name))
    _positive("errors table_margin_m", config.errors.table_margin_m)
    if not config.errors.misplace_factor >= 1.0:
        raise ValueError(f"errors misplace_factor must be ≥ 1 (goal tolerances), got {config.errors.misplace_factor}")
    _positive("errors empty_close_m", config.errors.empty_close_m)
    if not config.errors.misgrasp_factor >= 1.0:
        raise ValueError(f"errors misgrasp_factor must be ≥ 1 (grasp tolerances), got {config.errors.misgrasp_factor}")
    _positive("layout approach_height_m", config.layout.approach_height_m)
    if config.layout.max_tries < 1 or config.layout.min_gap_m < 0.0:
        raise ValueError("layout max_tries must be ≥ 1 and min_gap_m ≥ 0")
    for kind, form in config.kinds.items():
        if form.size_m is not None and min(form.size_m) <= 0.0:
            raise ValueError(f"kind {kind!r}: size_m {list(form.size_m)} must be positive")
        shape = table.get(kind).shape
        want = "box" if isinstance(form, BlockForm | RackForm) else "cylinder"
        if shape != want:
            raise ValueError(
                f"kind {kind!r}: form {type(form).__name__} needs a {want}, the object table has a {shape}"
            )
    ids = [t.id for t in config.tasks]
    if len(set(ids)) != len(ids):
        raise ValueError(f"task ids must be unique, got {ids}")
    for spec in config.tasks:
        _validate_task(spec, config)
    return config


def _validate_task(spec: TaskSpec, config: TasksConfig) -> None:
    where = f"task {spec.id} ({spec.name})"
    _positive(f"{where} timeout_s", spec.timeout_s)
    names = spec.object_names
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: object names must be unique, got {list(names)}")
    for obj in (*spec.fixtures, *spec.items):
        if obj.kind not in config.kinds:
            raise ValueError(f"{where}: object {obj.name!r} has kind {obj.kind!r}, not in [kinds]")
    for item in spec.items:
        if not isinstance(config.kinds[item.kind], ITEM_FORMS):
            raise ValueError(f"{where}: item {item.name!r} of kind {item.kind!r} cannot be picked up")
        if item.lying and not isinstance(config.kinds[item.kind], TubeForm):
            raise ValueError(f"{where}: item {item.name!r}: only tubes can lie on the table")
        if not item.stages or len(item.weights) != len(item.stages) or min(item.weights) <= 0.0:
            raise ValueError(f"{where}: item {item.name!r} needs stages with one positive weight each")
        if "place" in item.stages and not any(item.kind in g.accepts for g in spec.goals):
            raise ValueError(f"{where}: item {item.name!r} has a place stage but no goal accepts {item.kind!r}")
        sides = ("left", "right") if item.pair == "side" else (item.pair,)
        for side in sides:
            if side not in spec.regions:
                raise ValueError(f"{where}: item {item.name!r} needs a region for the {side} pair")
    for goal in spec.goals:
        if goal.host not in names:
            raise ValueError(f"{where}: goal {goal.name!r} is hosted by unknown object {goal.host!r}")
        if isinstance(config.kinds[_kind_of(spec, goal.host)], BlockForm):
            raise ValueError(f"{where}: goal {goal.name!r}: a block cannot host a goal")
        unknown = [k for k in goal.accepts if k not in config.kinds]
        if unknown or goal.capacity < 1:
            raise ValueError(f"{where}: goal {goal.name!r} accepts unknown kinds {unknown} or has capacity < 1")
        _positive(f"{where}: goal {goal.name!r} tolerance_xy_m", goal.tolerance_xy_m)
    for side, region in spec.regions.items():
        if side not in ("left", "right") or region.x_m[0] >= region.x_m[1] or region.y_m[0] >= region.y_m[1]:
            raise ValueError(f"{where}: region {side!r} must be 'left'/'right' with min < max, got {region}")


def _kind_of(spec: TaskSpec, name: str) -> str:
    return next(o.kind for o in (*spec.fixtures, *spec.items) if o.name == name)


def load_tasks_config(
    path: str | Path | None = None, overrides: list[str] | None = None, table: ObjectTable | None = None
) -> TasksConfig:
    """The task catalogue from `path` (default: sim/config/tasks.toml), validated against the object table."""
    config = load_sim_config(TASKS_TOML, TasksConfig, path, overrides)
    try:
        return validate_tasks(config, table or load_object_table())
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{path or TASKS_TOML}: {exc}") from None
