import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.coordinator.trigger import AFFECT_STATES, AdverseTrigger, p_adverse

# Timestamps are multiples of 1/8 s so that every boundary comparison is exact in binary floating point.
STEP = 0.125


def feed(trigger: AdverseTrigger, samples: list[tuple[float, float]]) -> list[float]:
    """Feeds (t, p) samples and returns the times at which the trigger fired."""
    return [t for t, p in samples if trigger.update(t, p)]


def steady(t_start: float, t_end: float, p: float, step: float = STEP) -> list[tuple[float, float]]:
    n = round((t_end - t_start) / step)
    return [(t_start + i * step, p) for i in range(n + 1)]


def test_p_adverse_sums_fatigued_frustrated_stressed_sad():
    probs = dict(zip(AFFECT_STATES, [0.05, 0.2, 0.15, 0.1, 0.25, 0.15, 0.1], strict=True))
    assert p_adverse([probs[s] for s in AFFECT_STATES]) == pytest.approx(0.1 + 0.25 + 0.15 + 0.1)


def test_p_adverse_of_float32_parts_summing_past_1_by_rounding_is_1():
    parts = [0.0, 0.0, 0.0, 0.30000001192092896, 0.30000001192092896, 0.30000001192092896, 0.10000000149011612]
    assert sum(parts[3:]) > 1.0  # the float32 values of 0.3, 0.3, 0.3, 0.1
    assert p_adverse(parts) == 1.0


def test_decimal_seconds_compare_as_the_nanoseconds_they_are():
    # 2.3 − 1.3 = 0.9999999999999998 in floats: still a hold of H = 1 s
    trigger = AdverseTrigger(theta=0.5, hold_s=1.0, max_gap_s=0.1, cooldown_s=10.0)
    times = [round(1.3 + 0.1 * i, 1) for i in range(11)]
    assert feed(trigger, [(t, 0.9) for t in times]) == [2.3]
    trigger = AdverseTrigger(theta=0.5, hold_s=1.0, max_gap_s=0.5, cooldown_s=10.0)
    assert [trigger.update_ns(t, 0.9) for t in (100, 500_000_100, 1_000_000_100)] == [False, False, True]


def test_p_adverse_ignores_productive_and_neutral_states():
    assert p_adverse([0.4, 0.3, 0.3, 0.0, 0.0, 0.0, 0.0]) == 0.0


@pytest.mark.parametrize("bad", [[0.5] * 6, [0.1] * 8])
def test_p_adverse_refuses_wrong_length(bad):
    with pytest.raises(ValueError, match="need 7"):
        p_adverse(bad)


@pytest.mark.parametrize("value", [math.nan, math.inf, -0.1, 1.5])
def test_p_adverse_refuses_non_probabilities_naming_the_state(value):
    probs = [0.0] * 7
    probs[4] = value
    with pytest.raises(ValueError, match="frustrated"):
        p_adverse(probs)


def test_fires_once_hold_reaches_exactly_h():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0, max_gap_s=0.5, cooldown_s=10.0)
    assert not trig.update(0.0, 0.9)
    assert not trig.update(0.5, 0.9)
    assert not trig.update(0.875, 0.9)
    assert trig.update(1.0, 0.9)
    assert trig.last_trigger_s == 1.0


def test_prediction_exactly_at_theta_does_not_count_as_above():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0)
    assert feed(trig, steady(0.0, 3.0, 0.5)) == []
    assert not trig.holding


def test_prediction_exactly_at_theta_clears_hold():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0, cooldown_s=0.0)
    samples = [*steady(0.0, 0.75, 0.8), (0.875, 0.5), *steady(1.0, 2.0, 0.8)]
    assert feed(trig, samples) == [2.0]


def test_below_threshold_clears_hold_and_next_above_starts_new_one():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0)
    trig.update(0.0, 0.9)
    trig.update(0.25, 0.9)
    assert trig.holding and trig.hold_start_s == 0.0
    trig.update(0.5, 0.1)
    assert not trig.holding and trig.hold_start_s is None
    trig.update(0.75, 0.9)
    assert trig.hold_start_s == 0.75


def test_gap_exactly_g_keeps_hold():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0, max_gap_s=0.5)
    assert feed(trig, [(0.0, 0.9), (0.5, 0.9), (1.0, 0.9)]) == [1.0]


def test_gap_just_above_g_restarts_hold_at_that_prediction():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0, max_gap_s=0.5)
    assert feed(trig, [(0.0, 0.9), (0.5, 0.9), (1.0 + STEP, 0.9)]) == []
    assert trig.hold_start_s == 1.0 + STEP
    assert feed(trig, steady(1.25, 2.125, 0.9)) == [2.125]


def test_equal_timestamp_counts_as_non_monotonic_and_restarts_hold():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0)
    assert feed(trig, [(0.0, 0.9), (0.5, 0.9), (0.5, 0.9), (1.0, 0.9)]) == []
    assert trig.hold_start_s == 0.5
    assert trig.update(1.5, 0.9)


def test_backwards_timestamp_restarts_hold():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0)
    feed(trig, steady(0.0, 0.875, 0.9))
    assert not trig.update(0.25, 0.9)
    assert trig.hold_start_s == 0.25


def test_non_monotonic_below_threshold_prediction_leaves_no_hold():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0)
    feed(trig, steady(0.0, 0.5, 0.9))
    trig.update(0.25, 0.2)
    assert not trig.holding


def test_sustained_evidence_retriggers_exactly_when_cooldown_passes():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0, max_gap_s=0.5, cooldown_s=2.0)
    assert feed(trig, steady(0.0, 5.0, 0.9)) == [1.0, 3.0, 5.0]
    assert trig.hold_start_s == 0.0


def test_cooldown_blocks_new_hold_until_c_after_last_trigger():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0, cooldown_s=10.0)
    fired = feed(trig, [*steady(0.0, 1.0, 0.9), (1.125, 0.1), *steady(1.25, 11.5, 0.9)])
    assert fired == [1.0, 11.0]


def test_no_cooldown_before_first_trigger():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0, cooldown_s=100.0)
    assert feed(trig, steady(3.0, 4.0, 0.9)) == [4.0]


def test_zero_hold_fires_on_first_above_threshold_prediction():
    trig = AdverseTrigger(theta=0.5, hold_s=0.0, cooldown_s=1.0)
    assert feed(trig, [(0.0, 0.2), (0.25, 0.7), (0.5, 0.7), (1.25, 0.7)]) == [0.25, 1.25]


def test_reset_clears_hold_and_cooldown():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0, cooldown_s=10.0)
    feed(trig, steady(0.0, 1.0, 0.9))
    trig.reset()
    assert trig.last_trigger_s is None and not trig.holding and trig.last_prediction_s is None
    assert feed(trig, steady(2.0, 3.0, 0.9)) == [3.0]


def test_status_reports_hold_progress():
    trig = AdverseTrigger(theta=0.5, hold_s=1.0)
    assert trig.held_s == 0.0
    feed(trig, steady(10.0, 10.75, 0.9))
    assert trig.holding and trig.hold_start_s == 10.0 and trig.held_s == 0.75
    assert trig.last_prediction_s == 10.75


def test_keyword_arguments_are_accepted_and_exposed():
    trig = AdverseTrigger(theta=0.6, hold_s=2.0, max_gap_s=0.25, cooldown_s=5.0)
    assert (trig.theta, trig.hold_s, trig.max_gap_s, trig.cooldown_s) == (0.6, 2.0, 0.25, 5.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"theta": -0.01}, "theta"),
        ({"theta": 1.01}, "theta"),
        ({"theta": math.nan}, "theta"),
        ({"theta": 0.5, "hold_s": -1.0}, "hold_s"),
        ({"theta": 0.5, "max_gap_s": math.inf}, "max_gap_s"),
        ({"theta": 0.5, "cooldown_s": -0.5}, "cooldown_s"),
    ],
)
def test_invalid_parameters_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AdverseTrigger(**kwargs)


@pytest.mark.parametrize(("t", "p", "message"), [(math.nan, 0.9, "t_s"), (1.0, math.inf, "p_adverse")])
def test_non_finite_prediction_is_refused_and_state_kept(t, p, message):
    trig = AdverseTrigger(theta=0.5, hold_s=1.0)
    trig.update(0.0, 0.9)
    with pytest.raises(ValueError, match=message):
        trig.update(t, p)
    assert trig.hold_start_s == 0.0 and trig.last_prediction_s == 0.0


def reference_triggers(samples, theta, hold, gap, cooldown):
    """Brute force eq. affect-trigger: rescans the whole history at every prediction."""
    fired: list[bool] = []
    for i, (t, _) in enumerate(samples):
        run_start = i
        while run_start > 0:
            t_before, t_here = samples[run_start - 1][0], samples[run_start][0]
            if t_before >= t_here or t_here - t_before > gap:
                break
            run_start -= 1
        run = range(run_start, i + 1)
        # min over τ ∈ [t − H, t] > θ, with the run reaching back to t − H
        held = any(samples[j][0] <= t - hold and all(samples[k][1] > theta for k in range(j, i + 1)) for j in run)
        previous = [samples[k][0] for k in range(i) if fired[k]]
        cooled = not previous or t - previous[-1] >= cooldown
        fired.append(held and cooled)
    return fired


# Biased towards above-threshold runs and towards the boundaries (p = θ, dt = 0, dt = g) that the rules name.
dt_steps = st.sampled_from([-2, -1, 0, 0, 1, 1, 1, 2, 2, 2, 3, 8])
probs = st.one_of(st.sampled_from([0.0, 0.5, 0.75, 0.75, 0.9, 1.0]), st.floats(0.0, 1.0))


@settings(max_examples=500, deadline=None)
@given(
    steps=st.lists(st.tuples(dt_steps, probs), min_size=1, max_size=80),
    hold_steps=st.sampled_from([0, 1, 2, 3, 4, 8]),
    gap_steps=st.sampled_from([0, 1, 2, 4]),
    cooldown_steps=st.sampled_from([0, 2, 4, 16]),
)
def test_trigger_matches_brute_force_reference(steps, hold_steps, gap_steps, cooldown_steps):
    theta, hold, gap, cooldown = 0.5, hold_steps * STEP, gap_steps * STEP, cooldown_steps * STEP
    samples, t = [], 0.0
    for dt, p in steps:
        t += dt * STEP
        samples.append((t, p))
    trig = AdverseTrigger(theta=theta, hold_s=hold, max_gap_s=gap, cooldown_s=cooldown)
    assert [trig.update(t, p) for t, p in samples] == reference_triggers(samples, theta, hold, gap, cooldown)
