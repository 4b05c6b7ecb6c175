"""`asa bench [NAME] [--json]`: every benchmark of the project, with its targets, in one table or one object."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Benchmark:
    name: str
    target: str  # "module:function" returning a dict of figures
    targets: dict[str, tuple[str, float]]  # figure → (operator, bound)
    baseline: str = ""  # what the ratios are against, where there is one

    def load(self) -> Callable[[], dict]:
        module, _, attr = self.target.partition(":")
        return getattr(importlib.import_module(module), attr)


BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark(
        "bus",
        "services.bench.bus:run_benchmark",
        {"ratio_p50": ("<=", 1.2), "typed_msgs_per_s": (">=", 100_000)},
        baseline="raw-bytes Zenoh round trip on the same sessions, same run",
    ),
    Benchmark(
        "arm",
        "services.arm_controller.bench_live:run_arm_benchmark",
        {"plan_p99_ms": ("<=", 5.0), "relay_hz_min": (">=", 200.0), "assist_latency_p99_ms": ("<=", 30.0)},
        baseline="planning in process; relay and assist over Zenoh with the arm controller live in a subprocess",
    ),
    Benchmark(
        "sensors",
        "services.sensor_hub.bench:run_benchmark",
        {"ppg_frames_per_s": (">=", 20_000)},
    ),
    Benchmark(
        "coordinator",
        "services.coordinator.bench:run_benchmark",
        {
            "latency_p99_ms": ("<=", 5.0),
            "peak_rss_bytes": ("<=", 150e6),
            "cpu_percent_arms_affect": ("<=", 5.0),
            "cpu_percent_arms_geometry": ("<=", 5.0),
        },
        baseline="estimate published → AssistRequest received over Zenoh, coordinator live in a subprocess; "
        "CPU against the same coordinator with nothing arriving (cpu_percent_idle)",
    ),
    Benchmark(
        "recorder",
        "services.recorder.bench:run_benchmark",
        {"cpu_percent": ("<=", 20.0), "peak_rss_bytes": ("<=", 250e6)},
        baseline="a bare zenoh-python subscriber to everything receiving the same ~835 messages/s (ratio)",
    ),
    Benchmark(
        "estimator",
        "services.estimator.bench:run_benchmark",
        {"fusion_p99_ms": ("<=", 1.0), "face_fps": (">=", 30.0), "e2e_p99_ms": ("<=", 20.0)},
        baseline="e2e: batch publish → estimate arrival over Zenoh, estimator live in a subprocess",
    ),
    Benchmark(
        "fusion",
        "services.estimator.fusion.bench:run_benchmark",
        {"fusion_p99_ms": ("<=", 1.0)},
    ),
    Benchmark(
        "sim",
        "sim.bench_session:run_benchmark",
        {"realtime_factor": (">=", 60.0)},
        baseline="one participant's whole session (tasks 1–3 × 3 trials) alone: signals, face 10 Hz, RGB-D 15 Hz, "
        "slaves following masters",
    ),
    Benchmark(
        "sim-instructions",
        "sim.bench_instructions:run_benchmark",
        {},
        baseline="callgrind instruction counts of 3 s of the sim benchmark's session, each stream on and off "
        "(deterministic: compare two trees with PYTHONPATH=TREE)",
    ),
    Benchmark(
        "study",
        "sim.study:run_benchmark",
        {"wall_s": ("<=", 900.0)},
        baseline="2 participants × tasks 1–3 measured, 30 × 9 trials extrapolated from their rate per core "
        "(--full-study: the whole study measured)",
    ),
    Benchmark(
        "sim-world",
        "sim.bench_world:run_benchmark",
        {"render_ms_p50": ("<=", 3.0), "world_step_us": ("<=", 200.0)},
    ),
    Benchmark(
        "perception",
        "services.perception.bench:run_perception_benchmark",
        {"fps": (">=", 15.0)},
    ),
)


def _check(value: float, op: str, bound: float) -> bool:
    return value <= bound if op == "<=" else value >= bound


def evaluate(bench: Benchmark, figures: dict) -> dict[str, dict]:
    """figure → {value, target, ok} for every figure that has a target."""
    out = {}
    for key, (op, bound) in bench.targets.items():
        value = figures.get(key)
        ok = value is not None and _check(float(value), op, bound)
        out[key] = {"value": value, "target": f"{op} {bound:g}", "ok": ok}
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    names = [b.name for b in BENCHMARKS]
    parser.add_argument("names", nargs="*", metavar="NAME", help=f"benchmarks to run (default: all of {names})")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument(
        "--full-study", action="store_true", help="study: run and time the whole 30-participant study (~15 min)"
    )


def run(args: argparse.Namespace) -> int:
    by_name = {b.name: b for b in BENCHMARKS}
    unknown = [n for n in args.names if n not in by_name]
    if unknown:
        print(f"asa bench: unknown benchmark(s) {unknown}; known: {sorted(by_name)}", file=sys.stderr)
        return 2
    chosen = [by_name[n] for n in args.names] or list(BENCHMARKS)
    results: dict[str, dict] = {}
    for bench in chosen:
        print(f"running {bench.name} …", file=sys.stderr, flush=True)
        with contextlib.redirect_stdout(sys.stderr):  # a benchmark's own prints must not break --json's object
            options = {"full": True} if bench.name == "study" and getattr(args, "full_study", False) else {}
            figures = bench.load()(**options)
        results[bench.name] = {"figures": figures, "targets": evaluate(bench, figures), "baseline": bench.baseline}
    if args.json:
        if len(chosen) == 1:  # `asa bench bus --json` prints that benchmark's figures at the top level
            only = results[chosen[0].name]
            print(json.dumps({**only["figures"], "targets": only["targets"]}))
        else:
            print(json.dumps(results))
    else:
        print(format_table(results))
    return 0 if all(t["ok"] for r in results.values() for t in r["targets"].values()) else 1


def format_table(results: dict[str, dict]) -> str:
    rows = [("benchmark", "figure", "value", "target", "ok")]
    for name, res in results.items():
        for key, value in res["figures"].items():
            t = res["targets"].get(key)
            rows.append((name, key, str(value), t["target"] if t else "", ("yes" if t["ok"] else "NO") if t else ""))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
