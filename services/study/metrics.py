"""Classification metrics from the confusion matrix, by the project's evaluation definitions (the protocol and model
reference the project was built against).

C has rows = true label, columns = predicted label, in a fixed label order. Accuracy = trace/ΣC;
F1_k = 2TP/(2TP + FP + FN), 0 when undefined; weighted F1 = Σ support_k·F1_k / Σ support_k; macro F1 = mean F1_k
over the whole label set, so a state nobody reported and no method predicted counts as 0 (scikit-learn's
f1_score(average="macro") with labels=the label set and zero_division=0, not its default over the labels seen);
balanced accuracy = mean recall over the classes present (support > 0). Weighted recall equals accuracy by
construction and is reported as a self-check. With no matched sample every score is undefined (NaN).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def label_codes(values: np.ndarray | Sequence[str], labels: Sequence[str]) -> np.ndarray:
    """Each value's index in `labels`; ValueError naming the first value that is not a label."""
    values = np.asarray(values)
    lab = np.asarray(labels)
    order = np.argsort(lab)
    if len(values) == 0:
        return np.zeros(0, dtype=np.int64)
    pos = np.clip(np.searchsorted(lab[order], values), 0, len(lab) - 1)
    found = lab[order][pos] == values
    if not found.all():
        bad = str(values[int(np.argmin(found))])
        raise ValueError(f"label {bad!r} is not one of {', '.join(map(str, labels))}")
    return order[pos].astype(np.int64)


def confusion(y_true: np.ndarray, y_pred: np.ndarray, n_labels: int) -> np.ndarray:
    """C[i, j] = number of samples with true code i predicted as code j (codes 0 … n_labels − 1)."""
    y_true, y_pred = np.asarray(y_true, np.int64), np.asarray(y_pred, np.int64)
    return np.bincount(y_true * n_labels + y_pred, minlength=n_labels * n_labels).reshape(n_labels, n_labels)


def confusion_of_labels(y_true: Sequence[str], y_pred: Sequence[str], labels: Sequence[str]) -> np.ndarray:
    """The confusion matrix of label sequences in the order of `labels`."""
    return confusion(label_codes(y_true, labels), label_codes(y_pred, labels), len(labels))


def _ratio(num: np.ndarray, den: np.ndarray, undefined: float) -> np.ndarray:
    out = np.full(num.shape, undefined, dtype=np.float64)
    np.divide(num, den, out=out, where=den > 0)
    return out


@dataclass(frozen=True)
class Scores:
    """Scores of one confusion matrix; per-class arrays follow the label order. NaN where undefined."""

    confusion: np.ndarray
    support: np.ndarray  # Σ_j C[k, j]
    recall: np.ndarray  # TP/support (NaN where support = 0)
    precision: np.ndarray  # TP/Σ_i C[i, k] (NaN where never predicted)
    f1: np.ndarray  # 2TP/(2TP + FP + FN), 0 when undefined
    accuracy: float
    weighted_f1: float
    macro_f1: float
    balanced_accuracy: float
    weighted_recall: float  # = accuracy, a self-check

    @property
    def n(self) -> int:
        return int(self.confusion.sum())


def scores(c: np.ndarray) -> Scores:
    """All the metrics of one confusion matrix (rows true, columns predicted)."""
    c = np.asarray(c, dtype=np.int64)
    tp = np.diag(c).astype(np.float64)
    support = c.sum(axis=1)
    predicted = c.sum(axis=0)
    fp, fn = predicted - tp, support - tp
    total = float(support.sum())
    f1 = _ratio(2 * tp, 2 * tp + fp + fn, 0.0)
    recall = _ratio(tp, support, np.nan)
    present = support > 0
    nan = float("nan")
    return Scores(
        confusion=c,
        support=support,
        recall=recall,
        precision=_ratio(tp, predicted, np.nan),
        f1=f1,
        accuracy=float(tp.sum() / total) if total else nan,
        weighted_f1=float((support * f1).sum() / total) if total else nan,
        macro_f1=float(f1.mean()) if total else nan,
        balanced_accuracy=float(recall[present].mean()) if present.any() else nan,
        weighted_recall=float((support[present] * recall[present]).sum() / total) if total else nan,
    )
