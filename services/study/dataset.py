"""The study dataset: a directory of CSV files with headers (the recordings lie beside them).

    participants.csv  participant, group
    trials.csv        participant, group, task, trial, duration_s, completion
    annotations.csv   participant, group, task, trial, t_s, state
    predictions.csv   participant, group, task, trial, t_s, p_neutral … p_sad, r_neutral, r_productive, r_adverse
                      [, method]   (several methods compared: one row per method and time)
    surveys.csv       participant, group, task, item, score

Loading validates every row (see `services.study.tables`) and the links between files: each trial's participant
is in participants.csv with the same group, each annotation and prediction has its trials.csv row, each survey
answer's participant is known. Errors name the file and line. `write_dataset` runs the same checks in memory
before it writes, so the batch study cannot write a dataset that would not load.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from services.study.files import read_columns, write_columns
from services.study.tables import (
    TABLES,
    Annotations,
    DatasetError,
    Participants,
    Predictions,
    Surveys,
    Table,
    Trials,
    Where,
    refuse_first,
    row_keys,
)

TABLE_NAMES: tuple[str, ...] = tuple(TABLES)
OPTIONAL_TABLES: tuple[str, ...] = ("annotations", "predictions", "surveys")
_TRIAL_KEY = ("participant", "group", "task", "trial")


def _in_memory(name: str) -> Where:
    return lambda i: f"{name} row {i}"


@dataclass(frozen=True)
class StudyDataset:
    """The five tables of a study; a table whose file is absent is empty."""

    participants: Participants
    trials: Trials
    annotations: Annotations = field(default_factory=Annotations.empty)
    predictions: Predictions = field(default_factory=Predictions.empty)
    surveys: Surveys = field(default_factory=Surveys.empty)
    root: Path | None = None

    @classmethod
    def from_rows(
        cls,
        participants: Iterable[Any],
        trials: Iterable[Any],
        annotations: Iterable[Any] = (),
        predictions: Iterable[Any] = (),
        surveys: Iterable[Any] = (),
    ) -> StudyDataset:
        """Builds a dataset from row objects (ParticipantRow, TrialRow, … or anything with those attributes)."""
        return cls(
            Participants.from_rows(participants),
            Trials.from_rows(trials),
            Annotations.from_rows(annotations),
            Predictions.from_rows(predictions),
            Surveys.from_rows(surveys),
        )

    @cached_property
    def annotation_trial(self) -> np.ndarray:
        """For each annotation, its row in `trials` (−1 when there is none)."""
        return trial_rows(self.trials, self.annotations)

    @cached_property
    def prediction_trial(self) -> np.ndarray:
        """For each prediction, its row in `trials` (−1 when there is none)."""
        return trial_rows(self.trials, self.predictions)

    def check(self, where: Mapping[str, Where] | None = None) -> None:
        """Refuses the first bad row of any table, or a row that links to nothing (DatasetError)."""
        where = dict(where or {})
        at = {name: where.get(name, _in_memory(name)) for name in TABLE_NAMES}
        for name in TABLE_NAMES:
            getattr(self, name).check(at[name])
        self._check_participants(self.trials, at["trials"])
        self._check_participants(self.surveys, at["surveys"])
        for name, rows in (("annotations", self.annotation_trial), ("predictions", self.prediction_trial)):
            table = getattr(self, name)
            refuse_first(
                rows < 0,
                at[name],
                lambda i, t=table: (
                    f"no trials.csv row for participant {t.participant[i]}, group {t.group[i]}, "
                    f"task {t.task[i]}, trial {t.trial[i]}"
                ),
            )

    def _check_participants(self, table: Trials | Surveys, where: Where) -> None:
        known = self.participants
        unknown = lambda i: f"participant {str(table.participant[i])!r} is not in participants.csv"  # noqa: E731
        if len(known) == 0:
            refuse_first(np.ones(len(table), bool), where, unknown)
            return
        order = np.argsort(known.participant)
        names = known.participant[order]
        pos = np.clip(np.searchsorted(names, table.participant), 0, len(names) - 1)
        refuse_first(names[pos] != table.participant, where, unknown)
        group = known.group[order][pos]
        refuse_first(
            group != table.group,
            where,
            lambda i: (
                f"participant {table.participant[i]} is in group {group[i]} in participants.csv, not {table.group[i]}"
            ),
        )


def trial_rows(trials: Trials, table: Table) -> np.ndarray:
    """For each row of `table`, the row of `trials` with the same participant, group, task and trial (−1: none)."""
    n = len(trials)
    if n == 0 or len(table) == 0:
        return np.full(len(table), -1, dtype=np.int64)
    key = row_keys(*[np.concatenate([getattr(trials, c), getattr(table, c)]) for c in _TRIAL_KEY])
    trial_key, query = key[:n], key[n:]
    order = np.argsort(trial_key, kind="stable")
    pos = np.clip(np.searchsorted(trial_key[order], query), 0, n - 1)
    return np.where(trial_key[order][pos] == query, order[pos], -1)


def load_table(path: Path, cls: type[Table], check: bool = True) -> tuple[Table, Where]:
    """One table file, every row checked on its own unless `check` is false (links to other files are checked
    by load_dataset)."""
    kinds = {name: col.kind for col in cls.COLUMNS for name in col.csv_names}
    optional = [col.name for col in cls.COLUMNS if col.default is not None]
    columns, where = read_columns(path, kinds, optional)
    table = cls.from_csv_columns(columns) if len(next(iter(columns.values()))) else cls.empty()
    if check:
        table.check(where)
    return table, where


def load_dataset(root: Path | str, tables: Iterable[str] = OPTIONAL_TABLES) -> StudyDataset:
    """Loads participants.csv, trials.csv and those of `tables` whose files exist, checking every row."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a directory (a study dataset is a directory of CSV files)")
    wanted = {"participants", "trials", *tables}
    unknown = wanted - set(TABLE_NAMES)
    if unknown:
        raise ValueError(f"unknown table(s) {', '.join(sorted(unknown))}; the tables are {', '.join(TABLE_NAMES)}")
    loaded: dict[str, Table] = {}
    where: dict[str, Where] = {}
    for name in TABLE_NAMES:
        cls = TABLES[name]
        path = root / cls.FILE
        if name not in wanted or (name in OPTIONAL_TABLES and not path.exists()):
            continue
        if not path.exists():
            raise DatasetError(f"{path}: missing; a study dataset needs {Participants.FILE} and {Trials.FILE}")
        loaded[name], where[name] = load_table(path, cls, check=False)
    dataset = StudyDataset(**loaded, root=root)  # type: ignore[arg-type]
    dataset.check(where)  # every row of every table, then the links between them
    return dataset


def write_dataset(root: Path | str, dataset: StudyDataset) -> list[Path]:
    """Checks `dataset` in memory, then writes its five CSV files into `root` (created if needed)."""
    dataset.check()
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    return [write_columns(root / TABLES[name].FILE, getattr(dataset, name).csv_columns()) for name in TABLE_NAMES]
