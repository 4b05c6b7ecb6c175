"""Sensor checks before the baseline, fed real messages on the in-process bus; each failure says what to do."""

import numpy as np

from common import keys
from common.bus import InProcNetwork
from common.messages import ArmState, FaceToken, PpgBatch, RadarVitals
from services.session.checks import SensorChecks

T0 = 1_700_000_000_000_000_000
SITE = "sim"


def _feed(net, *, ppg_hz=55.0, pulse=True, radar_m=0.9, face=True, gap_rad=0.0, sides=("left", "right")):
    bus = net.session()
    checks = SensorChecks(net.session(), SITE, "p1")
    checks.begin(T0)
    rng = np.random.default_rng(0)
    for i in range(5):  # 5 s, one batch per second
        t = T0 + (i + 1) * 1_000_000_000
        n = round(ppg_hz)
        times = [t - 1_000_000_000 + round(k * 1e9 / ppg_hz) for k in range(n)]
        green = 200_000 + (3000 * np.sin(2 * np.pi * 1.2 * np.arange(n) / ppg_hz) if pulse else 0) + rng.normal(0, 5, n)
        samples = [[int(g), int(g), int(g), 1000] for g in green]
        for side in sides:
            bus.publish(keys.ppg(SITE, side), PpgBatch(t_ns=t, side=side, device_id="v", rate_hz=ppg_hz,
                                                       sample_t_ns=times, samples=samples))  # fmt: skip
        bus.publish(keys.radar(SITE), RadarVitals(t_ns=t, device_id="r", breath_bpm=14.0, distance_m=radar_m))
        for k in range(10):
            bus.publish(keys.face_token(SITE, "p1"), FaceToken(t_ns=t + k, backbone="b", available=face))
        for pair in ("left", "right"):
            for role, q in (("master", gap_rad), ("slave", 0.0)):
                bus.publish(keys.arm_state(SITE, pair, role), ArmState(t_ns=t, pair=pair, role=role, q=[q] * 6,
                                                                        dq=[0.0] * 6, gripper_m=0.0, mode="teach",
                                                                        enabled=True))  # fmt: skip
        net.run_until(t)
    return {r.name: r for r in checks.results(T0 + 5_000_000_000)}


def test_everything_in_order_passes():
    results = _feed(InProcNetwork(SITE))
    assert all(r.ok for r in results.values()), [r.message for r in results.values() if not r.ok]
    assert set(results) == {"polar:left", "polar:right", "radar", "face", "arms:left", "arms:right"}


def test_a_slow_band_a_missing_band_and_a_band_off_the_skin_are_each_named():
    slow = _feed(InProcNetwork(SITE), ppg_hz=20.0, sides=("left",))
    assert not slow["polar:left"].ok and "20 Hz, expected 55 Hz" in slow["polar:left"].message
    assert not slow["polar:right"].ok and "no PPG at all" in slow["polar:right"].message
    off = _feed(InProcNetwork(SITE), pulse=False)
    assert not off["polar:left"].ok and "no skin contact" in off["polar:left"].message


def test_radar_range_face_and_arm_alignment_failures_say_what_to_do():
    bad = _feed(InProcNetwork(SITE), radar_m=2.3, face=False, gap_rad=0.4)
    assert not bad["radar"].ok and "2.30 m" in bad["radar"].message and "move the chair" in bad["radar"].message
    assert not bad["face"].ok and "look at the camera" in bad["face"].message
    assert not bad["arms:left"].ok and "0.40 rad" in bad["arms:left"].message
