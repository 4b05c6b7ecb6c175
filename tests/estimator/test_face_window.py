"""The causal face window: what it pools at time t and when the token is available."""

import numpy as np
import pytest

from services.estimator.face import FaceHeads, FaceHeadWeights, FaceObservation, FaceWindow

S = 1_000_000_000
D = 8


def _obs(value: float, happiness: float = 0.5) -> FaceObservation:
    return FaceObservation((0, 0, 10, 10), np.full(D, value, np.float32), {"happy": happiness}, happiness)


@pytest.fixture
def heads() -> FaceHeads:
    return FaceHeads(FaceHeadWeights.untrained(D, attention_dim=4, seed=0))


def test_empty_window_gives_an_unavailable_zero_token(heads: FaceHeads) -> None:
    token = FaceWindow(heads).token(5 * S)
    assert not token.available and token.frames == 0
    assert token.vector.shape == (D + 16,) and not token.vector.any()


def test_token_pools_only_frames_inside_the_horizon_and_not_after_t(heads: FaceHeads) -> None:
    window = FaceWindow(heads, horizon_s=2.0, stale_after_s=1.0)
    for t, v in ((0.0, 1.0), (1.0, 2.0), (2.5, 3.0), (3.4, 4.0)):
        window.push(round(t * S), _obs(v, happiness=v / 4))
    token = window.token(round(2.6 * S))  # sees the frames at 1.0 s and 2.5 s only
    expected, _ = heads.token(np.stack([np.full(D, 2.0), np.full(D, 3.0)]), np.array([0.5, 0.75]))
    assert token.available and token.frames == 2
    np.testing.assert_allclose(token.vector, expected, rtol=1e-6)


def test_stale_window_is_unavailable(heads: FaceHeads) -> None:
    window = FaceWindow(heads, horizon_s=2.0, stale_after_s=0.5)
    window.push(0, _obs(1.0))
    assert window.token(round(0.4 * S)).available
    assert not window.token(round(0.6 * S)).available


def test_window_is_bounded_dropping_the_oldest(heads: FaceHeads) -> None:
    window = FaceWindow(heads, horizon_s=10.0, max_frames=5)
    for i in range(12):
        window.push(i * S // 10, _obs(float(i)))
    assert len(window) == 5
    assert window.token(11 * S // 10).frames == 5


def test_old_frames_leave_the_window_as_time_advances(heads: FaceHeads) -> None:
    window = FaceWindow(heads, horizon_s=1.0)
    window.push(0, _obs(1.0))
    window.push(2 * S, _obs(2.0))
    assert window.token(2 * S).frames == 1
    assert len(window) == 1


def test_time_going_backwards_restarts_the_window(heads: FaceHeads) -> None:
    window = FaceWindow(heads)
    window.push(10 * S, _obs(1.0))
    window.push(3 * S, _obs(2.0))
    assert len(window) == 1
    assert window.token(3 * S).frames == 1


def test_embedding_of_the_wrong_width_is_refused(heads: FaceHeads) -> None:
    bad = FaceObservation((0, 0, 1, 1), np.zeros(D + 1, np.float32), {}, 0.0)
    with pytest.raises(ValueError, match=r"heads take \(8,\)"):
        FaceWindow(heads).push(0, bad)
