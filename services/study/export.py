"""`asa export-study RECORDING… --out DIR`: the study dataset layout built from recordings.

Trials come from the recorded TaskEvents (start → end/stop/exit, duration and completion), annotations from the
SelfAnnotation messages, predictions from the AffectEstimates published during each trial (t_s from the
trial's start). `collect` is shared with `asa eval`, which adds the predictions of an offline rerun.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.messages import AffectEstimate, Message, SelfAnnotation, TaskEvent
from services.study.dataset import TABLE_NAMES, StudyDataset, load_table, write_dataset
from services.study.tables import TABLES, AnnotationRow, DatasetError, ParticipantRow, PredictionRow, TrialRow


@dataclass
class StudyRows:
    participants: dict[str, str] = field(default_factory=dict)
    trials: list[TrialRow] = field(default_factory=list)
    annotations: list[AnnotationRow] = field(default_factory=list)
    predictions: list[PredictionRow] = field(default_factory=list)
    _open: dict[str, tuple[TaskEvent, float]] = field(default_factory=dict)  # participant → (start, progress)
    _starts: dict[tuple[str, int, int], TaskEvent] = field(default_factory=dict)
    _intervals: list[tuple[int, int, TaskEvent]] = field(default_factory=list)  # finished trials: (t0, t1, start)

    def add(self, msg: Message, method: str = "recorded") -> None:
        if isinstance(msg, TaskEvent):
            self._task(msg)
        elif isinstance(msg, SelfAnnotation):
            self.annotations.append(AnnotationRow(msg.participant, msg.group, msg.task, msg.trial, msg.t_s, msg.state))
        elif isinstance(msg, AffectEstimate) and msg.available:
            self.add_estimate(msg, method)

    def _task(self, ev: TaskEvent) -> None:
        self.participants[ev.participant] = ev.group
        if ev.kind == "start":
            self._open[ev.participant] = (ev, 0.0)
            self._starts[(ev.participant, ev.task, ev.trial)] = ev
            return
        opened = self._open.get(ev.participant)
        if opened is None:
            return
        start, _ = opened
        self._open[ev.participant] = (start, ev.progress)
        if ev.kind in ("end", "stop", "exit"):
            duration = (ev.t_ns - start.t_ns) / 1e9
            self.trials.append(TrialRow(ev.participant, ev.group, start.task, start.trial, duration, ev.progress))
            self._intervals.append((start.t_ns, ev.t_ns, start))
            del self._open[ev.participant]

    def add_estimate(self, e: AffectEstimate, method: str) -> None:
        """A prediction for the trial the estimate falls in: an open one, or (offline reruns) a finished one."""
        starts = [start for t0, t1, start in self._intervals if t0 <= e.t_ns <= t1]
        starts += [start for start, _ in self._open.values() if start.t_ns <= e.t_ns]
        for start in starts:
            if e.operator in (start.participant, "") or len(starts) == 1:
                t_s = (e.t_ns - start.t_ns) / 1e9
                row = PredictionRow(start.participant, start.group, start.task, start.trial, t_s,
                                    tuple(e.p_states), tuple(e.r_categories), method)  # fmt: skip
                self.predictions.append(row)
                return

    def dataset(self) -> StudyDataset:
        done = {(t.participant, t.task, t.trial) for t in self.trials}
        keep = lambda r: (r.participant, r.task, r.trial) in done  # noqa: E731 - rows of finished trials only
        return StudyDataset.from_rows(
            participants=[ParticipantRow(p, g) for p, g in sorted(self.participants.items())],
            trials=self.trials,
            annotations=[a for a in self.annotations if keep(a)],
            predictions=[p for p in self.predictions if keep(p)],
        )


def collect(messages: Iterable[Message], method: str = "recorded") -> StudyRows:
    rows = StudyRows()
    for msg in messages:
        rows.add(msg, method)
    return rows


def merged_with(root: Path, ds: StudyDataset) -> StudyDataset:
    """`ds` merged into the study already at `root`: a participant's rows of a table are replaced only when
    the recordings hold rows of that table for them, so another participant's export, the answers of
    `asa annotate` and a session's surveys (none of which the recordings carry) stay."""
    tables = {}
    for name in TABLE_NAMES:
        new, path = getattr(ds, name), root / TABLES[name].FILE
        if not path.exists():
            tables[name] = new
            continue
        old, _ = load_table(path, TABLES[name])  # a broken file is refused (file and line), never dropped
        covered = set(new.participant.tolist())
        kept = old.take(~np.isin(old.participant, list(covered))) if covered else old
        tables[name] = TABLES[name].concat([kept, new])
    return StudyDataset(**tables)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recordings", nargs="+", type=Path, help="recording file(s) (.mcap)")
    parser.add_argument(
        "--out", type=Path, required=True,
        help="study directory to write; rows already there of participants (or tables) the recordings do not "
        "cover are kept",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from services.recorder.reader import read_recording, recordings_problem

    problem = recordings_problem(list(args.recordings))
    if problem:
        print(f"asa export-study: {problem}", file=sys.stderr)
        return 2
    rows = collect(r.message for r in read_recording(list(args.recordings)))
    try:
        ds = merged_with(args.out, rows.dataset())
        write_dataset(args.out, ds)
    except DatasetError as exc:
        print(f"asa export-study: {exc}", file=sys.stderr)
        return 2
    print(f"asa export-study: {len(rows.trials)} trials, {len(rows.annotations)} annotations, "
          f"{len(rows.predictions)} predictions → {args.out}")  # fmt: skip
    return 0
