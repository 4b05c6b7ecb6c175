"""The study's three tasks in the simulator: objects, scene randomization, grasp/place rules, progress, records.

Progress weights (sim/config/tasks.toml, relative): Task 1 — each block grasped 1/6, placed 1/6; Task 2 —
each tube grasped 1/6, placed in a rack hole 1/6; Task 3 — tube grasped 1/4, tube lifted 1/4, block grasped
1/4, block in the held tube's opening 1/4. Progress reflects the state now: a dropped item loses its share.
"""

from __future__ import annotations

import numpy as np

from sim.tasks.config import TasksConfig, TaskSpec, load_tasks_config
from sim.tasks.layout import LayoutError
from sim.tasks.objects import Slot, TaskObject
from sim.tasks.records import Subgoal, TaskRecord
from sim.tasks.trial import TaskTrial
from sim.world import World


def start_trial(task_id: int, world: World, rng: np.random.Generator, config: TasksConfig | None = None) -> TaskTrial:
    """A new trial of task 1, 2 or 3 on `world`, its scene drawn from `rng`; starts at `world.t_s`."""
    config = config or load_tasks_config()
    return TaskTrial(config.task(task_id), config, world, rng)


__all__ = [
    "LayoutError",
    "Slot",
    "Subgoal",
    "TaskObject",
    "TaskRecord",
    "TaskSpec",
    "TaskTrial",
    "TasksConfig",
    "load_tasks_config",
    "start_trial",
]
