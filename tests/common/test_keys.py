import pytest

from common import keys
from common.bus.keyexpr import intersects


def test_keys_are_built_under_the_site_root():
    assert keys.ppg("lab1", "left") == "asa/lab1/raw/ppg/left"
    assert keys.joint_command("lab1", "right", "slave") == "asa/lab1/arm/right/slave/command"
    assert keys.liveliness("lab1", "estimator") == "asa/lab1/health/estimator"
    assert keys.object_target("lab1", "red_block", "left") == "asa/lab1/perception/target/red_block/left"


def test_raw_samples_all_live_under_raw_for_access_control():
    site = "s"
    for key in (keys.ppg(site, "left"), keys.imu(site, "right", "acc"), keys.radar(site), keys.face_frame(site)):
        assert intersects(keys.raw_all(site), key)
    assert not intersects(keys.raw_all(site), keys.affect(site, "p1"))


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "x y", "$foo", "a?b"])
def test_invalid_segments_are_refused_with_the_segment_named(bad):
    with pytest.raises(ValueError, match="invalid side"):
        keys.ppg("s", bad)


def test_wildcard_segment_is_allowed_for_subscriptions():
    assert keys.arm_state("s", "*", "*") == "asa/s/arm/*/*/state"


def test_key_table_covers_every_publisher_row():
    rows = keys.key_table("lab")
    assert all(k.startswith("asa/lab/") for k, _, _ in rows)
    assert len({k for k, _, _ in rows}) == len(rows)
