"""`asa bench --json` prints one JSON object on stdout, whatever a benchmark prints while it runs."""

from __future__ import annotations

import argparse
import json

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
