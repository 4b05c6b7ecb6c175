"""World-free study harness: simulate a group's affect, annotations and the paper's state proportions quickly.

Procedure. Each participant (traits drawn from [population]) does tasks 1, 2, 3 × three trials in that order,
with `rest_s` between trials (fatigue carries over and recovers). A trial is the task's stages from
[calibration.tasks] (reach, grasp alignment, carry, place/insert, ...), each lasting its time / skill with a
log-normal spread; a stage that can end in an error draws it from sim/operator/errors.py at its end (misgrasp
and misplacement redo the stage, a drop redoes the sub-goal). Progress is the share of stages done, so it
ramps from 0 to 1 over the trial; a trial stops at its time limit. The affect process runs at `dt_s` with that
progress, the precision flag of the current stage, fatigue and the assistance state; errors and achieved
sub-goals go to its hooks. Group A never assists. Group C assists (as eq. affect-trigger would, with the
estimator's lag folded into `detect_s`) once the operator has been adverse for `detect_s`, with cooldown
`cooldown_s`; group B assists (the geometry rule) once a precision stage has lasted `linger_s`. An assisted
stage takes `assisted_speedup` of its time and errs `assisted_error_factor` as often; the episode ends with
the stage or an error; the operator noticed the cue in advance with probability `notice_prob`. The moments
of sim/annotation.py are flagged and annotated, and the proportions are computed as the paper does: per
(participant, task, trial, 5 % progress bin) cell, the share of each category among the cell's annotations,
then the mean over non-empty cells.

Two ways to run it. The world-free harness above takes a second and shows the shape of the process (the
phases, the task-2 peak, what assistance does). `--world` runs group A in the simulator itself
(`simulate_in_world`: the world, the operator's reaches and errors, the same participants and seeds as
`asa sim study`), which is what a study measures: its trials last what the simulated hands take, not the
stage times of [calibration.tasks]. The defaults are tuned against `--world`.

Result with the defaults in operator.toml, `python -m sim.operator.calibrate --world --participants 10 --jobs 2
--seed S` (about a minute on 2 cores):

    seed  productive  neutral  adverse   adverse T1 / T2 / T3   trial s T1 / T2 / T3
    1     58.0        30.0     12.0      7.4 / 19.5 / 9.0       83 / 155 / 61
    2     57.2        30.1     12.7      7.8 / 22.0 / 8.2       66 / 137 / 49
    3     56.0        28.5     15.5      10.7 / 23.2 / 12.7     74 / 140 / 64
    paper 56.7        29.9     13.4      (Table II, row A)

Mean 57.1 / 29.5 / 13.4; task 2 is the most adverse in every seed. The last retune came when the world began
to report misgrasps (a gripper closing on nothing beside an item), which it had not: the operator's planned
misgrasps had reached neither the affect process nor the annotation flags, so the per-attempt misgrasp rate
(0.12) had been set with no effect on affect. With them seen, seed 1 went to 54.0 / 28.4 / 17.7 and task 3's
trials to 92 s (retries); the misgrasp base rate is now 0.05 and the error's weight on frustrated 2.1 (was
2.5). (Three earlier fixes to the world, before that: a release near a goal's slot is a misplacement rather
than a drop, a stage lost to a drop no longer counts as a success, and the hands start each trial where the
masters are.) Before the first tuning against the world (adverse base logits −3.2, neutral dwell 12 s, start
weight 3.0, set against the harness alone) the world gave 59.9 / 32.6 / 7.5 on
seed 1, and the full 30-participant study's group A 57.0 / 34.4 / 8.6: the harness's task model is slower and
errs more than the simulated hands, so its adverse share had run high. What that tuning set: the phase weights
(start → neutral 2.7 until 15 % progress, middle → focused 1.1, release → neutral 3.0 from 80 %) and the
neutral dwell (9 s) fix the neutral share; the adverse base logits (−2.4 stressed / frustrated) and the
precision weights (1.7 / 1.3, times difficulty 0.3 / 1.0 / 0.7 for tasks 1–3, over skill) fix the adverse
share and its task-2 peak.

The harness with the same defaults (`python -m sim.operator.calibrate --participants 10 --seed 1`) gives A
59.4 / 25.7 / 15.0, B 64.9 / 21.1 / 14.0, C 69.0 / 19.3 / 11.8 (paper B 71.4 / 19.6 / 9.0, C 79.2 / 9.9 /
11.0): assistance raises the productive share and lowers the neutral share, in the paper's direction but less
strongly, as the harness keeps each trial's neutral start and release, which assistance does not reach, and
group C's oracle trigger fires only on spells that last `detect_s`.
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from common.argtypes import positive_int
from common.labels import AFFECT_CATEGORIES, CATEGORY_OF, GROUPS
from sim.annotation import AnnotationRow, annotate, flag_moments
from sim.operator.affect import AffectContext, AffectProcess, StateTimeline
from sim.operator.config import OperatorConfig, StageSpec, load_operator_config
from sim.operator.errors import draw_error
from sim.operator.fatigue import Fatigue
from sim.operator.traits import OperatorTraits, sample_traits

TASKS = (1, 2, 3)
TRIALS = (1, 2, 3)
BIN_PERCENT = 5
# Table II: productive, neutral, adverse (%)
PAPER_TABLE_II = {"A": (56.7, 29.9, 13.4), "B": (71.4, 19.6, 9.0), "C": (79.2, 9.9, 11.0)}


@dataclass
class TrialLog:
    """What one simulated trial leaves for annotation: the latent states and the flagged events (s from start)."""

    participant: str
    group: str
    task: int
    trial: int
    duration_s: float
    timeline: StateTimeline
    completed: bool
    errors_s: list[float] = field(default_factory=list)
    assist_starts_s: list[float] = field(default_factory=list)
    assist_ends_s: list[float] = field(default_factory=list)


class _AssistPolicy:
    """When the harness's stand-in for groups B and C opens and closes assistance."""

    def __init__(self, group: str, config: OperatorConfig, rng: np.random.Generator) -> None:
        self._group, self._cal, self._rng = group, config.calibration, rng
        self.active = False
        self._adverse_since: float | None = None
        self._last_start = -math.inf

    def update(self, t: float, affect: AffectProcess, stage: StageSpec, stage_elapsed: float) -> None:
        if not affect.adverse:
            self._adverse_since = None
        elif self._adverse_since is None:
            self._adverse_since = t
        if self.active or t - self._last_start < self._cal.cooldown_s:
            return
        if self._group == "C":
            fire = self._adverse_since is not None and t - self._adverse_since >= self._cal.detect_s
        elif self._group == "B":
            fire = stage.precision and stage_elapsed >= self._cal.linger_s
        else:
            fire = False
        if fire:
            self.active, self._last_start = True, t
            affect.on_assist_start(announced=bool(self._rng.random() < self._cal.notice_prob))

    def end(self, affect: AffectProcess) -> None:
        if self.active:
            self.active = False
            affect.on_assist_end()


def _stage_time(stage: StageSpec, traits: OperatorTraits, config: OperatorConfig, rng: np.random.Generator) -> float:
    sd = config.calibration.duration_sd
    return stage.duration_s / traits.skill * float(rng.lognormal(-0.5 * sd * sd, sd))


def _subgoal_start(stages: Sequence[StageSpec], k: int) -> int:
    """Index of the first stage of the sub-goal that stage k belongs to."""
    while k > 0 and not stages[k - 1].subgoal_end:
        k -= 1
    return k


def simulate_trial(
    traits: OperatorTraits,
    group: str,
    task: int,
    trial: int,
    fatigue: Fatigue,
    rng: np.random.Generator,
    config: OperatorConfig,
) -> TrialLog:
    """One trial of the world-free task model (the module docstring describes it)."""
    spec, cal = config.calibration.tasks[task - 1], config.calibration
    stages = list(spec.stages) * spec.repeat
    difficulty = config.affect.task_difficulty[task - 1]
    affect = AffectProcess(traits, rng, config.affect)
    policy = _AssistPolicy(group, config, rng)
    k, t, dt = 0, 0.0, cal.dt_s
    need = _stage_time(stages[0], traits, config, rng)
    done_in_stage = stage_elapsed = 0.0
    while k < len(stages) and t < spec.time_limit_s:
        stage = stages[k]
        progress = max((k + min(done_in_stage / need, 1.0)) / len(stages), t / spec.time_limit_s)
        ctx = AffectContext(task, progress, stage.precision, fatigue.level, policy.active)
        affect.step(t, dt, ctx)
        fatigue.work(dt, difficulty)
        policy.update(t, affect, stage, stage_elapsed)
        done_in_stage += dt / (cal.assisted_speedup if policy.active else 1.0)
        stage_elapsed += dt
        t += dt
        if done_in_stage < need:
            continue
        factor = cal.assisted_error_factor if policy.active else 1.0
        erred = (
            bool(stage.error)
            and rng.random() < factor
            and draw_error(stage.error, rng, difficulty, affect.adverse, traits.skill, config.errors, fatigue.level)
        )
        affect.step(t, 0.0, ctx)  # the stage ends at t: events happen then
        policy.end(affect)
        if erred:
            affect.on_error(stage.error)
            k = _subgoal_start(stages, k) if stage.error == "drop" else k
        else:
            if stage.subgoal_end:
                affect.on_subgoal_done()
            k += 1
        if k < len(stages):
            need = _stage_time(stages[k], traits, config, rng)
        done_in_stage = stage_elapsed = 0.0
    policy.end(affect)
    return TrialLog(
        traits.participant,
        group,
        task,
        trial,
        t,
        affect.timeline,
        completed=k >= len(stages),
        errors_s=affect.errors_s,
        assist_starts_s=affect.assist_starts_s,
        assist_ends_s=affect.assist_ends_s,
    )


def simulate_participant(
    traits: OperatorTraits, group: str, rng: np.random.Generator, config: OperatorConfig
) -> list[TrialLog]:
    """Tasks 1–3 × trials 1–3 in order, fatigue carried across them."""
    fatigue = Fatigue(traits.fatigability, config.fatigue)
    logs = []
    for task in TASKS:
        for trial in TRIALS:
            logs.append(simulate_trial(traits, group, task, trial, fatigue, rng, config))
            fatigue.rest(config.calibration.rest_s)
    return logs


def annotate_trial(
    log: TrialLog, traits: OperatorTraits, rng: np.random.Generator, config: OperatorConfig
) -> list[AnnotationRow]:
    """Flag the trial's moments and the operator's reports at them."""
    flags = flag_moments(
        log.timeline,
        log.duration_s,
        rng,
        config.annotation,
        errors_s=log.errors_s,
        assist_starts_s=log.assist_starts_s,
        assist_ends_s=log.assist_ends_s,
    )
    ids = {"group": log.group, "task": log.task, "trial": log.trial}
    return annotate(flags, log.timeline, traits, rng, config.annotation, **ids)


def simulate_group(
    group: str, participants: int, seed: int, config: OperatorConfig
) -> tuple[list[TrialLog], list[AnnotationRow]]:
    """A group's trials and annotations; participant i's traits and run depend only on (seed, group, i)."""
    logs: list[TrialLog] = []
    rows: list[AnnotationRow] = []
    for i in range(participants):
        rng = np.random.default_rng([seed, GROUPS.index(group), i])
        traits = sample_traits(rng, f"{group}{i + 1:02d}", config.population)
        for log in simulate_participant(traits, group, rng, config):
            logs.append(log)
            rows.extend(annotate_trial(log, traits, rng, config))
    return logs, rows


def category_shares(
    rows: Sequence[AnnotationRow], durations_s: dict[tuple[str, int, int], float], task: int | None = None
) -> dict[str, float]:
    """Mean category percentages over non-empty (participant, task, trial, 5 % bin) cells (the paper's metric)."""
    cells: dict[tuple[str, int, int, int], list[str]] = defaultdict(list)
    for row in rows:
        if task is not None and row.task != task:
            continue
        v = durations_s[(row.participant, row.task, row.trial)]
        percent = min(100.0, max(0.0, 100.0 * row.t_s / v))
        b = min(int(percent // BIN_PERCENT) * BIN_PERCENT, 100 - BIN_PERCENT)
        cells[(row.participant, row.task, row.trial, b)].append(CATEGORY_OF[row.state])
    if not cells:
        return dict.fromkeys(AFFECT_CATEGORIES, math.nan)
    shares = np.array([[100.0 * c.count(k) / len(c) for k in AFFECT_CATEGORIES] for c in cells.values()])
    return dict(zip(AFFECT_CATEGORIES, shares.mean(axis=0).tolist(), strict=True))


def durations_of(logs: Sequence[TrialLog]) -> dict[tuple[str, int, int], float]:
    return {(log.participant, log.task, log.trial): log.duration_s for log in logs}


WORLD_PHYSICS_HZ = 50.0  # the batch study's physics rate (sim/study.py)
WORLD_REST_S = 2.0  # and its rest between trials


def world_participants(participants: int) -> list[str]:
    """Group A's participants of `asa sim study` with 3 × `participants` people: P01, P04, P07, …"""
    from sim.study import participants as study_participants

    return [p for p, group in study_participants(len(GROUPS) * participants) if group == "A"]


def simulate_in_world(
    participant: str, seed: int, config: OperatorConfig, tasks: Sequence[int] = TASKS, trials: int = len(TRIALS)
) -> tuple[dict[tuple[str, int, int], float], list[AnnotationRow]]:
    """One group-A participant in the simulator itself (sim/session.py): the world, the operator's reaches and
    errors, the affect process and the annotations as the batch study has them, with the same seed. Group A is
    never assisted, so nothing the services do reaches the operator: the slaves follow their masters directly,
    and cameras and signals are off. Returns (participant, task, trial) → duration and the annotation rows."""
    from common.messages import JointCommand, TaskEvent
    from sim.session import SessionPlan, SimSession

    plan = SessionPlan(
        site="calibration", participant=participant, group="A", seed=seed, tasks=tuple(tasks),
        trials_per_task=trials, rest_s=WORLD_REST_S, signal_hz=0.0, camera_hz=0.0, face_hz=0.0, arm_state_hz=0.0,
    )  # fmt: skip
    t = t0 = 0
    session = SimSession(plan, t0, operator=config)
    dt = round(1e9 / WORLD_PHYSICS_HZ)
    limit = t0 + len(plan.tasks) * trials * (max(task.timeout_s for task in session.tasks_cfg.tasks) + 30.0) * 1e9
    started: dict[tuple[int, int], int] = {}
    durations: dict[tuple[str, int, int], float] = {}
    while not session.done and t < limit:
        t += dt
        for pair, master in session.world.masters.items():
            cmd = JointCommand(t_ns=t, pair=pair, role="slave", q=master.q.tolist(), gripper_m=master.gripper_m)
            session.on_joint_command("slave", cmd)
        for _key, msg in session.step(t):
            if isinstance(msg, TaskEvent) and msg.kind == "start":
                started[(msg.task, msg.trial)] = t
            elif isinstance(msg, TaskEvent) and msg.kind == "end":
                durations[(participant, msg.task, msg.trial)] = (t - started[(msg.task, msg.trial)]) / 1e9
    rows = [AnnotationRow(a.participant, a.group, a.task, a.trial, a.t_s, a.state) for a in session.annotations]
    return durations, rows


def _world_job(job: tuple[str, int, OperatorConfig]) -> tuple[dict[tuple[str, int, int], float], list[AnnotationRow]]:
    return simulate_in_world(*job)


def simulate_group_in_world(
    participants: int, seed: int, config: OperatorConfig, jobs: int = 1
) -> tuple[dict[tuple[str, int, int], float], list[AnnotationRow]]:
    """`simulate_in_world` for group A's participants (`world_participants`), `jobs` at a time."""
    work = [(p, seed, config) for p in world_participants(participants)]
    if jobs > 1:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(jobs) as pool:
            results = pool.map(_world_job, work)
    else:
        results = [_world_job(job) for job in work]
    durations: dict[tuple[str, int, int], float] = {}
    rows: list[AnnotationRow] = []
    for d, r in results:
        durations.update(d)
        rows.extend(r)
    return durations, rows


def _print_shares(group: str, rows: Sequence[AnnotationRow], durations: dict[tuple[str, int, int], float]) -> None:
    s = category_shares(rows, durations)
    per_task = [category_shares(rows, durations, task)["adverse"] for task in TASKS]
    paper = " / ".join(f"{v:.1f}" for v in PAPER_TABLE_II[group])
    print(
        f"{group:5}  {s['productive']:10.1f}  {s['neutral']:7.1f}  {s['adverse']:7.1f}   ({paper})"
        f"   {per_task[0]:.1f} / {per_task[1]:.1f} / {per_task[2]:.1f}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim.operator.calibrate", description=__doc__.split("\n")[0])
    parser.add_argument("--participants", type=positive_int, default=10, help="participants per group")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--groups", nargs="+", default=list(GROUPS), choices=GROUPS)
    parser.add_argument("--config", default=None, help="operator TOML (default sim/config/operator.toml)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE", help="override")
    parser.add_argument(
        "--world", action="store_true", help="group A in the simulator itself, as `asa sim study` runs it (slower)"
    )
    parser.add_argument("--jobs", type=positive_int, default=1, help="parallel participants (--world)")
    args = parser.parse_args(argv)
    config = load_operator_config(args.config, args.set)
    print("group  productive  neutral  adverse   (paper)      adverse T1 / T2 / T3")
    if args.world:
        durations, rows = simulate_group_in_world(args.participants, args.seed, config, args.jobs)
        _print_shares("A", rows, durations)
        by_task = {t: [v for (_, task, _), v in durations.items() if task == t] for t in TASKS}
        print("trial duration (s) T1 / T2 / T3: " + " / ".join(f"{np.mean(v):.0f}" for v in by_task.values()))
        return 0
    for group in args.groups:
        logs, rows = simulate_group(group, args.participants, args.seed, config)
        _print_shares(group, rows, durations_of(logs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
