"""The study dataset's five tables as numpy columns, their typed rows, and the per-row checks of the format.

Each table is a frozen dataclass of equal-length columns (strings as numpy `str_`, task and trial as int64,
times and scores as float64; prediction probabilities as (n, 7) and (n, 3) matrices in the label order of
`common.labels`). `check(where)` refuses the first bad row, naming it through `where(i)` ("annotations.csv
line 12" when loaded from a file, "annotations row 11" in memory).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Self

import numpy as np

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES, GROUPS

DEFAULT_METHOD = "predictions"  # the method name of a predictions.csv without a `method` column
PROBABILITY_TOLERANCE = 1e-3  # |Σ p − 1| allowed per prediction row
SCORE_RANGE = (0.0, 10.0)  # the 11-point Likert scale of the post-trial survey
ITEM_NAME = re.compile(r"[a-z][a-z0-9_]*\Z")

Where = Callable[[int], str]


class DatasetError(ValueError):
    """A study dataset file or table that breaks the format; the message names the file (or table) and line."""


@dataclass(frozen=True)
class Col:
    """A table column: `kind` is "str", "int" or "float"; a matrix column has one CSV column per part."""

    name: str
    kind: str
    parts: tuple[str, ...] = ()
    default: str | None = None  # value of a CSV column that may be absent

    @property
    def csv_names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}_{p}" for p in self.parts) if self.parts else (self.name,)


_DTYPES = {"str": np.str_, "int": np.int64, "float": np.float64}
_KEY = (Col("participant", "str"), Col("group", "str"), Col("task", "int"), Col("trial", "int"))


def refuse_first(bad: np.ndarray, where: Where, message: Callable[[int], str]) -> None:
    """Raises DatasetError at the first row where `bad` is true."""
    bad = np.asarray(bad, dtype=bool)
    if bad.any():
        i = int(np.argmax(bad))
        raise DatasetError(f"{where(i)}: {message(i)}")


def row_keys(*columns: np.ndarray) -> np.ndarray:
    """One int64 per row, equal exactly where all the given columns are equal."""
    key = np.zeros(len(columns[0]), dtype=np.int64)
    for col in columns:
        values, inverse = np.unique(col, return_inverse=True)
        if len(key) and int(key.max()) >= 2**62 // max(len(values), 1):
            key = np.unique(key, return_inverse=True)[1].reshape(-1)  # renumber densely so the product fits int64
        key = key * len(values) + inverse.reshape(-1)
    return key


def refuse_duplicates(columns: Sequence[np.ndarray], where: Where, what: Callable[[int], str]) -> None:
    """Refuses the first row (in file order) that repeats an earlier row's values in all `columns`."""
    if len(columns[0]) < 2:
        return
    key = row_keys(*columns)
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    if same.any():
        later, earlier = order[1:][same], order[:-1][same]
        k = int(np.argmin(later))
        i, j = int(later[k]), int(earlier[k])
        raise DatasetError(f"{where(i)}: duplicate {what(i)} (also at {where(j)})")


class Table:
    """Shared behaviour of the dataset tables (subclasses are frozen dataclasses of columns)."""

    COLUMNS: ClassVar[tuple[Col, ...]]
    FILE: ClassVar[str]
    ROW: ClassVar[type]

    def __post_init__(self) -> None:
        n = None
        for col in self.COLUMNS:
            value = np.asarray(getattr(self, col.name), dtype=_DTYPES[col.kind])
            k = len(col.parts)
            if k and value.size == 0:
                value = value.reshape(0, k)
            if (k and (value.ndim != 2 or value.shape[1] != k)) or (not k and value.ndim != 1):
                shape = f"(n, {k})" if k else "(n,)"
                raise DatasetError(f"{self.FILE}: column {col.name} has shape {value.shape}, needs {shape}")
            object.__setattr__(self, col.name, value)
            if n is not None and len(value) != n:
                raise DatasetError(f"{self.FILE}: column {col.name} has {len(value)} rows, the others {n}")
            n = len(value)

    def __len__(self) -> int:
        return len(getattr(self, self.COLUMNS[0].name))

    @classmethod
    def from_rows(cls, rows: Iterable[Any]) -> Self:
        """Builds the table from row objects with one attribute per column (e.g. the table's ROW type)."""
        rows = list(rows)
        return cls(**{c.name: [getattr(r, c.name) for r in rows] for c in cls.COLUMNS})

    @classmethod
    def empty(cls) -> Self:
        return cls(**{c.name: np.zeros((0, len(c.parts)) if c.parts else 0, _DTYPES[c.kind]) for c in cls.COLUMNS})

    @classmethod
    def concat(cls, tables: Iterable[Self]) -> Self:
        """One table holding the rows of `tables` in order."""
        tables = list(tables)
        if not tables:
            return cls.empty()
        return cls(**{c.name: np.concatenate([getattr(t, c.name) for t in tables]) for c in cls.COLUMNS})

    def take(self, index: np.ndarray) -> Self:
        """The rows at `index` (an int array or a boolean mask)."""
        return type(self)(**{c.name: getattr(self, c.name)[index] for c in self.COLUMNS})

    def rows(self) -> Iterator[Any]:
        """The rows as typed row objects (ROW)."""
        cols = [getattr(self, c.name).tolist() for c in self.COLUMNS]
        for values in zip(*cols, strict=True):
            yield self.ROW(*[tuple(v) if isinstance(v, list) else v for v in values])

    def csv_columns(self) -> dict[str, np.ndarray]:
        """The table as CSV columns (a matrix column split into one column per part)."""
        out: dict[str, np.ndarray] = {}
        for col in self.COLUMNS:
            value = getattr(self, col.name)
            if col.parts:
                out.update({name: value[:, j] for j, name in enumerate(col.csv_names)})
            else:
                out[col.name] = value
        return out

    @classmethod
    def from_csv_columns(cls, columns: dict[str, np.ndarray]) -> Self:
        kwargs: dict[str, Any] = {}
        n = len(next(iter(columns.values())))
        for col in cls.COLUMNS:
            if col.parts:
                kwargs[col.name] = np.column_stack([columns[name] for name in col.csv_names]).reshape(n, -1)
            else:
                kwargs[col.name] = columns[col.name] if col.name in columns else np.full(n, col.default)
        return cls(**kwargs)

    def check(self, where: Where) -> None:
        """Refuses the first row that breaks the format (see each table)."""
        names = {c.name for c in self.COLUMNS}
        if "participant" in names:
            refuse_first(self.participant == "", where, lambda i: "participant is empty")
        if "group" in names:
            group = self.group
            refuse_first(
                ~np.isin(group, GROUPS),
                where,
                lambda i: f"group {str(group[i])!r} is not one of {', '.join(GROUPS)}",
            )
        for name in ("task", "trial"):
            if name in names:
                value = getattr(self, name)
                refuse_first(value < 0, where, lambda i, v=value, n=name: f"{n} {v[i]} is negative")


def _refuse_times(t_s: np.ndarray, where: Where) -> None:
    """t_s is seconds from the trial's start: any finite value. One before the start (a flag raised as the trial
    began, clocks a little apart) is progress 0 by P = max(0, ·), and one after the end is 100."""
    refuse_first(~np.isfinite(t_s), where, lambda i: f"t_s {t_s[i]} is not a finite number")


def _refuse_distribution(p: np.ndarray, names: tuple[str, ...], where: Where) -> None:
    outside = ~((p >= 0.0) & (p <= 1.0))  # NaN counts as outside
    refuse_first(
        outside.any(axis=1),
        where,
        lambda i: f"{names[int(np.argmax(outside[i]))]} = {p[i, int(np.argmax(outside[i]))]} is outside [0, 1]",
    )
    total = p.sum(axis=1)
    prefix = names[0].rsplit("_", 1)[0]
    refuse_first(
        np.abs(total - 1.0) > PROBABILITY_TOLERANCE,
        where,
        lambda i: f"{prefix}_* sum to {total[i]:.6g}, not 1 (tolerance {PROBABILITY_TOLERANCE:g})",
    )


@dataclass(frozen=True, slots=True)
class ParticipantRow:
    participant: str
    group: str


@dataclass(frozen=True)
class Participants(Table):
    """participants.csv: one row per participant with their group (A manual, B geometry-driven, C affect-aware)."""

    participant: np.ndarray
    group: np.ndarray
    COLUMNS: ClassVar = _KEY[:2]
    FILE: ClassVar = "participants.csv"
    ROW: ClassVar = ParticipantRow

    def check(self, where: Where) -> None:
        super().check(where)
        refuse_duplicates([self.participant], where, lambda i: f"participant {str(self.participant[i])!r}")


@dataclass(frozen=True, slots=True)
class TrialRow:
    participant: str
    group: str
    task: int
    trial: int
    duration_s: float  # V, the trial's duration that normalizes progress
    completion: float  # completed fraction of the task, 0–1


@dataclass(frozen=True)
class Trials(Table):
    """trials.csv: one row per (participant, group, task, trial) with its duration and completed fraction."""

    participant: np.ndarray
    group: np.ndarray
    task: np.ndarray
    trial: np.ndarray
    duration_s: np.ndarray
    completion: np.ndarray
    COLUMNS: ClassVar = (*_KEY, Col("duration_s", "float"), Col("completion", "float"))
    FILE: ClassVar = "trials.csv"
    ROW: ClassVar = TrialRow

    def check(self, where: Where) -> None:
        super().check(where)
        d, c = self.duration_s, self.completion
        refuse_first(~(np.isfinite(d) & (d > 0)), where, lambda i: f"duration_s {d[i]} is not a positive number")
        refuse_first(~((c >= 0) & (c <= 1)), where, lambda i: f"completion {c[i]} is outside [0, 1]")
        refuse_duplicates(
            [self.participant, self.group, self.task, self.trial],
            where,
            lambda i: f"trial (participant {self.participant[i]}, task {self.task[i]}, trial {self.trial[i]})",
        )


@dataclass(frozen=True, slots=True)
class AnnotationRow:
    participant: str
    group: str
    task: int
    trial: int
    t_s: float  # seconds from trial start
    state: str  # one of AFFECT_STATES, lower case


@dataclass(frozen=True)
class Annotations(Table):
    """annotations.csv: the participants' retrospective self-annotations, one state per flagged moment."""

    participant: np.ndarray
    group: np.ndarray
    task: np.ndarray
    trial: np.ndarray
    t_s: np.ndarray
    state: np.ndarray
    COLUMNS: ClassVar = (*_KEY, Col("t_s", "float"), Col("state", "str"))
    FILE: ClassVar = "annotations.csv"
    ROW: ClassVar = AnnotationRow

    def check(self, where: Where) -> None:
        super().check(where)
        _refuse_times(self.t_s, where)
        state = self.state
        refuse_first(
            ~np.isin(state, AFFECT_STATES),
            where,
            lambda i: f"state {str(state[i])!r} is not one of {', '.join(AFFECT_STATES)} (lower case)",
        )


@dataclass(frozen=True, slots=True)
class PredictionRow:
    participant: str
    group: str
    task: int
    trial: int
    t_s: float
    p: tuple[float, ...]  # seven-state distribution, AFFECT_STATES order
    r: tuple[float, ...]  # three-category distribution, AFFECT_CATEGORIES order
    method: str = DEFAULT_METHOD


@dataclass(frozen=True)
class Predictions(Table):
    """predictions.csv: estimator outputs p̂_t (7 states) and r̂_t (3 categories) per method and time."""

    participant: np.ndarray
    group: np.ndarray
    task: np.ndarray
    trial: np.ndarray
    t_s: np.ndarray
    p: np.ndarray
    r: np.ndarray
    method: np.ndarray
    COLUMNS: ClassVar = (
        *_KEY,
        Col("t_s", "float"),
        Col("p", "float", AFFECT_STATES),
        Col("r", "float", AFFECT_CATEGORIES),
        Col("method", "str", default=DEFAULT_METHOD),
    )
    FILE: ClassVar = "predictions.csv"
    ROW: ClassVar = PredictionRow

    def methods(self) -> tuple[str, ...]:
        """The method names in order of first appearance."""
        names, first = np.unique(self.method, return_index=True)
        return tuple(str(n) for n in names[np.argsort(first)])

    def check(self, where: Where) -> None:
        super().check(where)
        _refuse_times(self.t_s, where)
        _refuse_distribution(self.p, self.COLUMNS[5].csv_names, where)
        _refuse_distribution(self.r, self.COLUMNS[6].csv_names, where)
        refuse_first(self.method == "", where, lambda i: "method is empty")
        refuse_duplicates(
            [self.participant, self.group, self.task, self.trial, self.method, self.t_s],
            where,
            lambda i: f"prediction of method {str(self.method[i])!r} at t_s {self.t_s[i]} for this trial",
        )


@dataclass(frozen=True, slots=True)
class SurveyRow:
    participant: str
    group: str
    task: int
    item: str  # see services.study.surveys.SURVEY_ITEMS
    score: float  # 0–10


@dataclass(frozen=True)
class Surveys(Table):
    """surveys.csv: post-trial questionnaire scores on the 0–10 scale, one row per participant, task and item."""

    participant: np.ndarray
    group: np.ndarray
    task: np.ndarray
    item: np.ndarray
    score: np.ndarray
    COLUMNS: ClassVar = (*_KEY[:3], Col("item", "str"), Col("score", "float"))
    FILE: ClassVar = "surveys.csv"
    ROW: ClassVar = SurveyRow

    def check(self, where: Where) -> None:
        super().check(where)
        item, score = self.item, self.score
        bad_names = [name for name in np.unique(item) if ITEM_NAME.match(name) is None]
        refuse_first(
            np.isin(item, bad_names),
            where,
            lambda i: f"item {str(item[i])!r} is not a lower-case snake_case name (e.g. mental_workload)",
        )
        lo, hi = SCORE_RANGE
        refuse_first(~((score >= lo) & (score <= hi)), where, lambda i: f"score {score[i]} is outside {lo:g}–{hi:g}")
        refuse_duplicates(
            [self.participant, self.task, item],
            where,
            lambda i: f"score for participant {self.participant[i]}, task {self.task[i]}, item {item[i]}",
        )


TABLES: dict[str, type[Table]] = {
    "participants": Participants,
    "trials": Trials,
    "annotations": Annotations,
    "predictions": Predictions,
    "surveys": Surveys,
}
