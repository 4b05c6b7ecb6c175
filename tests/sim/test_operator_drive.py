"""The operator's physiological and facial drive: stress on the heart, lags, artefacts, expressiveness, mismatch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from common.labels import AFFECT_STATES
from sim.face_render import FaceParams, render_face
from sim.operator.config import load_operator_config
from sim.operator.face import FaceDriver, expression
from sim.operator.physiology import PhysioDriver, target_drive
from sim.operator.traits import OperatorTraits
from sim.signals.ppg import PpgSynth

CONFIG = load_operator_config()
PHYSIO, FACE = CONFIG.physiology, CONFIG.face
OPERATOR = OperatorTraits("P01", 68.0, 1.0, 14.0, 0.01, 1.0, 1.0, 1.0, 1.0, 0.1)


def test_stress_raises_heart_rate_and_breathing_and_lowers_hrv_scale_and_perfusion():
    calm, stressed = (target_drive(s, OPERATOR, PHYSIO) for s in ("neutral", "stressed"))
    assert stressed.hr_bpm > calm.hr_bpm + 8
    assert stressed.hrv_scale < 0.7 * calm.hrv_scale
    assert stressed.breath_bpm > calm.breath_bpm
    assert stressed.perfusion < calm.perfusion
    assert stressed.tremor > calm.tremor


def test_neutral_drive_is_the_operators_own_baseline():
    d = target_drive("neutral", OPERATOR, PHYSIO)
    assert (d.hr_bpm, d.hrv_scale, d.breath_bpm, d.perfusion, d.tremor, d.artefact) == (68.0, 1.0, 14.0, 0.01, 1.0, 0.0)


def test_reactivity_scales_the_state_effect():
    mild = dataclasses.replace(OPERATOR, reactivity=0.5)
    strong = dataclasses.replace(OPERATOR, reactivity=1.5)
    rise = {k: target_drive("frustrated", t, PHYSIO).hr_bpm - 68.0 for k, t in (("mild", mild), ("strong", strong))}
    assert rise["strong"] == pytest.approx(3 * rise["mild"])


def test_fatigue_raises_tremor_and_arm_speed_raises_motion_artefacts():
    rested, tired = (target_drive("focused", OPERATOR, PHYSIO, fatigue=f) for f in (0.0, 1.0))
    assert tired.tremor > rested.tremor
    still, moving = (target_drive("focused", OPERATOR, PHYSIO, joint_speed=v) for v in (0.0, 1.0))
    assert moving.artefact > still.artefact + 0.3


def test_each_forearm_shakes_with_its_own_arm():
    one = target_drive("focused", OPERATOR, PHYSIO, joint_speed=(1.0, 0.0))
    left, right = one.artefact_sides
    assert left == pytest.approx(right + PHYSIO.artefact_per_speed) and right == pytest.approx(0.0)
    assert one.artefact == pytest.approx((left + right) / 2)
    driver = PhysioDriver(OPERATOR, PHYSIO)
    for _ in range(100):
        d = driver.step(0.1, "focused", joint_speed=(0.0, 1.0))
    assert d.artefact_sides[1] == pytest.approx(PHYSIO.artefact_per_speed, rel=1e-3) and d.artefact_sides[0] < 1e-9
    lagged = PhysioDriver(OPERATOR, PHYSIO).step(0.1, "focused", joint_speed=(0.0, 1.0))
    assert 0.0 < lagged.artefact_sides[1] < 0.5 * PHYSIO.artefact_per_speed  # motion artefacts lag like the rest
    before = driver.drive
    with pytest.raises(ValueError, match="joint speed"):
        driver.step(0.1, "focused", joint_speed=(float("nan"), 0.0))
    assert driver.drive == before  # a refused step moves nothing


def test_heart_rate_follows_a_state_change_with_a_lag_not_a_jump():
    driver = PhysioDriver(OPERATOR, PHYSIO)
    goal = target_drive("stressed", OPERATOR, PHYSIO).hr_bpm
    first = driver.step(0.1, "stressed").hr_bpm
    assert 68.0 < first < 68.0 + 0.1 * (goal - 68.0)
    for _ in range(600):
        settled = driver.step(0.1, "stressed")
    assert settled.hr_bpm == pytest.approx(goal, rel=0.01)


def test_heart_rate_wander_is_seeded_and_small():
    runs = []
    for _ in range(2):
        driver = PhysioDriver(OPERATOR, PHYSIO, np.random.default_rng(3))
        runs.append([driver.step(0.1, "neutral").hr_bpm for _ in range(3000)])
    assert runs[0] == runs[1]
    assert 0.3 < np.std(runs[0]) < 4.0


def test_drive_is_accepted_by_the_ppg_generator():
    driver = PhysioDriver(OPERATOR, PHYSIO, np.random.default_rng(1))
    synth = PpgSynth(55.0, np.random.default_rng(2))
    for k in range(1, 31):
        d = driver.step(0.1, "stressed", fatigue=0.5, joint_speed=0.4)
        t_ns, counts = synth.step(k * 100_000_000, d.hr_bpm, d.hrv_scale, d.artefact, breath_bpm=d.breath_bpm)
    assert len(t_ns) > 0 and counts.shape[1] == 4


@pytest.mark.parametrize("state", AFFECT_STATES)
def test_an_inexpressive_operator_shows_every_state_as_the_neutral_face(state):
    poker = dataclasses.replace(OPERATOR, expressiveness=0.0, smile_when_confused=True, frown_when_focused=True)
    assert expression(state, poker, FACE) == expression("neutral", poker, FACE)
    assert expression("neutral", poker, FACE) == FaceParams(eye_open=FACE.neutral_eye_open)
    seqs = []
    for s in (state, "neutral"):
        driver = FaceDriver(poker, FACE, np.random.default_rng(5))
        seqs.append([driver.step(1 / 30, s) for _ in range(90)])
    assert seqs[0] == seqs[1]


def test_expressive_faces_follow_the_state():
    happy, frustrated, sad, fatigued, neutral = (
        expression(s, OPERATOR, FACE) for s in ("happy", "frustrated", "sad", "fatigued", "neutral")
    )
    assert happy.smile > 0.5 > neutral.smile
    assert frustrated.brow_inner < -0.5 and frustrated.brow_lower > 0.3
    assert sad.smile < 0 and sad.brow_inner > 0.5
    assert fatigued.eye_open < neutral.eye_open - 0.2


def test_mismatch_traits_smile_while_confused_and_frown_while_focused():
    odd = dataclasses.replace(OPERATOR, smile_when_confused=True, frown_when_focused=True)
    assert expression("frustrated", odd, FACE).smile > 0.3 > expression("frustrated", OPERATOR, FACE).smile
    assert expression("focused", odd, FACE).brow_inner < -0.5 < expression("focused", OPERATOR, FACE).brow_inner


def test_fatigued_operators_blink_more_than_focused_ones_and_faces_stay_in_range():
    def blinks(state: str) -> tuple[int, list[FaceParams]]:
        driver = FaceDriver(OPERATOR, FACE, np.random.default_rng(8))
        frames = [driver.step(1 / 30, state) for _ in range(30 * 120)]
        closed = np.array([f.eye_open < 0.05 for f in frames])
        return int(np.sum(closed[1:] & ~closed[:-1])), frames

    n_fatigued, frames = blinks("fatigued")
    n_focused, _ = blinks("focused")
    assert n_fatigued > 1.5 * n_focused > 0
    for f in frames[::50]:
        assert -1 <= f.smile <= 1 and 0 <= f.eye_open <= 1 and -1 <= f.gaze_x <= 1 and -1 <= f.gaze_y <= 1


def test_face_params_render():
    driver = FaceDriver(OPERATOR, FACE, np.random.default_rng(0))
    frame = render_face(driver.step(1 / 30, "happy"), size=(320, 240))
    assert frame.shape == (240, 320, 3)
