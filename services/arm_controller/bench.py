"""Planning benchmark: top-down IK and full approach plans to random reachable targets from random starts.

Run with `python -m services.arm_controller.bench [n]`; prints the result as JSON.
"""

import json
import sys
import time
from collections import Counter

import numpy as np

from common.runtime.health import peak_rss_bytes
from services.arm_controller.kinematics import ArmKinematics
from services.arm_controller.limits import PlanningLimits
from services.arm_controller.planning import ApproachPlanner, PlanRefusal

PLAN_P99_TARGET_MS = 5.0

# Where the PiPER reaches top-down (see tests/arm_controller/test_kinematics.py): radius from the base
# axis, azimuth and TCP height, in the pair's base frame.
TARGET_RADIUS_M = (0.12, 0.36)
TARGET_AZIMUTH_RAD = (-1.2, 1.2)
TARGET_Z_M = (0.02, 0.09)


def _random_start(kinematics: ArmKinematics, limits: PlanningLimits, rng: np.random.Generator) -> np.ndarray:
    """A random configuration within the joint limits whose TCP is in the workspace, above the table."""
    while True:
        q = rng.uniform(kinematics.lower, kinematics.upper)
        points = kinematics.distal_points(q)
        if (
            limits.workspace.contains(points[-1])
            and np.all(points[:, 2] >= limits.table_z + limits.table_clearance)
            and kinematics.keep_out_violation(q) is None
        ):
            return q


def _random_target(
    kinematics: ArmKinematics, limits: PlanningLimits, q_seed: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """A random TCP position inside the workspace box that has a top-down IK solution."""
    while True:
        r, azimuth, z = (rng.uniform(*span) for span in (TARGET_RADIUS_M, TARGET_AZIMUTH_RAD, TARGET_Z_M))
        p = np.array([r * np.cos(azimuth), r * np.sin(azimuth), z])
        if limits.workspace.contains(p) and kinematics.ik_top_down(p, q_seed) is not None:
            return p


def run_planning_benchmark(n: int = 500, seed: int = 0) -> dict:
    """Time `n` IK solves and `n` approach plans (IK + Ruckig + checks) on the default PiPER.

    Plans that are refused (e.g. a random start whose path would cross the table) are timed too and
    counted by reason.
    """
    kinematics = ArmKinematics.default()
    limits = PlanningLimits()
    planner = ApproachPlanner(kinematics, limits)
    rng = np.random.default_rng(seed)
    zero_offset = np.zeros(3)
    ik_ms, plan_ms, plan_cpu_ms, outcomes = [], [], [], Counter()
    for _ in range(n):
        q0 = _random_start(kinematics, limits, rng)
        p = _random_target(kinematics, limits, q0, rng)
        t0 = time.perf_counter()
        kinematics.ik_top_down(p, q0)
        t1, cpu1 = time.perf_counter(), time.thread_time()
        result = planner.plan(q0, p, zero_offset)
        t2, cpu2 = time.perf_counter(), time.thread_time()
        ik_ms.append((t1 - t0) * 1e3)
        plan_ms.append((t2 - t1) * 1e3)
        plan_cpu_ms.append((cpu2 - cpu1) * 1e3)
        outcomes[result.reason.value if isinstance(result, PlanRefusal) else "planned"] += 1
    plan_p99 = float(np.percentile(plan_ms, 99))
    return {
        "n": n,
        "plan_p50_ms": float(np.percentile(plan_ms, 50)),
        "plan_p99_ms": plan_p99,
        # CPU time of the planning thread: what the wall-clock p99 would be on an otherwise idle core.
        "plan_cpu_p99_ms": float(np.percentile(plan_cpu_ms, 99)),
        "ik_p50_ms": float(np.percentile(ik_ms, 50)),
        "ik_p99_ms": float(np.percentile(ik_ms, 99)),
        "outcomes": dict(outcomes),
        "peak_rss_bytes": peak_rss_bytes(),
        "target_plan_p99_ms": PLAN_P99_TARGET_MS,
        "meets_target": plan_p99 <= PLAN_P99_TARGET_MS,
    }


if __name__ == "__main__":
    print(json.dumps(run_planning_benchmark(int(sys.argv[1]) if len(sys.argv) > 1 else 500), indent=2))
