"""The study dataset layout for fusion training: self-annotations matched to feature windows.

STUDY_DIR/annotations.csv — one row per self-annotation (the SelfAnnotation message's fields):
  participant, group, task, trial, t_s (seconds from trial start), state (one of AFFECT_STATES)[, flag]
STUDY_DIR/windows.npz — the estimator's inputs at each prediction time, N windows:
  participant (N,) str, group (N,) str, task (N,) int, trial (N,) int, t_s (N,) float (window end, s from start)
  face (N, D_F) float32, face_available (N,) bool
  physio (N, 16) float32, physio_mask (N, 16) bool
  motion (N, 2, N_M) float32, motion_mask (N, 2, N_M) bool   (sides left, right)
  physio_names (16,) str, motion_names (N_M,) str, backbone () str
Matching: a window takes the state of the annotation of the same participant, group, task and trial that is
nearest in time, if within `match_s` (3 s, the paper's evaluation tolerance). Each annotation's windows form one
episode; the trial is "group/task/trial". Unmatched windows are not used; annotations without any window are
counted in the dataset description (coverage), never dropped silently.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from common.labels import AFFECT_STATES
from services.estimator.training.dataset import FusionDataset
from services.study.tables import Annotations

ANNOTATION_COLUMNS = tuple(c.name for c in Annotations.COLUMNS)
WINDOW_ARRAYS = (
    "participant",
    "group",
    "task",
    "trial",
    "t_s",
    "face",
    "face_available",
    "physio",
    "physio_mask",
    "motion",
    "motion_mask",
    "physio_names",
    "motion_names",
    "backbone",
)
MATCH_S = 3.0

Key = tuple[str, str, int, int]


def load_annotations(path: Path) -> list[tuple[Key, float, int]]:
    """((participant, group, task, trial), t_s, state index) per annotations.csv row."""
    with Path(path).open(newline="") as f:
        reader = csv.DictReader(f)
        header = [h.strip() for h in reader.fieldnames or []]
        missing = [c for c in ANNOTATION_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{path}: annotations lack columns {missing}")
        out = []
        for line, raw in enumerate(reader, start=2):
            row = {k.strip(): (v or "").strip() for k, v in raw.items()}
            state = row["state"].lower()
            if state not in AFFECT_STATES:
                raise ValueError(f"{path}:{line}: unknown state {row['state']!r}; the states are {AFFECT_STATES}")
            try:
                key = (row["participant"], row["group"], int(row["task"]), int(row["trial"]))
                out.append((key, float(row["t_s"]), AFFECT_STATES.index(state)))
            except ValueError:
                raise ValueError(f"{path}:{line}: task and trial must be integers and t_s a number: {row}") from None
    return out


def match_annotations(
    keys: list[Key], t_s: np.ndarray, annotations: list[tuple[Key, float, int]], match_s: float = MATCH_S
) -> np.ndarray:
    """For each window, the index of its nearest same-trial annotation within match_s, or −1."""
    by_key: dict[Key, list[int]] = {}
    for i, (key, _, _) in enumerate(annotations):
        by_key.setdefault(key, []).append(i)
    times = np.array([a[1] for a in annotations])
    matched = np.full(len(keys), -1, np.int64)
    for w, key in enumerate(keys):
        candidates = by_key.get(key)
        if candidates:
            gaps = np.abs(times[candidates] - t_s[w])
            best = int(gaps.argmin())
            if gaps[best] <= match_s:
                matched[w] = candidates[best]
    return matched


def load_study(study_dir: Path, match_s: float = MATCH_S) -> FusionDataset:
    """Labelled windows from a study directory (module docstring)."""
    study_dir = Path(study_dir)
    if not study_dir.is_dir():
        raise ValueError(f"{study_dir}: not a directory (a training study is what asa sim study writes)")
    absent = [name for name in ("annotations.csv", "windows.npz") if not (study_dir / name).is_file()]
    if absent:
        raise ValueError(f"{study_dir}: missing {', '.join(absent)} (a training study is what asa sim study writes)")
    annotations = load_annotations(study_dir / "annotations.csv")
    with np.load(study_dir / "windows.npz", allow_pickle=False) as npz:
        absent = [a for a in WINDOW_ARRAYS if a not in npz]
        if absent:
            raise ValueError(f"{study_dir / 'windows.npz'}: missing arrays {absent}")
        w = {a: npz[a] for a in WINDOW_ARRAYS}
    keys = [
        (str(p), str(g), int(k), int(r))
        for p, g, k, r in zip(w["participant"], w["group"], w["task"], w["trial"], strict=True)
    ]
    matched = match_annotations(keys, w["t_s"].astype(np.float64), annotations, match_s)
    rows = np.flatnonzero(matched >= 0)
    if rows.size == 0:
        raise ValueError(f"{study_dir}: no window lies within {match_s} s of an annotation of its trial")
    used = np.unique(matched[rows])
    ann = matched[rows]
    return FusionDataset(
        face=w["face"][rows],
        face_available=w["face_available"][rows],
        physio=w["physio"][rows],
        physio_mask=w["physio_mask"][rows],
        motion=w["motion"][rows],
        motion_mask=w["motion_mask"][rows],
        state=np.array([annotations[i][2] for i in ann]),
        participant=w["participant"][rows],
        trial=np.array([f"{keys[i][1]}/{keys[i][2]}/{keys[i][3]}" for i in rows]),
        episode=ann.astype(str),
        physio_names=tuple(w["physio_names"].tolist()),
        motion_names=tuple(w["motion_names"].tolist()),
        backbone=str(w["backbone"]),
        description=(
            f"study {study_dir.name}: {len(rows)} of {len(keys)} windows matched within {match_s} s to "
            f"{len(used)} of {len(annotations)} annotations"
        ),
    )
