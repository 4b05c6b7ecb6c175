"""`asa sim study`: the paper's study in batch — participants in groups A/B/C doing tasks × trials — on the
in-process bus with every service's real core, writing the study dataset layout and the estimator's inputs.

Each participant runs on its own in-process network under a virtual clock (`sim.stack`); participants run in
parallel across cores (spawned processes) and each one's results land in `OUT/parts/<participant>/` first,
so an interrupted study resumes where it stopped. The merged dataset (participants, trials, annotations,
predictions CSVs and `windows.npz` for `asa train --data OUT`) goes to OUT, and the full report (`asa analyze
report OUT`: proportions, surveys, estimation, figures, report.md/.html) to OUT/analysis unless `--no-report`.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import shutil
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common import keys
from common.argtypes import non_negative_seconds, positive_int, task_list
from common.bus import Bus, InProcNetwork, Mode
from common.images import single_thread_worker
from common.labels import GROUPS
from common.messages import (
    AffectEstimate,
    AssistEvent,
    FaceToken,
    Message,
    MotionFeatureVector,
    OperatorBaseline,
    PhysioFeatureVector,
    SelfAnnotation,
    TaskEvent,
)
from services.estimator.baseline import save_baseline
from services.estimator.training.study import WINDOW_ARRAYS
from services.session.baseline import SETTLE_S, BaselineRecording
from sim.operator.survey import answer_survey, task_experience
from sim.operator.traits import OperatorTraits, check_trait_overrides
from sim.session import SessionPlan, planned_traits
from sim.stack import Stack

# Batch rates: what the study needs, not what the live demo shows (perception only matters for assists,
# and its targets stay fresh at a few frames per second).
# The world and the control loop at 50 Hz (a human's hand motion and a teleoperation relay are well inside it;
# the relay's step limit doubles with the period, so the same 3 rad/s). The signals are synthesised in 0.2 s
# chunks: the PMD frames on the bus are the same (a frame is 10–12 samples, whatever the chunk), and the
# physiology's drive is exact for any step (exponential lags).
BATCH_SIM = [
    "camera_hz=4.0", "face_hz=5.0", "physics_hz=50.0", "arm_state_hz=50.0", "signal_hz=5.0", "rest_s=2.0",
    "repeat=false",
]  # fmt: skip
# ArmState on the bus at 10 Hz (the arm controller's own loop reads its arms at 50 Hz): in the study only the
# coordinator's lingering rule reads it, which counts seconds
BATCH_ARM = ["control.rate_hz=50.0", "control.state_publish_hz=10.0", "relay.max_step_rad=0.06"]
# The estimate at 5 Hz: the study matches each annotation to the nearest prediction within seconds (3 s by
# default), and the trigger's hold (1 s) and gap limit (0.5 s) are times, not estimate counts; the face window
# (2 s at 5 Hz) and the signal windows (2 s, 10 s) are the same at any estimate rate.
BATCH_ESTIMATOR = ["rate_hz=5.0"]


class BatchRunError(RuntimeError):
    """A participant's batch run went wrong inside a service (its data would not be what the services make)."""


@dataclass
class ParticipantRun:
    """What one participant's run collects from the bus."""

    participant: str
    group: str
    trials: list[dict] = field(default_factory=list)
    annotations: list[dict] = field(default_factory=list)
    predictions: list[dict] = field(default_factory=list)
    windows: dict[str, list] = field(default_factory=lambda: {k: [] for k in _WINDOW_KEYS})
    episodes: dict[str, int] = field(default_factory=dict)
    current: tuple[int, int] | None = None
    t0_ns: int = 0
    last_progress: float = 0.0
    # the feature messages by their t_ns (the estimate's), and the estimates still waiting for theirs: on a
    # live bus each key has its own delivery thread, so a window is built when the next estimate arrives
    _features: dict[int, dict[str, object]] = field(default_factory=dict)
    _pending: list[tuple[int, int, float, int]] = field(default_factory=list)  # (task, trial, t_s, t_ns)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    assists: dict[int, int] = field(default_factory=dict)  # task → assist episodes completed
    surveys: list[dict] = field(default_factory=list)
    baseline: BaselineRecording | None = None
    baseline_result: OperatorBaseline | None = None
    physio_names: list[str] = field(default_factory=list)
    motion_names: list[str] = field(default_factory=list)
    backbone: str = ""


FEATURE_HORIZON = 64  # estimates' worth of feature messages kept while their estimate is awaited
PENDING_ESTIMATES = 2  # a window is built two estimates later (200 ms at 10 Hz): its features are in by then
# the per-window arrays of windows.npz (the last three of WINDOW_ARRAYS describe the features)
_WINDOW_KEYS = WINDOW_ARRAYS[:-3]


def collect(run: ParticipantRun, bus: Bus, site: str) -> None:
    """Subscribes `run`'s collectors on `bus`: trials, self-annotations, estimates with their input windows,
    assist episodes (any bus: the batch stack's, or a live site's for the session runner)."""

    def on_task(_k: str, ev: TaskEvent) -> None:
        if ev.kind == "start" and run.baseline is not None:  # the rest before the first trial is over
            run.baseline_result = run.baseline.result(ev.t_ns)
            run.baseline = None
        if ev.kind == "start":
            run.current, run.t0_ns, run.last_progress = (ev.task, ev.trial), ev.t_ns, 0.0
        elif run.current is not None:
            run.last_progress = ev.progress
            if ev.kind in ("end", "stop", "exit"):
                flush_windows(run)
                run.trials.append(
                    {"participant": run.participant, "group": run.group, "task": ev.task, "trial": ev.trial,
                     "duration_s": (ev.t_ns - run.t0_ns) / 1e9, "completion": ev.progress}
                )  # fmt: skip
                run.current = None

    def on_annotation(_k: str, a: SelfAnnotation) -> None:
        run.annotations.append(
            {
                "participant": a.participant,
                "group": a.group,
                "task": a.task,
                "trial": a.trial,
                "t_s": a.t_s,
                "state": a.state,
            }
        )

    def on_estimate(_k: str, e: AffectEstimate) -> None:
        if run.current is None or not e.available:
            return
        task, trial = run.current
        t_s = (e.t_ns - run.t0_ns) / 1e9
        with run._lock:
            run._pending.append((task, trial, t_s, e.t_ns))
            while len(run._pending) > PENDING_ESTIMATES:
                _window(run, *run._pending.pop(0))
        run.predictions.append(
            {
                "participant": run.participant,
                "group": run.group,
                "task": task,
                "trial": trial,
                "t_s": t_s,
                "p": e.p_states,
                "r": e.r_categories,
            }
        )

    def on_assist(_k: str, ev: AssistEvent) -> None:
        if ev.state == "completed" and run.current is not None:
            run.assists[run.current[0]] = run.assists.get(run.current[0], 0) + 1

    bus.subscribe(keys.task_events(site), TaskEvent, on_task, mode=Mode.FIFO, capacity=1024)
    bus.subscribe(keys.assist_episode(site, "*"), AssistEvent, on_assist, mode=Mode.FIFO, capacity=256)
    bus.subscribe(keys.annotations(site), SelfAnnotation, on_annotation, mode=Mode.FIFO, capacity=1024)
    bus.subscribe(keys.affect(site, "*"), AffectEstimate, on_estimate, mode=Mode.FIFO, capacity=1024)

    def feature(name: str) -> Callable[[str, Message], None]:
        def keep(_k: str, m: Message) -> None:
            slot = name if name != "motion" else m.side  # type: ignore[attr-defined]
            with run._lock:
                run._features.setdefault(m.t_ns, {})[slot] = m
                while len(run._features) > FEATURE_HORIZON:
                    del run._features[min(run._features)]

        return keep

    bus.subscribe(keys.physio_features(site, "*"), PhysioFeatureVector, feature("physio"), mode=Mode.FIFO, capacity=64)
    bus.subscribe(keys.face_token(site, "*"), FaceToken, feature("face"), mode=Mode.FIFO, capacity=64)
    bus.subscribe(keys.motion_features(site, "*", "*"), MotionFeatureVector, feature("motion"), mode=Mode.FIFO,
                  capacity=128)  # fmt: skip


def flush_windows(run: ParticipantRun) -> None:
    """Builds the windows of the estimates still waiting (a trial's end, the end of a run)."""
    with run._lock:
        while run._pending:
            _window(run, *run._pending.pop(0))


def _window(run: ParticipantRun, task: int, trial: int, t_s: float, t_ns: int) -> None:
    """The estimator's inputs at this estimate (its feature messages share the estimate's t_ns)."""
    w = run.windows
    got = run._features.pop(t_ns, {})
    physio, face = got.get("physio"), got.get("face")
    if physio is not None:
        run.physio_names = physio.names
    motion_rows, motion_masks = [], []
    for side in ("left", "right"):
        m = got.get(side)
        if m is not None:
            run.motion_names = m.names
            motion_rows.append(m.values)
            motion_masks.append(m.mask)
        else:
            motion_rows.append(None)
            motion_masks.append(None)
    w["participant"].append(run.participant)
    w["group"].append(run.group)
    w["task"].append(task)
    w["trial"].append(trial)
    w["t_s"].append(t_s)
    w["face"].append(face.embedding + face.context if face is not None and face.available else None)
    w["face_available"].append(bool(face is not None and face.available))
    w["physio"].append(physio.values if physio is not None else None)
    w["physio_mask"].append(physio.mask if physio is not None else None)
    w["motion"].append(motion_rows)
    w["motion_mask"].append(motion_masks)
    if face is not None:
        run.backbone = face.backbone


@dataclass
class ParticipantSim:
    """One participant's batch stack with the study's collectors attached; open until `finish`."""

    run: ParticipantRun
    network: InProcNetwork
    stack: Stack
    seed: int
    tasks: list[int]

    def run_until_done(self, max_s: float) -> float:
        """Runs the schedule to its end (then 1 s more for the last trial's annotations); simulated seconds."""
        simulated = self.stack.run_until_done(max_s=max_s)
        self.network.run_for(1.0)
        return simulated

    def finish(self) -> ParticipantRun:
        """Episodes and the questionnaire, then the stack stops. A run in which any service's handler raised is
        refused (BatchRunError): live, a service logs the error and goes on; a study must not keep such data."""
        errors = self.stack.handler_errors()
        if errors:
            self.stack.close()
            counts = ", ".join(f"{name} {n}×" for name, n in errors.items())
            raise BatchRunError(
                f"{self.run.participant}: service handlers raised during the batch run ({counts}; the first "
                "traceback is logged above); no part is written for it"
            )
        flush_windows(self.run)
        coordinator = self.stack.services["coordinator"].service
        self.run.episodes = dict(coordinator.health_extra()) if hasattr(coordinator, "health_extra") else {}
        self.run.surveys = _surveys(self.run, self.stack.sim.session.traits, self.seed, self.tasks)
        self.stack.close()
        return self.run


def start_participant(
    participant: str,
    group: str,
    seed: int,
    tasks: list[int],
    trials: int,
    baseline_s: float = 0.0,
    traits: dict[str, float] | None = None,
    estimator: tuple[str, ...] = (),
    recorder: tuple[str, ...] | None = None,
) -> ParticipantSim:
    """Starts one participant's stack at rest: with `baseline_s`, a neutral-state baseline is recorded before
    the first trial (run.baseline_result once it starts); `traits` fix operator traits; `estimator` adds
    estimator settings (a baseline or an adapted model); `recorder` settings record the run to MCAP."""
    import logging

    from sim.stack import start_stack

    logging.basicConfig(level=logging.ERROR)
    network = InProcNetwork("study")
    run = ParticipantRun(participant, group)
    collect(run, network.session(), network.site)
    sim = [
        f"participant={participant!r}",
        f"group={group!r}",
        f"seed={seed}",
        f"tasks={tasks}",
        f"trials_per_task={trials}",
        *BATCH_SIM,
    ]
    if baseline_s > 0:
        sim.append(f"lead_in_s={baseline_s + SETTLE_S}")
        run.baseline = BaselineRecording(network.session(), network.site, participant)
        run.baseline.begin(network.clock.now_ns())
    if traits:
        sim.append("traits={" + ", ".join(f"{k} = {float(v)}" for k, v in traits.items()) + "}")
    overrides = {
        "sim": sim,
        "arm_controller": BATCH_ARM,
        "estimator": [f"operator={participant!r}", *BATCH_ESTIMATOR, *estimator],
    }
    if recorder is not None:
        overrides["recorder"] = list(recorder)
    stack = start_stack(network, overrides=overrides, with_recorder=recorder is not None)
    return ParticipantSim(run, network, stack, seed, list(tasks))


def run_participant(
    participant: str,
    group: str,
    seed: int,
    tasks: list[int],
    trials: int,
    out: Path,
    baseline_s: float = 0.0,
    traits: dict[str, float] | None = None,
) -> Path:
    """Runs one participant's whole schedule in batch and writes its part of the study (`start_participant`)."""
    t0 = time.perf_counter()
    ps = start_participant(participant, group, seed, tasks, trials, baseline_s, traits)
    simulated = ps.run_until_done(max_s=baseline_s + len(tasks) * trials * 240.0)
    run = ps.finish()
    part = out / "parts" / participant
    _write_part(run, part, {"simulated_s": simulated, "wall_s": time.perf_counter() - t0})
    return part


def _write_part(run: ParticipantRun, part: Path, timing: dict) -> None:
    part.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(part / "windows.npz", **_window_arrays(run))
    doc = {
        "participant": run.participant, "group": run.group, "trials": run.trials, "annotations": run.annotations,
        "predictions": run.predictions, "episodes": run.episodes, "timing": timing,
        "physio_names": run.physio_names, "motion_names": run.motion_names, "backbone": run.backbone,
    }  # fmt: skip
    doc["surveys"] = run.surveys
    if run.baseline_result is not None:
        save_baseline(run.baseline_result, part / "baseline.json")
    (part / "part.json").write_text(json.dumps(doc))


def _surveys(run: ParticipantRun, traits: OperatorTraits, seed: int, tasks: list[int]) -> list[dict]:
    """The simulated participant's questionnaire after each task (sim.operator.survey)."""
    idx = int("".join(ch for ch in run.participant if ch.isdigit()) or 0)
    rng = np.random.default_rng([seed, idx, 7])
    rows = []
    for i, task in enumerate(tasks):
        exp = task_experience(task, run.trials, run.annotations, run.assists.get(task, 0), first_task=i == 0)
        if exp is None:
            continue
        for item, score in answer_survey(traits, exp, rng).items():
            rows.append({"participant": run.participant, "group": run.group, "task": task, "item": item,
                         "score": float(score)})  # fmt: skip
    return rows


def _window_arrays(run: ParticipantRun) -> dict[str, np.ndarray]:
    w = run.windows
    n = len(w["t_s"])
    n_p = len(run.physio_names) or 16
    n_m = len(run.motion_names) or 22
    d_f = next((len(f) for f in w["face"] if f is not None), 144)
    face = np.zeros((n, d_f), np.float32)
    physio = np.zeros((n, n_p), np.float32)
    physio_mask = np.zeros((n, n_p), bool)
    motion = np.zeros((n, 2, n_m), np.float32)
    motion_mask = np.zeros((n, 2, n_m), bool)
    for i in range(n):
        if w["face"][i] is not None:
            face[i] = w["face"][i]
        if w["physio"][i] is not None:
            physio[i], physio_mask[i] = w["physio"][i], w["physio_mask"][i]
        for s in range(2):
            if w["motion"][i][s] is not None:
                motion[i, s], motion_mask[i, s] = w["motion"][i][s], w["motion_mask"][i][s]
    return {
        "participant": np.array(w["participant"], dtype=str), "group": np.array(w["group"], dtype=str),
        "task": np.array(w["task"], dtype=np.int64), "trial": np.array(w["trial"], dtype=np.int64),
        "t_s": np.array(w["t_s"], dtype=np.float64), "face": face,
        "face_available": np.array(w["face_available"], bool),
        "physio": physio, "physio_mask": physio_mask, "motion": motion, "motion_mask": motion_mask,
        "physio_names": np.array(run.physio_names, dtype=str), "motion_names": np.array(run.motion_names, dtype=str),
        "backbone": np.array(run.backbone),
    }  # fmt: skip


def merge(out: Path) -> dict:
    """Merges every participant's part into the study dataset layout in `out`."""
    from services.study.dataset import StudyDataset, write_dataset
    from services.study.tables import AnnotationRow, ParticipantRow, PredictionRow, SurveyRow, TrialRow

    parts = sorted((out / "parts").glob("*/part.json"))
    docs = [json.loads(p.read_text()) for p in parts]
    ds = StudyDataset.from_rows(
        participants=[ParticipantRow(d["participant"], d["group"]) for d in docs],
        trials=[TrialRow(**t) for d in docs for t in d["trials"]],
        annotations=[AnnotationRow(**a) for d in docs for a in d["annotations"] if _has_trial(a, d)],
        predictions=[
            PredictionRow(
                p["participant"], p["group"], p["task"], p["trial"], p["t_s"], tuple(p["p"]), tuple(p["r"]), "fusion"
            )
            for d in docs
            for p in d["predictions"]
            if _has_trial(p, d)
        ],
        surveys=[SurveyRow(**r) for d in docs for r in d.get("surveys", [])],
    )
    write_dataset(out, ds)
    for part in parts:
        if (part.parent / "baseline.json").exists():
            (out / "baselines").mkdir(exist_ok=True)
            shutil.copyfile(part.parent / "baseline.json", out / "baselines" / f"{part.parent.name}.json")
    arrays = [dict(np.load(p.parent / "windows.npz")) for p in parts]
    merged = {k: np.concatenate([a[k] for a in arrays]) for k in _WINDOW_KEYS}
    first = arrays[0]
    merged.update(physio_names=first["physio_names"], motion_names=first["motion_names"], backbone=first["backbone"])
    np.savez_compressed(out / "windows.npz", **merged)
    summary = {
        "participants": len(docs),
        "trials": sum(len(d["trials"]) for d in docs),
        "annotations": sum(len(d["annotations"]) for d in docs),
        "windows": len(merged["t_s"]),
        "simulated_s": round(sum(d["timing"]["simulated_s"] for d in docs), 1),
        "participant_wall_s": round(sum(d["timing"]["wall_s"] for d in docs), 1),
        "episodes": {
            k: sum(d["episodes"].get(k, 0) for d in docs)
            for k in ("episodes_completed", "episodes_aborted", "episodes_refused")
        },
    }
    (out / "study.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _has_trial(row: dict, doc: dict) -> bool:
    return any(t["task"] == row["task"] and t["trial"] == row["trial"] for t in doc["trials"])


def _run_job(job: tuple) -> Path | BatchRunError:
    try:
        return run_participant(*job)
    except BatchRunError as exc:  # the other participants go on; this one is left to run again
        return exc


def _skill(participant: str, group: str, seed: int, traits: dict[str, float] | None) -> float:
    plan = SessionPlan(site="study", participant=participant, group=group, seed=seed, traits=dict(traits or {}))
    return planned_traits(plan).skill


def participants(n: int) -> list[tuple[str, str]]:
    """n participants split evenly over the groups (A, B, C, A, B, C, …)."""
    return [(f"P{i + 1:02d}", GROUPS[i % len(GROUPS)]) for i in range(n)]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--participants", type=positive_int, default=30, help="participants, balanced over groups A/B/C"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True, help="study directory to write (resumable)")
    parser.add_argument("--tasks", type=task_list, default="1,2,3", help="comma-separated tasks (default 1,2,3)")
    parser.add_argument("--trials", type=positive_int, default=3, help="trials per task (default 3)")
    parser.add_argument(
        "--jobs", type=positive_int, default=max(1, multiprocessing.cpu_count()), help="parallel participants"
    )
    parser.add_argument(
        "--baseline-s",
        type=non_negative_seconds,
        default=0.0,
        help="a neutral-state baseline at rest before the first trial (s; 0 = none)",
    )
    parser.add_argument(
        "--no-report",
        dest="report",
        action="store_false",
        help="write the dataset only (the report, `asa analyze report OUT`, goes to OUT/analysis by default)",
    )
    parser.add_argument(
        "--traits",
        type=Path,
        default=None,
        help="JSON {participant: {trait: value}} fixing operator traits (strong individual differences)",
    )


def _trait_file(path: Path) -> dict[str, dict[str, float]]:
    """--traits: {participant: {trait: value}}, every entry checked."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"--traits {path}: not a readable JSON file ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"--traits {path}: must be an object of participant → {{trait: value}}")
    return {p: check_trait_overrides(v, f"--traits {path}: {p}") for p, v in data.items()}


def run(args: argparse.Namespace) -> int:
    try:
        fixed = _trait_file(args.traits) if getattr(args, "traits", None) else {}
    except ValueError as exc:  # checked here, before any participant runs
        print(f"asa sim study: {exc}", file=sys.stderr)
        return 2
    tasks = [int(t) for t in args.tasks.split(",")]
    todo = [(p, g) for p, g in participants(args.participants) if not (args.out / "parts" / p / "part.json").exists()]
    print(
        f"asa sim study: {args.participants} participants, {len(todo)} to run, tasks {tasks} × {args.trials} trials",
        flush=True,
    )
    t0 = time.perf_counter()
    baseline_s = getattr(args, "baseline_s", 0.0)
    jobs = [(p, g, args.seed, tasks, args.trials, args.out, baseline_s, fixed.get(p)) for p, g in todo]
    # the least skilled take the longest (r ≈ −0.86 over the 30-participant study): started first, they do
    # not leave one core running alone at the end
    jobs.sort(key=lambda job: _skill(*job[:3], job[7]))
    done, failed = 0, []
    if jobs:
        ctx = multiprocessing.get_context("spawn")  # never fork a process that may hold sessions and threads
        # a process per core: OpenCV's own pool in each would only compete with the other workers
        with ctx.Pool(min(args.jobs, len(jobs)), initializer=single_thread_worker) as pool:
            for part in pool.imap_unordered(_run_job, jobs):
                done += 1
                if isinstance(part, BatchRunError):
                    failed.append(str(part))
                bar = "#" * (30 * done // len(jobs))
                name = "failed" if isinstance(part, BatchRunError) else part.name
                print(f"\r[{bar:<30}] {done}/{len(jobs)} participants ({name}) "
                      f"{time.perf_counter() - t0:6.0f} s", end="", flush=True)  # fmt: skip
        print()
    if failed:
        for message in failed:
            print(f"asa sim study: {message}", file=sys.stderr)
        print(f"asa sim study: {len(failed)} of {len(jobs)} participants failed; the others' parts are kept, and "
              "the same command runs the failed ones again", file=sys.stderr)  # fmt: skip
        return 1
    summary = merge(args.out)
    summary["wall_s"] = round(time.perf_counter() - t0, 1)
    (args.out / "study.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"asa sim study: ran {done} participants in {summary['wall_s']} s; dataset in {args.out}")
    print(json.dumps(summary))
    if not summary["participants"]:
        return 1
    return write_report(args.out) if getattr(args, "report", True) else 0


def write_report(out: Path) -> int:
    """The study's full report (`asa analyze report OUT`, default options) in OUT/analysis; its exit status."""
    from services.study import estimation
    from services.study.cli import run_report
    from services.study.tables import DatasetError

    options = argparse.Namespace(study_dir=out, out=None, tolerance_s=estimation.DEFAULT_TOLERANCE_S, merge=[],
                                 choices=[], group=[])  # fmt: skip
    try:
        return run_report(options)
    except DatasetError as exc:  # e.g. a study too short for any self-annotation: the dataset stays
        print(f"asa sim study: the dataset is in {out}, but no report: {exc}", file=sys.stderr)
        return 1


FULL_STUDY = (30, "1,2,3", 3)  # participants, tasks, trials per task: the paper's study


def run_benchmark(participants: int = 2, tasks: str = "1,2,3", trials: int = 1, *, full: bool = False) -> dict:
    """`asa bench study`: `wall_s` is the wall time of the full study (30 participants × 3 tasks × 3 trials) on
    this machine's cores. By default it is extrapolated from a small batch study timed end to end (its own wall
    time is `sample_wall_s`), from the simulated seconds per core-second; with `full` (`asa bench study
    --full-study`, ~15 min) the whole study runs and is measured. Then the analysis on it is timed: the full
    report, figures included (`analysis_s`).
    Every task is in the sample: their trials differ in length and cost (task 1 alone ran faster per simulated
    second than the mix, and task 3 slower when it never completed)."""
    import tempfile

    if full:
        participants, tasks, trials = FULL_STUDY

    with tempfile.TemporaryDirectory() as tmp:
        args = argparse.Namespace(participants=participants, seed=1, out=Path(tmp), tasks=tasks, trials=trials,
                                  jobs=max(1, multiprocessing.cpu_count()), report=False)  # fmt: skip
        t0 = time.perf_counter()
        if run(args) != 0:
            raise RuntimeError("asa bench study: the batch study failed (its errors are printed above)")
        wall = time.perf_counter() - t0
        summary = json.loads((Path(tmp) / "study.json").read_text())
        t1 = time.perf_counter()
        if write_report(Path(tmp)) != 0:
            raise RuntimeError("asa bench study: the report on the batch study failed (its errors are printed above)")
        analysis = time.perf_counter() - t1
    # a few participants of unequal length leave a core idle at the end, which 30 of them, shared out as each
    # one ends, hardly do: the full study's rate is each participant's own rate on a core times the cores
    per_core = summary["simulated_s"] / summary["participant_wall_s"]
    n, full_tasks, k = FULL_STUDY
    full_simulated_s = n * len(full_tasks.split(",")) * k * summary["simulated_s"] / max(1, summary["trials"])
    estimate = round(full_simulated_s / (per_core * args.jobs), 0)
    whole = (participants, tasks, trials) == FULL_STUDY
    return {
        "wall_s": round(wall, 1) if whole else estimate,
        "wall_s_basis": "measured: the whole study ran"
        if whole
        else f"extrapolated from {participants} participants × tasks {tasks} × {trials} trial(s), per core",
        "sample_wall_s": round(wall, 1),
        "participants": participants,
        "jobs": args.jobs,
        "simulated_s": summary["simulated_s"],
        "simulated_s_per_wall_s": round(summary["simulated_s"] / wall, 2),
        "simulated_s_per_core_s": round(per_core, 2),
        "full_study_wall_s_estimate": estimate,
        "analysis_s": round(analysis, 2),
    }
