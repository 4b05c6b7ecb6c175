"""Random but plausible study datasets for tests and timing (not the simulator: no operator, no signals).

Rows follow the paper's shape: participants split evenly over groups A, B, C; 3 tasks × 3 trials; annotations
spread over each trial with neutral dominant early and late, productive in between, adverse rarer (least in the
assisted groups); predictions at a fixed rate whose argmax follows the annotated state with method-dependent
skill; survey scores per item, group and task on the 0–10 scale.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES, CATEGORY_OF, GROUPS
from services.study.dataset import StudyDataset
from services.study.surveys import SURVEY_ITEMS
from services.study.tables import Annotations, Participants, Predictions, Surveys, Trials

_ADVERSE_RATE = {"A": 0.14, "B": 0.09, "C": 0.11}  # Table II's shares, roughly
_NEUTRAL_RATE = {"A": 0.25, "B": 0.15, "C": 0.06}
_TASK_DURATION_S = {1: 140.0, 2: 160.0, 3: 150.0}
_WITHIN = {  # a state's weight within its category
    "neutral": 1.0,
    "focused": 0.85,
    "happy": 0.15,
    "fatigued": 0.3,
    "frustrated": 0.35,
    "stressed": 0.25,
    "sad": 0.1,
}
_CAT = np.array([AFFECT_CATEGORIES.index(CATEGORY_OF[s]) for s in AFFECT_STATES])


def _states(progress: np.ndarray, group: str, rng: np.random.Generator) -> np.ndarray:
    """Annotated states: neutral early and at the end, productive in between, adverse at the group's rate."""
    neutral = _NEUTRAL_RATE[group] + 0.6 * np.exp(-progress / 0.08) + 0.3 * np.exp(-(1 - progress) / 0.06)
    adverse = np.full_like(progress, _ADVERSE_RATE[group])
    productive = np.clip(1 - neutral - adverse, 0.05, None)
    cat_p = np.stack([neutral, productive, adverse], 1)
    cat_p /= cat_p.sum(1, keepdims=True)
    cat = (rng.random(len(progress))[:, None] > np.cumsum(cat_p, 1)).sum(1)
    state = np.empty(len(progress), dtype=np.int64)
    for c in range(len(AFFECT_CATEGORIES)):
        members = np.flatnonzero(c == _CAT)
        w = np.array([_WITHIN[AFFECT_STATES[k]] for k in members])
        m = cat == c
        state[m] = rng.choice(members, size=int(m.sum()), p=w / w.sum())
    return state


def _predictions(
    trial_keys: tuple, duration_s: float, ann_t: np.ndarray, ann_state: np.ndarray, skill: float, rate_hz: float, rng
) -> dict:
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    current = ann_state[np.clip(np.searchsorted(ann_t, t, side="right") - 1, 0, len(ann_t) - 1)]
    logits = rng.normal(0.0, 1.0, (len(t), len(AFFECT_STATES)))
    logits[np.arange(len(t)), current] += skill
    p = np.exp(logits - logits.max(1, keepdims=True))
    p /= p.sum(1, keepdims=True)
    r = np.stack([p[:, c == _CAT].sum(1) for c in range(len(AFFECT_CATEGORIES))], 1)
    return {"t_s": t, "p": p, "r": r, "n": len(t), "keys": trial_keys}


def synthetic_study(
    n_participants: int,
    rng: np.random.Generator,
    *,
    tasks: Sequence[int] = (1, 2, 3),
    trials_per_task: int = 3,
    annotations_per_trial: int = 50,
    prediction_hz: float = 10.0,
    methods: dict[str, float] | None = None,
    with_surveys: bool = True,
) -> StudyDataset:
    """A dataset of `n_participants` (groups A, B, C in turn); `methods` maps method name → skill (logit boost
    of the annotated state; 0 is chance); prediction_hz = 0 gives no predictions."""
    methods = {"fusion": 1.5} if methods is None else methods
    names = [f"P{i + 1:02d}" for i in range(n_participants)]
    groups = [GROUPS[i % len(GROUPS)] for i in range(n_participants)]
    trial_rows, ann_parts, pred_parts = [], [], []
    for who, g in zip(names, groups, strict=True):
        for task in tasks:
            for trial in range(1, trials_per_task + 1):
                duration = float(_TASK_DURATION_S.get(task, 150.0) * rng.lognormal(0.0, 0.12))
                completion = float(np.clip(rng.beta(6, 2) - (0.2 if task == 2 else 0.0), 0, 1))
                trial_rows.append((who, g, task, trial, duration, completion))
                n = max(1, int(rng.poisson(annotations_per_trial)))
                t = np.sort(rng.uniform(0.0, duration, n))
                state = _states(t / duration, g, rng)
                ann_parts.append((who, g, task, trial, t, state))
                if prediction_hz > 0:
                    for m, skill in methods.items():
                        pred_parts.append(
                            (m, _predictions((who, g, task, trial), duration, t, state, skill, prediction_hz, rng))
                        )
    cols = list(zip(*trial_rows, strict=True))
    trials = Trials(*cols)
    annotations = Annotations(
        participant=np.concatenate([np.full(len(a[4]), a[0]) for a in ann_parts]),
        group=np.concatenate([np.full(len(a[4]), a[1]) for a in ann_parts]),
        task=np.concatenate([np.full(len(a[4]), a[2]) for a in ann_parts]),
        trial=np.concatenate([np.full(len(a[4]), a[3]) for a in ann_parts]),
        t_s=np.concatenate([a[4] for a in ann_parts]),
        state=np.asarray(AFFECT_STATES)[np.concatenate([a[5] for a in ann_parts])],
    )
    predictions = Predictions.concat(
        Predictions(
            *(np.full(d["n"], k) for k in d["keys"]), t_s=d["t_s"], p=d["p"], r=d["r"], method=np.full(d["n"], m)
        )
        for m, d in pred_parts
    )
    surveys = _surveys(names, groups, tasks, rng) if with_surveys else Surveys.empty()
    return StudyDataset(Participants(names, groups), trials, annotations, predictions, surveys)


def _surveys(names: list[str], groups: list[str], tasks: Sequence[int], rng: np.random.Generator) -> Surveys:
    base = {"A": 5.5, "B": 6.5, "C": 7.0}
    rows = []
    for who, g in zip(names, groups, strict=True):
        for task in tasks:
            for k, item in enumerate(SURVEY_ITEMS):
                mean = base[g] + 0.8 * (task - 1) * (k < 3) - 0.3 * k
                rows.append((who, g, task, item, float(np.clip(np.round(rng.normal(mean, 1.5)), 0, 10))))
    return Surveys(*zip(*rows, strict=True)) if rows else Surveys.empty()
