"""Task objects in the world: shape and colour (object table), pose, and what the task logic asks of them.

An object's pose is its `base` (the point of the table, or whatever it rests on, straight under its centre;
world frame, m) and a `yaw` about z. Blocks, cups, racks and upright tubes stand on their bottom face; a lying
tube's axis is horizontal along its yaw, open end first. Its points: `top` (highest point over the centre),
`surface` (what a camera straight above sees at the centre: the top, or the empty cup's inside floor) and
`grasp_point` (where the TCP closes on it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from services.perception.objects import ObjectClass
from sim.tasks.config import BlockForm, CupForm, Form, RackForm, TubeForm
from sim.world import Body, Box, Capsule, Cup, Cylinder, Pair, Rack

Status = Literal["fixture", "free", "held", "placed"]


@dataclass(frozen=True, slots=True)
class Slot:
    """One place of a goal: a point (world) and how items go there.

    Drop-in slots (cup, rack hole) take an item whose bottom passes `entry_z` on the way down; it rests on
    `support_z`. An at-point slot (a lying tube's open end) takes an item centred on (xy, entry_z).
    """

    goal: str
    index: int
    xy: tuple[float, float]
    entry_z: float
    support_z: float
    at_point: bool = False


@dataclass(slots=True)
class TaskObject:
    """One object of a trial and its state: free on the table, held by a pair, placed in a goal slot."""

    name: str
    kind: str
    form: Form
    size: tuple[float, float, float]
    rgb: tuple[int, int, int]
    base: np.ndarray
    yaw: float
    status: Status
    lying: bool = False
    holder: Pair | None = None
    last_holder: Pair | None = None
    slot: tuple[str, int] | None = None
    handler: Pair | None = None  # the pair that should handle it (items only)
    # held: base in the TCP frame and yaw minus the tool's; placed on an item: base and yaw relative to it
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_offset: float = 0.0

    @classmethod
    def create(
        cls, name: str, entry: ObjectClass, form: Form, base, yaw: float, *, fixture: bool, lying: bool = False
    ) -> TaskObject:
        size = form.size_m if form.size_m is not None else entry.size_m
        return cls(
            name=name,
            kind=entry.name,
            form=form,
            size=(float(size[0]), float(size[1]), float(size[2])),
            rgb=(int(entry.rgb[0]), int(entry.rgb[1]), int(entry.rgb[2])),
            base=np.asarray(base, dtype=float),
            yaw=float(yaw),
            status="fixture" if fixture else "free",
            lying=lying,
        )

    @property
    def height(self) -> float:
        """Vertical extent (m)."""
        return self.size[0] if self.lying else self.size[2]

    @property
    def width(self) -> float:
        """The opening at which the gripper's fingers touch it."""
        return min(self.size[0], self.size[1])

    @property
    def footprint_radius(self) -> float:
        """Radius of a circle about the centre that covers the object's footprint (m)."""
        if self.lying:
            return self.size[2] / 2.0
        if isinstance(self.form, BlockForm | RackForm):
            return math.hypot(self.size[0], self.size[1]) / 2.0
        return self.size[0] / 2.0

    @property
    def graspable(self) -> bool:
        return isinstance(self.form, BlockForm | TubeForm) and self.status != "held"

    def top(self) -> np.ndarray:
        return self._above(self.height)

    def grasp_point(self) -> np.ndarray:
        if not isinstance(self.form, BlockForm | TubeForm):
            raise ValueError(f"{self.name!r} ({self.kind}) is a fixture and has no grasp point")
        return self._above(self.height / 2.0 if self.lying else self.form.grasp_height_m)

    def surface(self) -> np.ndarray:
        """The point a camera straight above sees on the object's centre line (the empty cup's inside floor)."""
        if isinstance(self.form, CupForm):
            return self._above(self.form.floor_m)
        if isinstance(self.form, RackForm) and any(abs(x) < self.form.hole_radius_m for x in self.form.holes_x_m):
            return self._above(self.height - self.form.hole_depth_m)
        return self.top()

    def _above(self, dz: float) -> np.ndarray:
        return np.array([self.base[0], self.base[1], self.base[2] + dz])

    def covers(self, xy) -> bool:
        """Whether the point (world xy) lies on the object's footprint."""
        d = np.asarray(xy, dtype=float) - self.base[:2]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        along, across = c * d[0] + s * d[1], -s * d[0] + c * d[1]
        if self.lying:
            half = self.size[2] / 2.0 - self.size[0] / 2.0
            return math.hypot(max(abs(along) - half, 0.0), across) <= self.size[0] / 2.0
        if isinstance(self.form, BlockForm | RackForm):
            return abs(along) <= self.size[0] / 2 and abs(across) <= self.size[1] / 2
        return math.hypot(d[0], d[1]) <= self.size[0] / 2

    def slots(self, goal: str) -> list[Slot]:
        """The places this object offers as the host of `goal`."""
        top = float(self.base[2] + self.height)
        if isinstance(self.form, CupForm):
            return [Slot(goal, 0, self._xy(0.0), top, float(self.base[2] + self.form.floor_m))]
        if isinstance(self.form, RackForm):
            bottom = top - self.form.hole_depth_m
            return [Slot(goal, k, self._xy(x), top, bottom) for k, x in enumerate(self.form.holes_x_m)]
        if isinstance(self.form, TubeForm) and self.lying:
            axis_z = float(self.base[2] + self.height / 2.0)
            return [Slot(goal, 0, self._xy(self.size[2] / 2.0), axis_z, axis_z, at_point=True)]
        if isinstance(self.form, TubeForm):
            return [Slot(goal, 0, self._xy(0.0), top, top)]
        raise ValueError(f"object {self.name!r} ({self.kind}) is a block and hosts no goal")

    def _xy(self, along_x: float) -> tuple[float, float]:
        return (
            float(self.base[0] + along_x * math.cos(self.yaw)),
            float(self.base[1] + along_x * math.sin(self.yaw)),
        )

    def body(self) -> Body:
        """The object's renderable shape."""
        x, y, z = (float(v) for v in self.base)
        sx, sy, sz = self.size
        if isinstance(self.form, BlockForm):
            return Box((x, y, z + sz / 2), (sx / 2, sy / 2, sz / 2), self.yaw, self.rgb)
        if isinstance(self.form, TubeForm) and self.lying:
            r, half = sx / 2, sz / 2 - sx / 2
            dx, dy = half * math.cos(self.yaw), half * math.sin(self.yaw)
            return Capsule((x - dx, y - dy, z + r), (x + dx, y + dy, z + r), r, self.rgb)
        if isinstance(self.form, TubeForm):
            return Cylinder((x, y, z), sx / 2, sz, self.rgb)
        if isinstance(self.form, CupForm):
            return Cup((x, y, z), sx / 2, sx / 2 - self.form.wall_m, sz, self.form.floor_m, self.rgb)
        holes = tuple((hx, 0.0) for hx in self.form.holes_x_m)
        return Rack(
            (x, y, z + sz / 2), (sx / 2, sy / 2, sz / 2), self.yaw, holes,
            self.form.hole_radius_m, self.form.hole_depth_m, self.rgb,
        )  # fmt: skip
