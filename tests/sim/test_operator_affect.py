"""The latent affect process: determinism, trial phases, precision steps, errors, difficulty, assistance."""

from __future__ import annotations

import copy
from collections import Counter

import numpy as np
import pytest

from common.config import ConfigError
from common.labels import ADVERSE_STATES, AFFECT_STATES, CATEGORY_OF
from sim.operator.affect import AffectContext, AffectProcess, StateTimeline
from sim.operator.calibrate import simulate_group
from sim.operator.config import load_operator_config
from sim.operator.traits import OperatorTraits, sample_traits

CONFIG = load_operator_config()
ADVERSE = [AFFECT_STATES.index(s) for s in ADVERSE_STATES]


def traits(**kw) -> OperatorTraits:
    base = dict(
        participant="P01",
        base_hr_bpm=70.0,
        hrv_scale=1.0,
        breath_bpm=14.0,
        perfusion=0.01,
        reactivity=1.0,
        expressiveness=1.0,
        skill=1.0,
        fatigability=1.0,
        annotation_noise=0.1,
    )
    return OperatorTraits(**{**base, **kw})


def run(seed: int, task: int = 1, duration_s: float = 90.0, precision: bool = False) -> StateTimeline:
    proc = AffectProcess(traits(), np.random.default_rng(seed), CONFIG.affect)
    for k in range(int(duration_s * 10)):
        t = k * 0.1
        proc.step(t, 0.1, AffectContext(task, t / duration_s, precision=precision))
    return proc.timeline


def adverse_p(proc: AffectProcess, ctx: AffectContext) -> float:
    return float(proc.probabilities(ctx)[ADVERSE].sum())


def test_same_seed_gives_the_same_state_sequence_and_another_seed_a_different_one():
    a, b, c = run(4), run(4), run(5)
    assert (a.times, a.states) == (b.times, b.states)
    assert (a.times, a.states) != (c.times, c.states)


def test_neutral_dominates_the_opening_and_focused_the_middle_of_trials():
    logs, _ = simulate_group("A", 10, seed=2, config=CONFIG)
    opening, middle = Counter(), Counter()
    for log in logs:
        for t0, t1, state in log.timeline.spans(log.duration_s):
            for lo, hi, bucket in ((0.0, 0.1, opening), (0.3, 0.7, middle)):
                overlap = min(t1, hi * log.duration_s) - max(t0, lo * log.duration_s)
                bucket[state] += max(overlap, 0.0)
    assert opening.most_common(1)[0][0] == "neutral"
    assert opening["neutral"] > 0.5 * sum(opening.values())
    assert middle.most_common(1)[0][0] == "focused"


def test_trial_starts_neutral_and_release_brings_neutral_back():
    proc = AffectProcess(traits(), np.random.default_rng(0), CONFIG.affect)
    assert proc.state == "neutral" and proc.entered_s == 0.0
    p = {x: proc.probabilities(AffectContext(2, x))[AFFECT_STATES.index("neutral")] for x in (0.0, 0.5, 1.0)}
    assert p[0.0] > p[1.0] > p[0.5]


def test_precision_step_errors_and_difficulty_raise_the_adverse_probability():
    proc = AffectProcess(traits(), np.random.default_rng(0), CONFIG.affect)
    calm = AffectContext(1, 0.5)
    assert adverse_p(proc, AffectContext(1, 0.5, precision=True)) > adverse_p(proc, calm)
    assert adverse_p(proc, AffectContext(2, 0.5)) > adverse_p(proc, AffectContext(3, 0.5)) > adverse_p(proc, calm)
    before = adverse_p(proc, calm)
    proc.step(45.0, 0.1, calm)
    proc.on_error("misgrasp")
    assert adverse_p(proc, calm) > 2 * before


def test_error_arousal_decays_back_towards_calm():
    proc = AffectProcess(traits(), np.random.default_rng(0), CONFIG.affect)
    calm = AffectContext(1, 0.5)
    baseline = adverse_p(proc, calm)
    proc.step(0.0, 0.1, calm)
    proc.on_error("drop")
    right_after = adverse_p(proc, calm)
    for k in range(1, 601):
        proc.step(k * 0.1, 0.1, calm)
    assert adverse_p(proc, calm) < baseline + 0.1 * (right_after - baseline)


def test_pending_precision_steps_make_operators_adverse_more_of_the_time():
    def adverse_share(precision: bool) -> float:
        spans = [span for seed in range(30) for span in run(seed, 2, 150.0, precision).spans(150.0)]
        total = sum(t1 - t0 for t0, t1, _ in spans)
        return sum(t1 - t0 for t0, t1, s in spans if s in ADVERSE_STATES) / total

    assert adverse_share(True) > 1.5 * adverse_share(False)


def test_reactive_operators_are_pulled_harder_towards_adverse_states():
    ctx = AffectContext(2, 0.5, precision=True)
    calm = AffectProcess(traits(reactivity=0.5), np.random.default_rng(0), CONFIG.affect)
    touchy = AffectProcess(traits(reactivity=1.6), np.random.default_rng(0), CONFIG.affect)
    assert adverse_p(touchy, ctx) > adverse_p(calm, ctx)


def _adverse_process(seed: int) -> tuple[AffectProcess, float]:
    """A process stepped under strain until it is in an adverse state; returns it and the time."""
    proc = AffectProcess(traits(), np.random.default_rng(seed), CONFIG.affect)
    t = 0.0
    while not proc.adverse:
        t += 0.1
        proc.step(t, 0.1, AffectContext(2, 0.5, precision=True))
    return proc, t


def _spell_left_s(proc: AffectProcess, t: float, assist: bool) -> float:
    start = t
    while proc.adverse and t - start < 120.0:
        t += 0.1
        proc.step(t, 0.1, AffectContext(2, 0.5, precision=False, assist_active=assist))
    return t - start


def test_help_during_an_adverse_spell_shortens_it_on_average():
    assisted, unassisted = [], []
    for seed in range(60):
        proc, t = _adverse_process(seed)
        twin = copy.deepcopy(proc)
        proc.step(t, 0.0, AffectContext(2, 0.5, assist_active=True))
        proc.on_assist_start(announced=True)
        assisted.append(_spell_left_s(proc, t, assist=True))
        unassisted.append(_spell_left_s(twin, t, assist=False))
    assert np.mean(assisted) < 0.7 * np.mean(unassisted)


def test_unannounced_help_during_focus_can_annoy():
    annoyed = {True: 0, False: 0}
    for seed in range(400):
        proc = AffectProcess(traits(), np.random.default_rng(seed), CONFIG.affect)
        t = 0.0
        while proc.state != "focused":
            t += 0.1
            proc.step(t, 0.1, AffectContext(1, 0.5))
        for announced in (True, False):
            twin = copy.deepcopy(proc)
            twin.on_assist_start(announced=announced)
            annoyed[announced] += twin.adverse
    assert annoyed[False] > 2 * annoyed[True] + 10


def test_timeline_records_each_change_once_and_answers_lookups():
    tl = StateTimeline(0.0, "neutral")
    tl.append(5.0, "focused")
    tl.append(6.0, "focused")
    tl.append(9.0, "stressed")
    assert list(tl.shifts()) == [(5.0, "focused"), (9.0, "stressed")]
    assert [tl.at(t) for t in (-1.0, 4.9, 5.0, 20.0)] == ["neutral", "neutral", "focused", "stressed"]
    assert list(tl.spans(10.0)) == [(0.0, 5.0, "neutral"), (5.0, 9.0, "focused"), (9.0, 10.0, "stressed")]
    with pytest.raises(ValueError, match="precedes"):
        tl.append(8.0, "sad")


def test_every_state_is_reachable_and_states_are_valid():
    seen = Counter(s for seed in range(20) for s in run(seed, 2, 150.0, precision=True).states)
    assert set(seen) <= set(AFFECT_STATES)
    assert {CATEGORY_OF[s] for s in seen} == {"neutral", "productive", "adverse"}


def test_unknown_task_is_refused():
    proc = AffectProcess(traits(), np.random.default_rng(0), CONFIG.affect)
    with pytest.raises(ValueError, match="task must be"):
        proc.step(0.0, 0.1, AffectContext(4, 0.1))


def test_config_refuses_an_unknown_state_naming_the_field():
    with pytest.raises(ConfigError, match="initial_state"):
        load_operator_config(overrides=["affect.initial_state=angry"])
    with pytest.raises(ConfigError, match="unknown affect states"):
        load_operator_config(overrides=["affect.weights.error.furious=1.0"])


def test_traits_are_deterministic_per_generator_and_within_population_bounds():
    pop = CONFIG.population
    a = sample_traits(np.random.default_rng(9), "P09", pop)
    assert a == sample_traits(np.random.default_rng(9), "P09", pop)
    many = [sample_traits(np.random.default_rng(i), f"P{i}", pop) for i in range(200)]
    assert all(pop.skill.lo <= t.skill <= pop.skill.hi for t in many)
    assert 0.1 < np.mean([t.smile_when_confused for t in many]) < 0.3
    assert len({round(t.base_hr_bpm, 3) for t in many}) > 150
