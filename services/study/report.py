"""report.md and report.html: the study's tables in the paper's layout, with the figures.

Table II (Group | Productive (%) | Neutral (%) | Adverse (%)), the relative productive changes, task performance,
survey means per group, task and item, and Table III (Method | Accuracy | Weighted-F1) with coverage and
per-class recall. The report is a list of blocks rendered twice: Markdown (figures linked) and a self-contained
HTML page (figures embedded as data URIs).
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.labels import AFFECT_CATEGORIES
from services.study.estimation import Estimation
from services.study.proportions import StateProportions, percent_change
from services.study.surveys import ALL_TASKS, COMPOSITE, Descriptives, SurveyResults


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Text:
    text: str


@dataclass(frozen=True)
class Table:
    caption: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Image:
    path: Path
    caption: str


Block = Heading | Text | Table | Image


def _num(value: float, digits: int) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def proportion_blocks(sp: StateProportions, figure: Path | None) -> list[Block]:
    order = ("productive", "neutral", "adverse")
    rows = tuple(
        (g, *(_num(t.share[AFFECT_CATEGORIES.index(c)], 1) for c in order), str(t.n_cells))
        for g, t in sp.totals.items()
    )
    blocks: list[Block] = [
        Heading("Temporal affective state proportions"),
        Table(
            "Table II. Mean annotated state proportions by group",
            ("Group", "Productive (%)", "Neutral (%)", "Adverse (%)", "Cells"),
            rows,
        ),
    ]
    if sp.unannotated_groups:
        blocks.append(Text(f"Group(s) {', '.join(sp.unannotated_groups)}: trials but no annotations."))
    if sp.relative_productive:
        parts = [f"{g} vs {h}: {percent_change(v)}" for (g, h), v in sp.relative_productive.items()]
        blocks.append(Text("Relative change of the productive share, (S̄_G / S̄_H − 1)·100: " + "; ".join(parts) + "."))
    perf = tuple(
        (p.group, str(p.task), str(p.n_trials), _num(p.mean_completion, 2), _num(p.mean_duration_s, 2))
        for p in sp.performance
    )
    blocks.append(Table("Task performance", ("Group", "Task", "Trials", "Mean completion", "Mean duration (s)"), perf))
    if figure is not None:
        blocks.append(Image(figure, "Group average temporal state proportion comparison"))
    return blocks


def _mean_sd(d: Descriptives | None) -> str:
    if d is None:
        return "—"
    return _num(d.mean, 2) if not np.isfinite(d.sd) else f"{d.mean:.2f} ± {d.sd:.2f}"


def _median_iqr(d: Descriptives | None) -> str:
    return "—" if d is None else f"{d.median:.1f} ({d.iqr:.1f})"


def survey_blocks(sr: SurveyResults, figure: Path | None) -> list[Block]:
    tasks = (*sr.tasks, ALL_TASKS)
    means, medians = [], []
    for item in sr.items:
        for t in tasks:
            cells = [sr.cells.get((g, t, item)) for g in sr.groups]
            if any(cells):
                means.append((item, str(t), *(_mean_sd(d) for d in cells)))
                medians.append((item, str(t), *(_median_iqr(d) for d in cells)))
    for t in tasks:
        cells = [sr.composite.get((g, t)) for g in sr.groups]
        if any(cells):
            means.append((COMPOSITE, str(t), *(_mean_sd(d) for d in cells)))
            medians.append((COMPOSITE, str(t), *(_median_iqr(d) for d in cells)))
    head = ("Item", "Task", *sr.groups)
    blocks: list[Block] = [
        Heading("Post-trial survey"),
        Table("Survey scores per group, mean ± SD (0–10; SD with ddof = 1)", head, tuple(means)),
        Table("Survey scores per group, median (IQR = Q3 − Q1)", head, tuple(medians)),
    ]
    if sr.composite_missing:
        blocks.append(Text(f"No {COMPOSITE} score: surveys.csv lacks {', '.join(sr.composite_missing)}."))
    if figure is not None:
        blocks.append(Image(figure, "Group subjective workload and utility comparison"))
    return blocks


def estimation_blocks(est: Estimation, recall: Path | None, confusion: Path | None) -> list[Block]:
    table3 = tuple((m, _num(r.scores.accuracy, 3), _num(r.scores.weighted_f1, 3)) for m, r in est.methods.items())
    details = tuple(
        (
            m,
            _num(r.scores.macro_f1, 3),
            _num(r.scores.balanced_accuracy, 3),
            _num(r.matches.coverage, 3),
            str(int(r.matches.matched.sum())),
            str(int((~r.matches.matched).sum())),
            ", ".join(r.choices) if r.choices else "all",
        )
        for m, r in est.methods.items()
    )
    recalls = tuple((m, *(_num(v, 3) for v in r.scores.recall)) for m, r in est.methods.items())
    supports = tuple((m, *(str(int(n)) for n in r.scores.support)) for m, r in est.methods.items())
    merged = ", ".join(f"{s} into {d}" for s, d in est.merge.items()) or "none"
    blocks: list[Block] = [
        Heading("State estimation methods comparison"),
        Text(
            f"{est.n_annotations} annotations of group(s) {', '.join(est.groups)}; each matched to the nearest "
            f"prediction of the same participant, group, task and trial within {est.tolerance_s:g} s (ties to the "
            f"earlier). Merged states: {merged}."
        ),
        Table("Table III. State prediction accuracy comparison", ("Method", "Accuracy", "Weighted-F1"), table3),
        Table(
            "Further scores and matching",
            ("Method", "Macro-F1", "Balanced acc.", "Coverage", "Matched", "Unmatched", "Choices"),
            details,
        ),
        Table("Per-class accuracy (recall)", ("Method", *est.labels), recalls),
        Table("Per-class support (matched annotations)", ("Method", *est.labels), supports),
    ]
    blocks += [
        Image(p, c)
        for p, c in (
            (recall, "Affective state prediction accuracy comparison"),
            (confusion, "Confusion matrices (rows true, columns predicted)"),
        )
        if p
    ]
    return blocks


def render_markdown(blocks: list[Block], title: str) -> str:
    out = [f"# {title}", ""]
    for b in blocks:
        if isinstance(b, Heading):
            out += ["#" * b.level + " " + b.text, ""]
        elif isinstance(b, Text):
            out += [b.text, ""]
        elif isinstance(b, Table):
            out += [f"*{b.caption}*", "", "| " + " | ".join(b.header) + " |"]
            out.append("|" + "|".join("---" if k == 0 else "---:" for k in range(len(b.header))) + "|")
            out += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in b.rows]
            out.append("")
        else:
            out += [f"![{b.caption}]({b.path.name})", ""]
    return "\n".join(out)


_CSS = (
    "body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em}"
    "table{border-collapse:collapse;margin:0.5em 0 1.5em}th,td{border:1px solid #bbb;padding:0.25em 0.6em}"
    "td{text-align:right}td:first-child{text-align:left}caption{text-align:left;font-style:italic}"
    "img{max-width:100%}figcaption{font-style:italic}"
)


def render_html(blocks: list[Block], title: str) -> str:
    e = html.escape
    out = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{e(title)}</title><style>{_CSS}</style>",
        f"</head><body><h1>{e(title)}</h1>",
    ]
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{e(b.text)}</h{b.level}>")
        elif isinstance(b, Text):
            out.append(f"<p>{e(b.text)}</p>")
        elif isinstance(b, Table):
            head = "".join(f"<th>{e(h)}</th>" for h in b.header)
            rows = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in b.rows)
            out.append(f"<table><caption>{e(b.caption)}</caption><tr>{head}</tr>{rows}</table>")
        else:
            data = base64.b64encode(b.path.read_bytes()).decode("ascii")
            out.append(
                f"<figure><img src='data:image/png;base64,{data}' alt='{e(b.caption)}'>"
                f"<figcaption>{e(b.caption)}</figcaption></figure>"
            )
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_report(out: Path, blocks: list[Block], title: str = "ASA study report") -> list[Path]:
    """report.md (figures linked beside it) and report.html (self-contained)."""
    out.mkdir(parents=True, exist_ok=True)
    md, page = out / "report.md", out / "report.html"
    md.write_text(render_markdown(blocks, title) + "\n", encoding="utf-8")
    page.write_text(render_html(blocks, title), encoding="utf-8")
    return [md, page]
