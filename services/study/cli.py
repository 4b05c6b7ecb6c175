"""`asa analyze {proportions,surveys,estimation,report} STUDY_DIR [--out DIR]`: the paper's study metrics.

Each subcommand loads and checks the dataset, writes JSON and CSV into --out (default STUDY_DIR/analysis) and
prints a short summary; `report` runs all three (those whose files exist), draws the figures (PNG and PDF) and
writes report.md and report.html. Exit status 2 on a dataset or option error, with the file and line.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from services.study import estimation, figures, proportions, report, surveys
from services.study.dataset import StudyDataset, load_dataset
from services.study.tables import Annotations, DatasetError, Predictions, Surveys


class OptionError(ValueError):
    """A bad command-line option (--merge, --choices, --group, --tolerance-s)."""


def _out(args: argparse.Namespace) -> Path:
    return args.out if args.out is not None else args.study_dir / "analysis"


def _require(dataset: StudyDataset, *files: str) -> None:
    tables = {
        Annotations.FILE: dataset.annotations,
        Predictions.FILE: dataset.predictions,
        Surveys.FILE: dataset.surveys,
    }
    for name in files:
        if len(tables[name]) == 0:
            state = "has no rows" if (dataset.root / name).exists() else "is missing"
            raise DatasetError(f"{dataset.root / name} {state}; this analysis needs it")


def _wrote(paths: list[Path], out: Path) -> None:
    print(f"wrote {', '.join(p.name for p in paths)} to {out}")


def _estimate(dataset: StudyDataset, args: argparse.Namespace) -> estimation.Estimation:
    try:
        return estimation.evaluate_methods(
            dataset,
            tolerance_s=args.tolerance_s,
            merge=estimation.parse_merge(args.merge),
            choices=estimation.parse_choices(args.choices),
            groups=args.group or None,
        )
    except ValueError as exc:
        raise OptionError(str(exc)) from None


def run_proportions(args: argparse.Namespace) -> int:
    dataset = load_dataset(args.study_dir, tables=("annotations",))
    _require(dataset, Annotations.FILE)
    sp = proportions.state_proportions(dataset)
    print(proportions.summary(sp))
    _wrote(proportions.write_proportions(sp, _out(args)), _out(args))
    return 0


def run_surveys(args: argparse.Namespace) -> int:
    dataset = load_dataset(args.study_dir, tables=("surveys",))
    _require(dataset, Surveys.FILE)
    sr = surveys.survey_results(dataset.surveys)
    print(surveys.summary(sr))
    _wrote(surveys.write_surveys(sr, _out(args)), _out(args))
    return 0


def run_estimation(args: argparse.Namespace) -> int:
    dataset = load_dataset(args.study_dir, tables=("annotations", "predictions"))
    _require(dataset, Annotations.FILE, Predictions.FILE)
    est = _estimate(dataset, args)
    print(estimation.summary(est))
    _wrote(estimation.write_estimation(est, _out(args)), _out(args))
    return 0


def run_report(args: argparse.Namespace) -> int:
    dataset = load_dataset(args.study_dir)
    _require(dataset, Annotations.FILE)
    out = _out(args)
    sp = proportions.state_proportions(dataset)
    print(proportions.summary(sp))
    written = proportions.write_proportions(sp, out)
    figs = figures.state_proportion_figure(sp, out)
    blocks = report.proportion_blocks(sp, figs[0])
    written += figs
    if len(dataset.surveys):
        sr = surveys.survey_results(dataset.surveys)
        print(surveys.summary(sr))
        figs = figures.survey_figure(sr, out)
        written += surveys.write_surveys(sr, out) + figs
        blocks += report.survey_blocks(sr, figs[0])
    else:
        print(f"surveys: skipped, {Surveys.FILE} is missing or empty")
    if len(dataset.predictions):
        est = _estimate(dataset, args)
        print(estimation.summary(est))
        recall, confusion = figures.recall_figure(est, out), figures.confusion_figure(est, out)
        written += estimation.write_estimation(est, out) + recall + confusion
        blocks += report.estimation_blocks(est, recall[0], confusion[0])
    else:
        print(f"estimation: skipped, {Predictions.FILE} is missing or empty")
    written += report.write_report(out, blocks, f"ASA study report: {args.study_dir.name}")
    _wrote(written, out)
    return 0


def _estimation_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--tolerance-s",
        type=float,
        default=estimation.DEFAULT_TOLERANCE_S,
        help="largest |Δt| between an annotation and its prediction (default 3 s)",
    )
    p.add_argument(
        "--merge",
        action="append",
        default=[],
        metavar="SOURCE=TARGET",
        help="evaluate SOURCE as TARGET (its probability summed into TARGET's), e.g. sad=stressed; repeatable",
    )
    p.add_argument(
        "--choices",
        action="append",
        default=[],
        metavar="METHOD=STATE,…",
        help="restrict METHOD's argmax to the states it can predict, e.g. qwen=neutral,fatigued,stressed",
    )
    p.add_argument(
        "--group", action="append", default=[], metavar="G", help="evaluate the annotations of group G only; repeatable"
    )


_SUBCOMMANDS: tuple[tuple[str, str, Callable[[argparse.Namespace], int], bool], ...] = (
    (
        "proportions",
        "state proportions over normalized task progress (Table II, the group curves)",
        run_proportions,
        False,
    ),
    ("surveys", "survey mean, SD, median and IQR per group, task and item; composite dominance", run_surveys, False),
    (
        "estimation",
        "estimator accuracy, weighted/macro F1, balanced accuracy, confusion (Table III)",
        run_estimation,
        True,
    ),
    ("report", "all three analyses, figures (PNG, PDF), report.md and report.html", run_report, True),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="analysis", metavar="ANALYSIS", required=True)
    for name, help_text, func, with_estimation in _SUBCOMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("study_dir", type=Path, metavar="STUDY_DIR", help="the study dataset directory")
        p.add_argument("--out", type=Path, default=None, help="output directory (default: STUDY_DIR/analysis)")
        if with_estimation:
            _estimation_options(p)
        p.set_defaults(analyze=func)


def run(args: argparse.Namespace) -> int:
    try:
        return args.analyze(args)
    except (DatasetError, OptionError) as exc:
        print(f"asa analyze {args.analysis}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the output directory: a file in the way, no permission, a full disk
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"asa analyze {args.analysis}: cannot write the results{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
