"""The estimator comparison (the paper's Table III and Fig. state_accuracy).

Per method: each annotation is matched to the nearest prediction of its trial within the tolerance
(`services.study.matching`); the predicted state is the argmax of p̂ after merging (`sad=stressed` sums p̂_sad
into p̂_stressed and relabels sad annotations as stressed) and, for a zero-shot baseline restricted to the states
it can name, the argmax over those only. Scores come from the confusion matrix (`services.study.metrics`).
Unmatched annotations are counted and reported, never dropped silently: coverage = matched / total.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.labels import AFFECT_STATES, GROUPS
from services.study.dataset import StudyDataset
from services.study.files import jsonable, write_json, write_rows
from services.study.matching import Matches, match_nearest
from services.study.metrics import Scores, confusion, label_codes, scores

DEFAULT_TOLERANCE_S = 3.0


@dataclass(frozen=True)
class LabelSpace:
    """The evaluated labels: AFFECT_STATES without the merged-away ones, in that order."""

    labels: tuple[str, ...]
    merge: dict[str, str]  # source state → target state

    def state_codes(self, states: np.ndarray) -> np.ndarray:
        """Annotated states as label codes, merged states relabelled as their target."""
        states = np.asarray(states)
        for src, dst in self.merge.items():
            states = np.where(states == src, dst, states)
        return label_codes(states, self.labels)

    def probabilities(self, p: np.ndarray) -> np.ndarray:
        """p̂ over `labels`: each merged state's probability summed into its target."""
        out = p[:, [AFFECT_STATES.index(s) for s in self.labels]].copy()
        for src, dst in self.merge.items():
            out[:, self.labels.index(dst)] += p[:, AFFECT_STATES.index(src)]
        return out


def label_space(merge: Mapping[str, str] | None = None) -> LabelSpace:
    """Checks a merge map (known states, no self-merge, no chains) and gives the label space."""
    merge = dict(merge or {})
    for src, dst in merge.items():
        for s in (src, dst):
            if s not in AFFECT_STATES:
                raise ValueError(f"--merge {src}={dst}: {s!r} is not one of {', '.join(AFFECT_STATES)}")
        if src == dst:
            raise ValueError(f"--merge {src}={dst}: a state cannot be merged into itself")
        if dst in merge:
            raise ValueError(f"--merge {src}={dst}: {dst!r} is itself merged into {merge[dst]!r}; merge into that")
    return LabelSpace(tuple(s for s in AFFECT_STATES if s not in merge), merge)


def parse_merge(texts: Iterable[str]) -> dict[str, str]:
    """`["sad=stressed"]` → {"sad": "stressed"}."""
    out: dict[str, str] = {}
    for text in texts:
        src, sep, dst = text.partition("=")
        if not sep or not src or not dst:
            raise ValueError(f"--merge {text!r}: expected SOURCE=TARGET, e.g. sad=stressed")
        if src.strip() in out:
            raise ValueError(f"--merge {text!r}: {src.strip()!r} is already merged into {out[src.strip()]!r}")
        out[src.strip()] = dst.strip()
    return out


def parse_choices(texts: Iterable[str]) -> dict[str, tuple[str, ...]]:
    """`["qwen=neutral,fatigued,stressed"]` → {"qwen": ("neutral", "fatigued", "stressed")}."""
    out: dict[str, tuple[str, ...]] = {}
    for text in texts:
        method, sep, states = text.partition("=")
        names = tuple(s.strip() for s in states.split(",") if s.strip())
        if not sep or not method.strip() or not names:
            raise ValueError(f"--choices {text!r}: expected METHOD=state1,state2,…, e.g. qwen=neutral,stressed")
        out[method.strip()] = names
    return out


def _choice_codes(method: str, names: Sequence[str], space: LabelSpace) -> np.ndarray:
    for s in names:
        if s in space.merge:
            raise ValueError(f"--choices {method}: {s!r} is merged into {space.merge[s]!r}; name {space.merge[s]!r}")
        if s not in space.labels:
            raise ValueError(f"--choices {method}: {s!r} is not one of {', '.join(space.labels)}")
    if len(set(names)) != len(names):
        raise ValueError(f"--choices {method}: a state is named twice in {', '.join(names)}")
    return np.array([space.labels.index(s) for s in names], dtype=np.int64)


def predicted_codes(p: np.ndarray, space: LabelSpace, choices: np.ndarray | None = None) -> np.ndarray:
    """argmax of the merged p̂ over all labels, or over `choices` only (first label wins a tie)."""
    q = space.probabilities(p)
    if choices is None:
        return np.argmax(q, axis=1)
    return choices[np.argmax(q[:, choices], axis=1)]


@dataclass(frozen=True)
class MethodResult:
    method: str
    choices: tuple[str, ...] | None
    scores: Scores
    matches: Matches


@dataclass(frozen=True)
class Estimation:
    labels: tuple[str, ...]
    merge: dict[str, str]
    tolerance_s: float
    groups: tuple[str, ...]
    n_annotations: int
    methods: dict[str, MethodResult]


def evaluate_methods(
    dataset: StudyDataset,
    tolerance_s: float = DEFAULT_TOLERANCE_S,
    merge: Mapping[str, str] | None = None,
    choices: Mapping[str, Sequence[str]] | None = None,
    groups: Sequence[str] | None = None,
) -> Estimation:
    """Matches, confusion matrix and scores per method of predictions.csv, over the annotations of `groups`."""
    space = label_space(merge)
    methods = dataset.predictions.methods()
    choices = dict(choices or {})
    for m in choices:
        if m not in methods:
            raise ValueError(f"--choices names method {m!r}; predictions.csv has {', '.join(methods) or 'none'}")
    codes = {m: _choice_codes(m, names, space) for m, names in choices.items()}
    groups = tuple(groups or GROUPS)
    for g in groups:
        if g not in GROUPS:
            raise ValueError(f"--group {g!r} is not one of {', '.join(GROUPS)}")
    ann, pred = dataset.annotations, dataset.predictions
    a_in = np.isin(ann.group, groups)
    a_trial, a_t = dataset.annotation_trial[a_in], ann.t_s[a_in]
    truth = space.state_codes(ann.state[a_in])
    p_in = np.isin(pred.group, groups)
    results = {}
    for m in methods:
        sel = np.flatnonzero(p_in & (pred.method == m))
        matches = match_nearest(a_trial, a_t, dataset.prediction_trial[sel], pred.t_s[sel], tolerance_s)
        hit = matches.matched
        guess = predicted_codes(pred.p[sel[matches.prediction[hit]]], space, codes.get(m))
        c = confusion(truth[hit], guess, len(space.labels))
        results[m] = MethodResult(m, tuple(choices[m]) if m in choices else None, scores(c), matches)
    return Estimation(space.labels, space.merge, float(tolerance_s), groups, int(a_in.sum()), results)


def _per_label(labels: Sequence[str], values: np.ndarray) -> dict[str, Any]:
    return {label: v for label, v in zip(labels, values.tolist(), strict=True)}


def method_json(r: MethodResult, labels: Sequence[str]) -> dict[str, Any]:
    s, mt = r.scores, r.matches
    return {
        "choices": list(r.choices) if r.choices is not None else None,
        "accuracy": s.accuracy,
        "weighted_f1": s.weighted_f1,
        "macro_f1": s.macro_f1,
        "balanced_accuracy": s.balanced_accuracy,
        "weighted_recall": s.weighted_recall,
        "coverage": mt.coverage,
        "n_annotations": len(mt.prediction),
        "n_matched": int(mt.matched.sum()),
        "n_unmatched": int((~mt.matched).sum()),
        "n_without_predictions": mt.n_without_predictions,
        "n_beyond_tolerance": mt.n_beyond_tolerance,
        "support": _per_label(labels, s.support),
        "recall": _per_label(labels, s.recall),
        "precision": _per_label(labels, s.precision),
        "f1": _per_label(labels, s.f1),
        "confusion": s.confusion.tolist(),
    }


def estimation_json(est: Estimation) -> dict[str, Any]:
    """estimation.json: labels (the confusion matrices' row and column order), methods.<M>.{accuracy, …}."""
    return jsonable(
        {
            "labels": list(est.labels),
            "merge": est.merge,
            "tolerance_s": est.tolerance_s,
            "groups": list(est.groups),
            "n_annotations": est.n_annotations,
            "confusion_axes": "rows true, columns predicted",
            "methods": {m: method_json(r, est.labels) for m, r in est.methods.items()},
        }
    )


def write_estimation(est: Estimation, out: Path) -> list[Path]:
    """estimation.json, estimation_methods.csv, estimation_classes.csv, estimation_confusion.csv."""
    heads = ["method", "accuracy", "weighted_f1", "macro_f1", "balanced_accuracy", "coverage"]
    heads += ["n_matched", "n_annotations"]
    methods = []
    for m, r in est.methods.items():
        s, mt = r.scores, r.matches
        n_matched = int(mt.matched.sum())
        methods.append(
            (m, s.accuracy, s.weighted_f1, s.macro_f1, s.balanced_accuracy, mt.coverage, n_matched, len(mt.prediction))
        )
    classes = [
        (m, label, int(r.scores.support[k]), r.scores.recall[k], r.scores.precision[k], r.scores.f1[k])
        for m, r in est.methods.items()
        for k, label in enumerate(est.labels)
    ]
    cells = [
        (m, t, p, int(r.scores.confusion[i, j]))
        for m, r in est.methods.items()
        for i, t in enumerate(est.labels)
        for j, p in enumerate(est.labels)
    ]
    return [
        write_json(out / "estimation.json", estimation_json(est)),
        write_rows(out / "estimation_methods.csv", heads, methods),
        write_rows(
            out / "estimation_classes.csv", ["method", "label", "support", "recall", "precision", "f1"], classes
        ),
        write_rows(out / "estimation_confusion.csv", ["method", "true", "predicted", "count"], cells),
    ]


def summary(est: Estimation) -> str:
    """Table III with coverage and the unmatched counts."""
    merged = ", ".join(f"{s}→{d}" for s, d in est.merge.items()) or "none"
    lines = [
        f"state estimation: {est.n_annotations} annotations of group(s) {', '.join(est.groups)}, "
        f"tolerance {est.tolerance_s:g} s, merged {merged}",
        f"{'method':<24}{'accuracy':>10}{'weighted-F1':>13}{'macro-F1':>10}{'bal. acc.':>11}{'coverage':>10}"
        f"{'unmatched':>11}",
    ]
    for m, r in est.methods.items():
        s, mt = r.scores, r.matches
        note = f"  (choices: {', '.join(r.choices)})" if r.choices else ""
        lines.append(
            f"{m:<24}{s.accuracy:>10.3f}{s.weighted_f1:>13.3f}{s.macro_f1:>10.3f}{s.balanced_accuracy:>11.3f}"
            f"{mt.coverage:>10.3f}{int((~mt.matched).sum()):>11}{note}"
        )
    return "\n".join(lines)
