"""`asa bench sim-instructions`: the counted runs (slow: each is a valgrind run) and the boundaries."""

import shutil

import pytest

from sim import bench_instructions
from sim.bench_instructions import count_instructions, run_benchmark


def test_bad_spans_are_refused_before_valgrind_starts():
    with pytest.raises(ValueError, match="simulated_s > 0"):
        count_instructions({}, 0.0, 1.0)
    with pytest.raises(ValueError, match="from_s >= 0"):
        count_instructions({}, 1.0, -1.0)


def test_without_valgrind_the_benchmark_says_what_is_missing(monkeypatch):
    monkeypatch.setattr(bench_instructions.shutil, "which", lambda tool: None)
    figures = run_benchmark(0.1, 0.0)
    assert figures == {"available": False, "reason": figures["reason"]}
    assert "valgrind and callgrind_control not found" in figures["reason"]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_a_counted_stretch_repeats_and_costs_less_with_the_streams_off():
    # from 6 s: the first trial under way (its start does one-off work: planning, first calls)
    on = count_instructions({}, 0.5, 6.0)
    again = count_instructions({}, 0.5, 6.0)
    off = count_instructions({"camera_hz": 0.0, "face_hz": 0.0, "signal_hz": 0.0, "arm_state_hz": 0.0}, 0.5, 6.0)
    assert on > 10_000_000
    assert abs(on - again) / on < 0.02  # the same deterministic stretch
    assert off < 0.6 * on  # the cameras and signals are most of the work


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_a_child_that_fails_is_reported_with_what_valgrind_said():
    with pytest.raises(bench_instructions.InstructionCountError, match="before it was ready"):
        count_instructions({"no_such_setting": 1.0}, 0.1, 0.0)
