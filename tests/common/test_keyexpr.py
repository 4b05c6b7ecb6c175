import zenoh
from hypothesis import given
from hypothesis import strategies as st

from common.bus.keyexpr import intersects

chunk = st.sampled_from(["a", "b", "c", "*", "**"])
expr = st.lists(chunk, min_size=1, max_size=5).map("/".join)


def _canon(e: str) -> str:
    # zenoh refuses non-canonical forms such as "**/**" or "**/*": canonize like zenoh does
    return str(zenoh.KeyExpr.autocanonize(e))


@given(expr, expr)
def test_in_process_matching_agrees_with_zenoh(a, b):
    a, b = _canon(a), _canon(b)
    assert intersects(a, b) == zenoh.KeyExpr(a).intersects(zenoh.KeyExpr(b))


def test_double_star_matches_zero_or_more_chunks():
    assert intersects("asa/s/**", "asa/s")
    assert intersects("asa/s/**", "asa/s/raw/ppg/left")
    assert intersects("asa/*/raw/**", "asa/s/raw/imu/left/acc")
    assert not intersects("asa/*/raw", "asa/s/raw/ppg")
