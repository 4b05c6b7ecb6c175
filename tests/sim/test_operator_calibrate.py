"""The world-free study harness lands group A near the paper's Table II and shows the assistance effect."""

from __future__ import annotations

from statistics import fmean as mean

import pytest

from sim.annotation import AnnotationRow
from sim.operator.calibrate import (
    PAPER_TABLE_II,
    TASKS,
    category_shares,
    durations_of,
    main,
    simulate_group,
    simulate_in_world,
    world_participants,
)
from sim.operator.config import load_operator_config

CONFIG = load_operator_config()
TOLERANCE = 5.0


@pytest.fixture(scope="module")
def groups():
    out = {}
    for group in ("A", "B", "C"):
        logs, rows = simulate_group(group, 10, seed=1, config=CONFIG)
        out[group] = (logs, rows, durations_of(logs))
    return out


def test_manual_group_lands_within_five_points_of_table_ii_row_a(groups):
    logs, rows, durations = groups["A"]
    shares = category_shares(rows, durations)
    productive, neutral, adverse = PAPER_TABLE_II["A"]
    assert shares["productive"] == pytest.approx(productive, abs=TOLERANCE)
    assert shares["neutral"] == pytest.approx(neutral, abs=TOLERANCE)
    assert shares["adverse"] == pytest.approx(adverse, abs=TOLERANCE)
    assert len(logs) == 10 * 9


def test_task_two_is_the_most_adverse(groups):
    _, rows, durations = groups["A"]
    adverse = {task: category_shares(rows, durations, task)["adverse"] for task in TASKS}
    assert adverse[2] > adverse[3] and adverse[2] > adverse[1]


def test_task_two_takes_longest_and_errs_most(groups):
    logs, _, _ = groups["A"]
    by_task = {t: [log for log in logs if log.task == t] for t in TASKS}
    durations = {t: mean([log.duration_s for log in by_task[t]]) for t in TASKS}
    errors = {t: mean([len(log.errors_s) for log in by_task[t]]) for t in TASKS}
    assert durations[2] == max(durations.values()) and 120.0 < durations[2] < 200.0
    assert errors[2] == max(errors.values())


def test_assistance_raises_the_productive_share_and_lowers_neutral(groups):
    shares = {g: category_shares(rows, durations) for g, (_, rows, durations) in groups.items()}
    for assisted in ("B", "C"):
        assert shares[assisted]["productive"] > shares["A"]["productive"] + 3
        assert shares[assisted]["neutral"] < shares["A"]["neutral"] - 2
    assert mean([bool(log.assist_starts_s) for log in groups["C"][0] if log.task == 2]) > 0.5
    assert not any(log.assist_starts_s for log in groups["A"][0])


def test_shares_average_cell_proportions_over_non_empty_bins():
    rows = [
        AnnotationRow("P1", "A", 1, 1, 1.0, "neutral"),  # bin 0: all neutral
        AnnotationRow("P1", "A", 1, 1, 60.0, "focused"),  # bin 60: half productive, half adverse
        AnnotationRow("P1", "A", 1, 1, 61.0, "stressed"),
        AnnotationRow("P1", "A", 1, 1, 100.0, "happy"),  # t = V belongs to the last bin
    ]
    shares = category_shares(rows, {("P1", 1, 1): 100.0})
    assert shares == pytest.approx({"neutral": 100 / 3, "productive": 50.0, "adverse": 50 / 3})


def test_harness_is_deterministic_for_a_seed():
    a = simulate_group("A", 2, seed=7, config=CONFIG)[1]
    assert a == simulate_group("A", 2, seed=7, config=CONFIG)[1]
    assert a != simulate_group("A", 2, seed=8, config=CONFIG)[1]


def test_command_line_prints_the_proportions(capsys):
    assert main(["--participants", "2", "--seed", "1", "--groups", "A"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("group") and out.splitlines()[1].startswith("A")


def test_world_run_is_group_a_of_the_batch_study_at_its_rates():
    from sim.operator.calibrate import WORLD_PHYSICS_HZ, WORLD_REST_S
    from sim.study import BATCH_SIM

    assert world_participants(10)[:3] == ["P01", "P04", "P07"] and len(world_participants(10)) == 10
    assert f"physics_hz={WORLD_PHYSICS_HZ}" in BATCH_SIM and f"rest_s={WORLD_REST_S}" in BATCH_SIM


def test_world_run_annotates_the_simulated_trial_within_its_duration():
    durations, rows = simulate_in_world("P01", 1, CONFIG, tasks=(1,), trials=1)
    assert list(durations) == [("P01", 1, 1)]
    duration = durations[("P01", 1, 1)]
    assert 10.0 < duration <= 180.5  # the task's time limit
    assert len(rows) >= 5
    assert {(r.participant, r.group, r.task, r.trial) for r in rows} == {("P01", "A", 1, 1)}
    assert all(0.0 <= r.t_s <= duration + 1e-6 for r in rows)
    assert sum(category_shares(rows, durations).values()) == pytest.approx(100.0)
