"""Classification metrics as REFERENCE.md §Evaluation definitions states them (fixed label order).

Confusion C: rows true, columns predicted. Accuracy = trace / ΣC. F1_k = 2TP / (2TP + FP + FN), 0 when undefined.
Weighted F1 = Σ support_k F1_k / Σ support_k. Macro F1 = mean F1_k over the label set. Balanced accuracy = mean
recall over the classes present. Weighted recall equals accuracy.
"""

from __future__ import annotations

import numpy as np


def confusion(y_true: np.ndarray, y_pred: np.ndarray, n_labels: int) -> np.ndarray:
    """C (n_labels × n_labels) of int64 counts, rows true, columns predicted."""
    y_true, y_pred = np.asarray(y_true, np.int64), np.asarray(y_pred, np.int64)
    if y_true.shape != y_pred.shape:
        raise ValueError(f"labels and predictions differ in shape: {y_true.shape} vs {y_pred.shape}")
    c = np.zeros((n_labels, n_labels), np.int64)
    np.add.at(c, (y_true, y_pred), 1)
    return c


def f1_per_class(c: np.ndarray) -> np.ndarray:
    """F1_k = 2TP / (2TP + FP + FN), 0 where the denominator is 0."""
    tp = np.diag(c).astype(np.float64)
    denominator = 2 * tp + (c.sum(axis=0) - tp) + (c.sum(axis=1) - tp)
    return np.divide(2 * tp, denominator, out=np.zeros_like(tp), where=denominator > 0)


def classification_metrics(y_true: np.ndarray, y_pred: np.ndarray, labels: tuple[str, ...]) -> dict:
    """Accuracy, weighted/macro F1, balanced accuracy, per-label F1 and support, and the confusion matrix."""
    c = confusion(y_true, y_pred, len(labels))
    support = c.sum(axis=1)
    f1 = f1_per_class(c)
    total = int(support.sum())
    present = support > 0
    recall = np.divide(np.diag(c), support, out=np.zeros(len(labels)), where=present)
    return {
        "n": total,
        "accuracy": float(np.trace(c) / total) if total else 0.0,
        "weighted_f1": float(support @ f1 / total) if total else 0.0,
        "macro_f1": float(f1.mean()),
        "balanced_accuracy": float(recall[present].mean()) if present.any() else 0.0,
        "f1": {label: float(v) for label, v in zip(labels, f1, strict=True)},
        "support": {label: int(v) for label, v in zip(labels, support, strict=True)},
        "confusion": c.tolist(),
    }
