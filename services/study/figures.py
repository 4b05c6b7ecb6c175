"""The study figures, drawn with matplotlib's Agg canvas (no pyplot, no global backend) as PNG and PDF.

- fig_state_proportions: the paper's "Group Average Temporal State Proportion Comparison", one panel per task,
  x = progress bin, a line per category (colour) and group (line style).
- fig_surveys: box plots of the survey scores per item, task and group ("Group Subjective Workload and Utility").
- fig_recall: per-class accuracy (recall) per method ("Affective State Prediction Accuracy Comparison").
- fig_confusion: one confusion matrix per method, rows true, columns predicted, shaded by row share.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from common.labels import AFFECT_CATEGORIES
from services.study.estimation import Estimation
from services.study.proportions import BIN_WIDTH, BINS, StateProportions
from services.study.surveys import SurveyResults

CATEGORY_COLOURS = {"neutral": "#7f7f7f", "productive": "#2ca02c", "adverse": "#d62728"}
GROUP_STYLES = {"A": "-", "B": "--", "C": ":"}
GROUP_COLOURS = {"A": "#1f77b4", "B": "#ff7f0e", "C": "#9467bd"}


def save(fig: Figure, out: Path, stem: str) -> list[Path]:
    """Writes `stem`.png (150 dpi) and `stem`.pdf into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    paths = [out / f"{stem}.png", out / f"{stem}.pdf"]
    fig.savefig(paths[0], dpi=150, bbox_inches="tight")
    fig.savefig(paths[1], bbox_inches="tight", metadata={"CreationDate": None})
    return paths


def state_proportion_figure(sp: StateProportions, out: Path) -> list[Path]:
    tasks = sorted({c.task for c in sp.curves})
    fig = Figure(figsize=(4.2 * max(len(tasks), 1), 3.6), layout="constrained")
    axes = fig.subplots(1, max(len(tasks), 1), sharey=True, squeeze=False)[0]
    x = np.asarray(BINS) + BIN_WIDTH / 2
    for ax, task in zip(axes, tasks, strict=False):
        for curve in (c for c in sp.curves if c.task == task):
            for k, cat in enumerate(AFFECT_CATEGORIES):
                ax.plot(x, curve.share[:, k], GROUP_STYLES.get(curve.group, "-"), color=CATEGORY_COLOURS[cat], lw=1.4)
        ax.set_title(f"Task {task}")
        ax.set_xlabel("task progress (%)")
        ax.set_xlim(0, 100)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("state proportion (%)")
    handles = [Line2D([], [], color=CATEGORY_COLOURS[c], label=c) for c in AFFECT_CATEGORIES]
    handles += [Line2D([], [], color="k", ls=GROUP_STYLES[g], label=f"group {g}") for g in sp.totals]
    fig.legend(handles=handles, loc="outside right center", fontsize="small")
    fig.suptitle("Group average temporal state proportion")
    return save(fig, out, "fig_state_proportions")


def survey_figure(sr: SurveyResults, out: Path) -> list[Path]:
    s = sr.surveys
    cols = min(4, max(len(sr.items), 1))
    rows = -(-max(len(sr.items), 1) // cols)
    fig = Figure(figsize=(3.6 * cols, 3.0 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    width = 0.8 / max(len(sr.groups), 1)
    for ax, item in zip(axes, sr.items, strict=False):
        for j, g in enumerate(sr.groups):
            data, pos = [], []
            for k, t in enumerate(sr.tasks):
                m = (s.item == item) & (s.group == g) & (s.task == t)
                if m.any():
                    data.append(s.score[m])
                    pos.append(k + (j - (len(sr.groups) - 1) / 2) * width)
            if data:
                box = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True, manage_ticks=False)
                for patch in box["boxes"]:
                    patch.set_facecolor(GROUP_COLOURS.get(g, "#cccccc"))
                    patch.set_alpha(0.7)
        ax.set_xticks(range(len(sr.tasks)), [f"Task {t}" for t in sr.tasks])
        ax.set_ylim(-0.5, 10.5)
        ax.set_title(item.replace("_", " "))
        ax.grid(axis="y", alpha=0.3)
    for ax in axes[len(sr.items) :]:
        ax.set_axis_off()
    handles = [Patch(color=GROUP_COLOURS.get(g, "#cccccc"), label=f"group {g}") for g in sr.groups]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles) or 1)
    fig.suptitle("Group subjective workload and utility (0–10)")
    return save(fig, out, "fig_surveys")


def recall_figure(est: Estimation, out: Path) -> list[Path]:
    methods = list(est.methods)
    fig = Figure(figsize=(min(14.0, max(6.0, 1.0 + 0.35 * len(est.labels) * max(1, len(methods)))), 3.6))
    ax = fig.subplots()
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(est.labels))
    for j, m in enumerate(methods):
        recall = np.nan_to_num(est.methods[m].scores.recall, nan=0.0)
        ax.bar(x + (j - (len(methods) - 1) / 2) * width, 100 * recall, width, label=m)
    ax.set_xticks(x, est.labels)
    ax.set_ylim(0, 100)
    ax.set_ylabel("per-class accuracy (recall, %)")
    ax.set_title("Affective state prediction accuracy by class")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize="small")
    fig.set_layout_engine("constrained")
    return save(fig, out, "fig_recall")


def confusion_figure(est: Estimation, out: Path) -> list[Path]:
    methods = list(est.methods)
    n = max(len(methods), 1)
    cols = min(3, n)
    rows = -(-n // cols)
    size = 0.45 * len(est.labels) + 1.5
    fig = Figure(figsize=(size * cols, size * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, m in zip(axes, methods, strict=False):
        c = est.methods[m].scores.confusion
        share = np.divide(c, c.sum(1, keepdims=True), out=np.zeros(c.shape), where=c.sum(1, keepdims=True) > 0)
        ax.imshow(share, vmin=0, vmax=1, cmap="Blues")
        for i, j in np.ndindex(c.shape):
            ax.text(j, i, str(c[i, j]), ha="center", va="center", fontsize=6, color="w" if share[i, j] > 0.5 else "k")
        ax.set_xticks(range(len(est.labels)), est.labels, rotation=60, fontsize=7)
        ax.set_yticks(range(len(est.labels)), est.labels, fontsize=7)
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(m, fontsize=9)
    for ax in axes[len(methods) :]:
        ax.set_axis_off()
    return save(fig, out, "fig_confusion")
