"""Neutral-state calibration on the simulator: a participant with a high resting HR and low HRV, at rest, is
read as adverse by the population model; after the baseline reaches the estimator, the same rest reads as rest."""

import numpy as np

from common import keys
from common.bus import Mode
from common.messages import AffectEstimate
from services.estimator.baseline import baseline_summary
from services.session.baseline import BaselineRecording, send_baseline
from sim.study import start_participant

SETTLE_S = 12.0  # the physiology window refills after the rest begins


def test_high_resting_hr_is_not_read_as_stress_after_calibration():
    ps = start_participant("P03", "A", 1, [1], 1, baseline_s=200.0, traits={"base_hr_bpm": 95.0, "hrv_scale": 0.5})
    ps.run.baseline.close()  # this test records its own baseline
    net = ps.network
    bus = net.session()
    estimates: list[AffectEstimate] = []
    bus.subscribe(keys.affect(net.site, "P03"), AffectEstimate, lambda k, m: estimates.append(m), mode=Mode.FIFO,
                  capacity=4096)  # fmt: skip
    recording = BaselineRecording(bus, net.site, "P03")
    t0 = net.clock.now_ns()
    recording.begin(t0)
    net.run_for(40.0)
    baseline = recording.result(net.clock.now_ns())
    assert baseline_summary(baseline)["resting_hr_bpm"] > 90
    send_baseline(bus, net.site, baseline)
    net.run_for(40.0)
    ps.stack.close()

    def at_rest(lo: float, hi: float) -> list[AffectEstimate]:
        return [e for e in estimates if lo <= (e.t_ns - t0) / 1e9 < hi]

    before, after = at_rest(SETTLE_S, 40.0), at_rest(40.0 + SETTLE_S, 80.0)
    assert {e.normalized for e in before} == {False} and {e.normalized for e in after} == {True}
    adverse_before = np.mean([e.category == "adverse" for e in before])
    adverse_after = np.mean([e.category == "adverse" for e in after])
    assert adverse_before > 0.3  # the uncalibrated model mistakes this person's rest for stress
    assert adverse_after < 0.15 and np.mean([e.p_adverse for e in after]) < np.mean([e.p_adverse for e in before]) / 2
