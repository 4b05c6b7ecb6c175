"""The SDK's per-sample timestamp rule and its refusals."""

from __future__ import annotations

import numpy as np
import pytest

from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.encode import encode_delta_frame


def test_first_frame_after_start_spaces_samples_by_the_rate_ending_at_frame_time() -> None:
    stamps = pmd.sample_timestamps(10_000_000_000, 4, 0, 50)
    assert stamps.tolist() == [9_940_000_000, 9_960_000_000, 9_980_000_000, 10_000_000_000]


def test_later_frames_spread_samples_evenly_after_the_previous_frame() -> None:
    stamps = pmd.sample_timestamps(1_000, 4, 600, None)
    assert stamps.tolist() == [700, 800, 900, 1_000]


def test_half_nanoseconds_round_to_even() -> None:
    # Δ = 5/2 = 2.5: 100 + 2.5 = 102.5 → 102 (even); the last sample is exactly T.
    assert pmd.sample_timestamps(105, 2, 100, None).tolist() == [102, 105]
    # Δ = 6/4 = 1.5: 102.5 → 102, 104, 105.5 → 106, then T = 107.
    assert pmd.sample_timestamps(107, 4, 101, None).tolist() == [102, 104, 106, 107]


def test_rate_is_needed_when_there_is_no_previous_frame() -> None:
    with pytest.raises(pmd.PmdDecodeError, match="sample rate"):
        pmd.sample_timestamps(2_000_000_000, 3, 0, None)
    with pytest.raises(pmd.PmdDecodeError, match="sample rate"):
        pmd.sample_timestamps(2_000_000_000, 3, 0, 0)


def test_single_sample_frame_also_needs_the_rate_after_a_start_as_the_sdk_does() -> None:
    with pytest.raises(pmd.PmdDecodeError, match="sample rate"):
        pmd.sample_timestamps(2_000_000_000, 1, 0, None)


def test_frame_not_after_previous_is_refused() -> None:
    with pytest.raises(pmd.PmdDecodeError, match="not after the previous"):
        pmd.sample_timestamps(100, 2, 100, 52)
    with pytest.raises(pmd.PmdDecodeError, match="not after the previous"):
        pmd.sample_timestamps(50, 2, 100, 52)


def test_timestamps_that_would_precede_the_epoch_are_refused() -> None:
    with pytest.raises(pmd.PmdDecodeError, match="not positive"):
        pmd.sample_timestamps(1_000, 10, 0, 52)
    with pytest.raises(pmd.PmdDecodeError, match="not positive"):  # first = T − Δ(n − 1) = 0 exactly
        pmd.sample_timestamps(20_000_000, 3, 0, 100)


def test_a_first_frame_whose_first_sample_is_just_after_the_epoch_is_kept() -> None:
    # T − Δ(n − 1) = 20 ms − 19.23 ms > 0, though T < Δn: the rule gives a positive first sample
    assert pmd.sample_timestamps(20_000_000, 2, 0, 52).tolist() == [769_231, 20_000_000]


def test_decode_data_frame_refuses_multi_sample_first_frame_without_rate() -> None:
    frame = encode_delta_frame(1, 10**18, np.zeros((5, 4), dtype=np.int64), frame_type=0, reference_bits=24)
    with pytest.raises(pmd.PmdDecodeError, match="sample rate"):
        pmd.decode_data_frame(frame)
    assert len(pmd.decode_data_frame(frame, sample_rate_hz=55).timestamps_ns) == 5
