"""`asa analyze …` end to end on a tiny dataset: JSON, CSV, PNG, PDF, Markdown and HTML outputs, exit codes."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from services.study import cli
from services.study.dataset import write_dataset
from services.study.synthetic import synthetic_study


def _analyze(argv: list[str]) -> int:
    """As `asa analyze ARGV` runs it: the module's add_arguments() and run() under a parent parser."""
    parser = argparse.ArgumentParser(prog="asa")
    cli.add_arguments(parser.add_subparsers(dest="command").add_parser("analyze"))
    return cli.run(parser.parse_args(["analyze", *argv]))


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("study")
    ds = synthetic_study(
        6, np.random.default_rng(7), annotations_per_trial=12, prediction_hz=1.0, methods={"fusion": 2.0, "qwen": 0.2}
    )
    write_dataset(root, ds)
    return root


def test_report_writes_every_output(study_dir, tmp_path, capsys):
    out = tmp_path / "analysis"
    argv = ["report", str(study_dir), "--out", str(out), "--merge", "sad=stressed"]
    assert _analyze([*argv, "--choices", "qwen=neutral,fatigued,stressed"]) == 0
    names = {p.name for p in out.iterdir()}
    for stem in ("fig_state_proportions", "fig_surveys", "fig_recall", "fig_confusion"):
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"
    assert {"proportion_cells.csv", "proportion_curves.csv", "proportion_totals.csv"} <= names
    assert {"survey_descriptives.csv", "estimation_methods.csv", "estimation_confusion.csv"} <= names
    md = (out / "report.md").read_text()
    assert "| Group | Productive (%) | Neutral (%) | Adverse (%) | Cells |" in md
    assert "| Method | Accuracy | Weighted-F1 |" in md
    assert "![Group average temporal state proportion comparison](fig_state_proportions.png)" in md
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 4 and "<table>" in page
    est = json.loads((out / "estimation.json").read_text())
    assert est["labels"] == ["neutral", "focused", "happy", "fatigued", "frustrated", "stressed"]
    assert est["methods"]["qwen"]["choices"] == ["neutral", "fatigued", "stressed"]
    assert est["methods"]["fusion"]["accuracy"] > est["methods"]["qwen"]["accuracy"]
    printed = capsys.readouterr().out
    assert "productive %" in printed and "weighted-F1" in printed and "wrote " in printed


def test_each_analysis_writes_its_json_and_prints_a_summary(study_dir, tmp_path, capsys):
    for name, key in (
        ("proportions", "relative_productive"),
        ("surveys", "composite_dominance"),
        ("estimation", "methods"),
    ):
        assert _analyze([name, str(study_dir), "--out", str(tmp_path)]) == 0
        doc = json.loads((tmp_path / f"{name}.json").read_text())
        assert key in doc
    out = capsys.readouterr().out
    assert "state proportions" in out and "survey descriptives" in out and "state estimation" in out
    totals = json.loads((tmp_path / "proportions.json").read_text())["groups"]["A"]["total"]
    assert sum(totals.values()) == pytest.approx(100.0)


def test_default_output_directory_is_inside_the_study(study_dir):
    assert _analyze(["proportions", str(study_dir)]) == 0
    assert (study_dir / "analysis" / "proportions.json").exists()


def test_a_bad_dataset_exits_2_naming_file_and_line(study_dir, tmp_path, capsys):
    for name in ("participants.csv", "trials.csv"):
        (tmp_path / name).write_text((study_dir / name).read_text())
    text = (study_dir / "annotations.csv").read_text().splitlines()
    text[3] = text[3].rsplit(",", 1)[0] + ",angry"
    (tmp_path / "annotations.csv").write_text("\n".join(text) + "\n")
    assert _analyze(["proportions", str(tmp_path)]) == 2
    assert "annotations.csv line 4: state 'angry'" in capsys.readouterr().err
    assert _analyze(["estimation", str(tmp_path)]) == 2
    assert "annotations.csv line 4" in capsys.readouterr().err


def test_a_missing_input_or_bad_option_exits_2(study_dir, tmp_path, capsys):
    for name in ("participants.csv", "trials.csv", "annotations.csv"):
        (tmp_path / name).write_text((study_dir / name).read_text())
    assert _analyze(["estimation", str(tmp_path)]) == 2
    assert "predictions.csv is missing" in capsys.readouterr().err
    assert _analyze(["estimation", str(study_dir), "--out", str(tmp_path / "o"), "--choices", "gpt=neutral"]) == 2
    assert "method 'gpt'" in capsys.readouterr().err


def test_report_without_surveys_or_predictions_still_reports_proportions(study_dir, tmp_path, capsys):
    for name in ("participants.csv", "trials.csv", "annotations.csv"):
        (tmp_path / name).write_text((study_dir / name).read_text())
    assert _analyze(["report", str(tmp_path)]) == 0
    assert "estimation: skipped" in capsys.readouterr().out
    assert "Table II" in (tmp_path / "analysis" / "report.md").read_text()


def test_an_output_directory_that_cannot_be_made_exits_2_naming_it(study_dir, tmp_path, capsys):
    in_the_way = tmp_path / "report.txt"
    in_the_way.write_text("not a directory")
    assert _analyze(["report", str(study_dir), "--out", str(in_the_way)]) == 2
    err = capsys.readouterr().err
    assert f"cannot write the results ({in_the_way})" in err and "Traceback" not in err
