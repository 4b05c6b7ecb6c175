"""`asa bench --json` prints one JSON object on stdout, whatever a benchmark prints while it runs."""

from __future__ import annotations

import argparse
import json

import pytest

import services.bench as bench


def noisy_benchmark() -> dict:
    print("asa sim study: 2 participants …")  # what the study benchmark's run prints
    return {"figure": 1.0}


def test_json_output_is_one_object_even_when_a_benchmark_prints(monkeypatch, capsys):
    fake = bench.Benchmark("noisy", f"{__name__}:noisy_benchmark", {"figure": ("<=", 2.0)})
    monkeypatch.setattr(bench, "BENCHMARKS", (fake, bench.Benchmark("quiet", f"{__name__}:noisy_benchmark", {})))
    assert bench.run(argparse.Namespace(names=[], json=True)) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["noisy"]["targets"]["figure"]["ok"] and "asa sim study" in err


def study_benchmark(full: bool = False) -> dict:
    return {"wall_s": 1000.0 if full else 800.0}


def test_full_study_reaches_the_study_benchmark_only_and_wall_s_is_the_studys_figure(monkeypatch, capsys):
    study = bench.Benchmark("study", f"{__name__}:study_benchmark", {"wall_s": ("<=", 900.0)})
    monkeypatch.setattr(bench, "BENCHMARKS", (study, bench.Benchmark("quiet", f"{__name__}:noisy_benchmark", {})))
    assert bench.run(argparse.Namespace(names=["study"], json=True, full_study=False)) == 0
    assert json.loads(capsys.readouterr().out)["wall_s"] == 800.0
    assert bench.run(argparse.Namespace(names=[], json=True, full_study=True)) == 1  # the measured one misses
    doc = json.loads(capsys.readouterr().out)
    assert doc["study"]["targets"]["wall_s"] == {"value": 1000.0, "target": "<= 900", "ok": False}
    assert doc["quiet"]["figures"] == {"figure": 1.0}  # the other benchmarks take no option


def test_the_real_study_benchmark_targets_wall_s():
    (study,) = [b for b in bench.BENCHMARKS if b.name == "study"]
    assert study.targets == {"wall_s": ("<=", 900.0)}
    import inspect

    assert "full" in inspect.signature(study.load()).parameters


@pytest.mark.parametrize(
    ("name", "module"), [("coordinator", "services.coordinator.bench"), ("recorder", "services.recorder.bench")]
)
def test_the_table_lists_the_targets_its_benchmark_checks(name, module):
    import importlib

    entry = next(b for b in bench.BENCHMARKS if b.name == name)
    assert entry.targets == importlib.import_module(module).TARGETS
