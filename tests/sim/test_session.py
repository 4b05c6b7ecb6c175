"""The simulated session: the hardware messages it emits decode with the production decoders; seeded."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from common.images import decode_face_frame, decode_rgbd
from common.messages import ArmState, BleNotification, FaceFrame, JointCommand, RgbdFrame, SerialBytes, TaskEvent
from common.time import NS_PER_S, OffsetEstimator
from services.estimator.face import FaceEncoder
from services.sensor_hub.polar.protocol import PMD_DATA_UUID, StreamKind
from services.sensor_hub.polar.streams import PmdStreamDecoder
from services.sensor_hub.radar.ld6002 import Ld6002Parser
from sim.session import SessionPlan, SimSession, planned_traits

T0 = 1_700_000_000_000_000_000


def _run(plan: SessionPlan, seconds: float, relay: bool = True) -> tuple[SimSession, list]:
    s = SimSession(plan, T0)
    out = []
    t = T0
    while t < T0 + seconds * NS_PER_S:
        t += 10_000_000
        if relay:  # the arm controller's relay, without the bus
            for pair in ("left", "right"):
                m = s.world.masters[pair]
                s.on_joint_command(
                    "slave", JointCommand(t_ns=t, pair=pair, role="slave", q=list(m.q), gripper_m=m.gripper_m)
                )
        out += s.step(t)
    return s, out


def test_the_session_emits_every_device_stream_and_task_events():
    _s, out = _run(SessionPlan(site="t", tasks=(1,), trials_per_task=1), 20.0)
    kinds = {type(m).__name__ for _, m in out}
    assert {"ArmState", "BleNotification", "SerialBytes", "FaceFrame", "RgbdFrame", "TaskEvent"} <= kinds
    events = [m for _, m in out if isinstance(m, TaskEvent)]
    assert events[0].kind == "start" and events[0].task == 1 and events[1].kind == "subgoal"
    assert any(e.kind == "progress" for e in events), "the operator grasps the first block within 20 s"
    states = [m for k, m in out if isinstance(m, ArmState) and k.endswith("/left/master/joints")]
    assert len(states) == 2000 and states[-1].role == "master"


def test_streams_keep_their_rates_when_the_step_does_not_divide_their_period():
    # 100 Hz steps: a 15 Hz camera's period (66.7 ms) and a 6 Hz face camera's (166.7 ms) fall between steps
    plan = SessionPlan(site="t", tasks=(1,), trials_per_task=1, camera_hz=15.0, face_hz=6.0)
    _s, out = _run(plan, 4.0)
    frames = [m for _, m in out if isinstance(m, RgbdFrame)]
    faces = [m for _, m in out if isinstance(m, FaceFrame)]
    assert len(frames) == 60 and len(faces) == 24
    gaps_ms = {round((b.t_ns - a.t_ns) / 1e6) for a, b in itertools.pairwise(frames)}
    assert gaps_ms == {60, 70}  # each frame at the first step at or after its due time k/15 s


def test_pmd_frames_decode_with_the_sensor_hubs_decoder_at_the_verity_rates():
    from services.sensor_hub.devices import SIM_PMD_FACTORS

    _, out = _run(SessionPlan(site="t", tasks=(1,), trials_per_task=1), 6.0)
    decoder = PmdStreamDecoder(OffsetEstimator())
    rates = {"ppg": 55.0, "acc": 52.0, "gyro": 52.0, "mag": 50.0}
    for kind in StreamKind:
        decoder.configure(kind, factor=SIM_PMD_FACTORS[kind.value], sample_rate_hz=rates[kind.value])
    counts: dict[str, int] = {}
    acc = []
    for _key, m in out:
        if isinstance(m, BleNotification) and m.device_id == "sim-polar-left" and m.characteristic == PMD_DATA_UUID:
            batch = decoder.decode(m.data, m.t_ns)
            counts[batch.kind.value] = counts.get(batch.kind.value, 0) + len(batch.samples)
            if batch.kind.value == "acc":
                acc.append(batch.samples)
    for kind, rate in rates.items():
        assert abs(counts[kind] / 6.0 - rate) < 0.15 * rate, (kind, counts[kind])
    assert abs(np.linalg.norm(np.concatenate(acc), axis=1).mean() - 1000.0) < 150.0  # gravity, in mG


def test_radar_bytes_parse_and_face_and_rgbd_frames_decode():
    _, out = _run(SessionPlan(site="t", tasks=(1,), trials_per_task=1), 5.0)
    parser = Ld6002Parser()
    readings = [r for _, m in out if isinstance(m, SerialBytes) for r in parser.feed(m.data)]
    assert {r.kind for r in readings} >= {"breath_rate", "heart_rate"} and parser.checksum_failures == 0
    face = next(m for _, m in out if isinstance(m, FaceFrame))
    assert FaceEncoder.default().observe(decode_face_frame(face)) is not None  # the Haar cascade finds it
    color, depth = decode_rgbd(next(m for _, m in out if isinstance(m, RgbdFrame)))
    assert color.shape == (480, 640, 3) and depth.dtype == np.uint16 and (depth > 0).all()


def test_the_same_seed_gives_identical_bytes_and_another_seed_does_not():
    def digest(seed: int) -> list[bytes]:
        _, out = _run(SessionPlan(site="t", seed=seed, tasks=(1,), trials_per_task=1, camera_hz=2.0), 3.0)
        return [m.data for _, m in out if isinstance(m, BleNotification)]

    assert digest(3) == digest(3)
    assert digest(3) != digest(4)


def test_the_planned_traits_are_the_ones_the_session_draws():
    for participant, group, fixed in (("P01", "A", {}), ("P02", "B", {}), ("P17", "C", {"skill": 0.35})):
        plan = SessionPlan(site="t", participant=participant, group=group, seed=3, traits=fixed)
        assert planned_traits(plan) == SimSession(plan, T0).traits
    a, b = (planned_traits(SessionPlan(site="t", participant=p, group="A", seed=3)) for p in ("P01", "P04"))
    assert a.skill != b.skill


def test_a_ble_disconnect_fault_silences_that_side_only():
    plan = SessionPlan(site="t", tasks=(1,), trials_per_task=1, faults=[(2.0, 4.0, "polar-left", "disconnect")])
    _, out = _run(plan, 5.0, relay=False)
    left = [m.t_ns for _, m in out if isinstance(m, BleNotification) and m.device_id == "sim-polar-left"]
    right = [m.t_ns for _, m in out if isinstance(m, BleNotification) and m.device_id == "sim-polar-right"]
    in_fault = lambda ts: [t for t in ts if T0 + 2.3 * NS_PER_S < t < T0 + 3.9 * NS_PER_S]  # noqa: E731
    assert in_fault(left) == [] and len(in_fault(right)) > 10


def test_a_face_lost_fault_keeps_the_camera_streaming_frames_with_nobody_in_them():
    import cv2

    from services.estimator.face.tracking import HAAR_FRONTAL

    plan = SessionPlan(site="t", tasks=(1,), trials_per_task=1, faults=[(1.0, 3.0, "face", "lost")])
    _, out = _run(plan, 4.0, relay=False)
    frames = [m for _, m in out if isinstance(m, FaceFrame)]
    assert len(frames) == round(4.0 * plan.face_hz)  # no gap in the stream
    cascade = cv2.CascadeClassifier(HAAR_FRONTAL)

    def faces(frame: FaceFrame) -> int:
        gray = cv2.cvtColor(decode_face_frame(frame), cv2.COLOR_RGB2GRAY)
        return len(cascade.detectMultiScale(gray, 1.1, 5, minSize=(48, 48)))

    during = [f for f in frames if T0 + 1.2 * NS_PER_S < f.t_ns < T0 + 2.9 * NS_PER_S]
    outside = [f for f in frames if f.t_ns < T0 + 0.9 * NS_PER_S or f.t_ns > T0 + 3.1 * NS_PER_S]
    assert during and all(faces(f) == 0 for f in during)
    assert outside and all(faces(f) == 1 for f in outside)


def test_a_scripted_state_drives_the_operator_face_and_heart_rate():
    plan = SessionPlan(site="t", tasks=(1,), trials_per_task=1, scripted_states=[(0.0, 30.0, "stressed")])
    s, _ = _run(plan, 15.0, relay=False)
    calm, _ = _run(
        SessionPlan(site="t", tasks=(1,), trials_per_task=1, scripted_states=[(0.0, 30.0, "focused")]),
        15.0,
        relay=False,
    )
    assert s.state == "stressed"
    assert s.drive.hr_bpm > calm.drive.hr_bpm + 3.0  # stress: HR up


def _decoded(out, side: str) -> dict[str, list]:
    from services.sensor_hub.devices import SIM_PMD_FACTORS

    decoder = PmdStreamDecoder(OffsetEstimator())
    rates = {"ppg": 55.0, "acc": 52.0, "gyro": 52.0, "mag": 50.0}
    for kind in StreamKind:
        decoder.configure(kind, factor=SIM_PMD_FACTORS[kind.value], sample_rate_hz=rates[kind.value])
    streams: dict[str, list] = {k: [] for k in rates}
    for _key, m in out:
        if isinstance(m, BleNotification) and m.device_id == f"sim-polar-{side}" and m.characteristic == PMD_DATA_UUID:
            batch = decoder.decode(m.data, m.t_ns)
            streams[batch.kind.value].append((batch.host_timestamps_ns, batch.samples))
    return streams


def test_ppg_beat_rate_measured_by_neurokit_matches_the_operators_heart_rate():
    import neurokit2 as nk

    s = SimSession(SessionPlan(site="t", tasks=(1,), trials_per_task=1, camera_hz=1.0, face_hz=1.0), T0)
    out, hr = [], []
    t = T0
    while t < T0 + 40 * NS_PER_S:
        t += 10_000_000
        out += s.step(t)
        if s.drive is not None and t > T0 + 10 * NS_PER_S:
            hr.append(s.drive.hr_bpm)
    ppg = _decoded(out, "left")["ppg"]
    ts = np.concatenate([a for a, _ in ppg])
    x = np.concatenate([b for _, b in ppg])[:, :3].mean(axis=1)
    keep = ts > T0 + 10 * NS_PER_S
    signal = -(x[keep] - x[keep].mean())  # counts are received light: a beat is a dip
    up = nk.signal_resample(signal, sampling_rate=55, desired_sampling_rate=550)
    peaks = nk.ppg_findpeaks(nk.ppg_clean(up, sampling_rate=550), sampling_rate=550)["PPG_Peaks"]
    measured = 60.0 / np.median(np.diff(peaks) / 550)
    assert abs(measured - np.mean(hr)) < 2.0, (measured, np.mean(hr))


def test_forearm_gyro_follows_the_master_arm_and_acc_reads_gravity_at_rest():
    _s, out = _run(SessionPlan(site="t", tasks=(1,), trials_per_task=1, camera_hz=1.0, face_hz=1.0), 20.0)
    gyro = _decoded(out, "left")["gyro"]
    t = np.concatenate([a for a, _ in gyro])
    g = np.linalg.norm(np.concatenate([b for _, b in gyro]), axis=1)
    states = [
        (m.t_ns, np.linalg.norm(m.dq)) for k, m in out if isinstance(m, ArmState) and k.endswith("/left/master/joints")
    ]
    st, speed = np.array([a for a, _ in states]), np.array([b for _, b in states])
    at = np.interp(t, st, speed)  # the master's joint speed at each gyro sample
    fast, slow = at > np.percentile(at, 75), at < np.percentile(at, 25)
    # the forearm turns when the master does (at rest the gyro reads tremor, noise and bias: ~2 deg/s)
    assert np.median(g[fast]) > 1.3 * np.median(g[slow])
    acc = _decoded(out, "left")["acc"]
    a = np.linalg.norm(np.concatenate([b for _, b in acc]), axis=1)
    assert abs(np.median(a) - 1000.0) < 100.0


def _trial_events(task: int, seed: int, max_s: float) -> list[TaskEvent]:
    plan = SessionPlan(site="t", tasks=(task,), trials_per_task=1, seed=seed, camera_hz=0.1, face_hz=0.1)
    s = SimSession(plan, T0)
    events: list[TaskEvent] = []
    t = T0
    while not s.done and t < T0 + max_s * NS_PER_S:
        t += 20_000_000
        for pair in ("left", "right"):
            m = s.world.masters[pair]
            s.on_joint_command(
                "slave", JointCommand(t_ns=t, pair=pair, role="slave", q=list(m.q), gripper_m=m.gripper_m)
            )
        events += [m for _, m in s.step(t) if isinstance(m, TaskEvent)]
    return events


def test_task_3_the_left_pair_offers_the_lifted_tube_and_the_right_pair_puts_the_block_in_it():
    # seeds whose layouts put the tube's opening beyond the right slave's reach where the tube lay, so the
    # block goes in only once the left hand holds it out towards the centre line
    for seed in (1, 2):
        events = _trial_events(3, seed, 185.0)
        end = events[-1]
        assert end.kind == "end" and end.success, f"seed {seed}: {[(e.kind, e.detail) for e in events]}"
        achieved = [e for e in events if e.kind == "progress" and e.detail == "achieved"]
        assert [e.pair for e in achieved][-1] == "right" and end.progress == 1.0


def test_a_master_moved_before_the_relay_engaged_is_brought_back_to_its_slave_when_the_pair_is_aligning():
    from common.messages import ControlMode

    s = SimSession(SessionPlan(site="t", tasks=(1,), trials_per_task=1, camera_hz=0.1, face_hz=0.1), T0)
    t = T0

    def run(seconds: float) -> None:
        nonlocal t
        end = t + int(seconds * NS_PER_S)
        while t < end:
            t += 20_000_000
            s.step(t)  # nothing relays: the slaves stay where they are

    run(4.0)
    gap = float(np.max(np.abs(s.world.masters["right"].q - s.world.slaves["right"].q)))
    assert gap > 0.5, "the hand took the master to its rest pose while the slave stayed home"
    s.on_control_mode(ControlMode(t_ns=t, pair="right", mode="aligning", reason="master–slave gap"))
    run(4.0)
    assert float(np.max(np.abs(s.world.masters["right"].q - s.world.slaves["right"].q))) < 0.1
    assert float(np.max(np.abs(s.world.masters["left"].q - s.world.slaves["left"].q))) > 0.5  # not asked: left as is


def test_task_3_tube_is_held_where_the_other_slave_reaches_above_its_middle():
    # P18 of seed 1's study: the tube lies far out on the left; lifted only towards the centre line, its opening
    # was in the right slave's reach but not its middle, where perception sees it and an assist goes
    plan = SessionPlan(
        site="t", participant="P18", group="C", seed=1, tasks=(3,), trials_per_task=1, camera_hz=0, face_hz=0
    )
    s = SimSession(plan, T0)
    t = T0

    def step() -> list[TaskEvent]:
        nonlocal t
        t += 20_000_000
        for pair in ("left", "right"):
            m = s.world.masters[pair]
            cmd = JointCommand(t_ns=t, pair=pair, role="slave", q=list(m.q), gripper_m=m.gripper_m)
            s.on_joint_command("slave", cmd)
        return [m for _, m in s.step(t) if isinstance(m, TaskEvent)]

    while not any(e.subgoal.startswith("lift") and e.detail == "achieved" for e in step()):
        assert t < T0 + 120 * NS_PER_S, "the tube was never lifted"
    for _ in range(750):  # the lift counts on the way up; 15 s later the hand holds the tube where it offers it
        step()
    tube = s.trial.objects["test_tube"]
    assert tube.holder == "left"
    above = s.world.to_base("right", tube.base + np.array([0.0, 0.0, tube.height + s.op_cfg.hands.offer_clearance_m]))
    assert s.world.kinematics.ik_top_down(above, np.asarray(s.world.config.home_q, float)) is not None


def test_the_masters_never_jump_at_the_session_start_or_between_trials():
    """The hands begin where the masters are (home) and, after a trial, where that trial left them: the
    planner's clock restarts with each trial, so a stale plan would snap a master back in one step."""
    plan = SessionPlan(site="t", participant="P03", group="A", seed=1, tasks=(1,), trials_per_task=2,
                       camera_hz=0.0, face_hz=0.0, signal_hz=0.0, rest_s=1.0)  # fmt: skip
    s = SimSession(plan, T0)
    t, dt_ns = T0, 20_000_000
    prev = {p: s.world.masters[p].q.copy() for p in ("left", "right")}
    worst = 0.0
    while not s.done and t < T0 + 600 * NS_PER_S:
        t += dt_ns
        for pair in ("left", "right"):
            m = s.world.masters[pair]
            s.on_joint_command("slave", JointCommand(t_ns=t, pair=pair, role="slave", q=m.q.tolist(),
                                                     gripper_m=m.gripper_m))  # fmt: skip
        s.step(t)
        for pair in ("left", "right"):
            worst = max(worst, float(np.max(np.abs(s.world.masters[pair].q - prev[pair]))))
            prev[pair] = s.world.masters[pair].q.copy()
    assert s.trials_run == 2
    assert worst < 0.05  # rad per 20 ms (2.5 rad/s): a hand's quick move; the jumps were 1.0–1.4 rad


def test_a_stage_lost_to_a_drop_is_an_error_to_the_operator_not_a_success():
    from sim.tasks.records import TaskRecord

    plan = SessionPlan(site="t", lead_in_s=0.0, camera_hz=0.0, face_hz=0.0, signal_hz=0.0, arm_state_hz=0.0)
    s = SimSession(plan, T0)
    s.step(T0 + 10_000_000)  # the first trial starts
    drop = [
        TaskRecord(1.0, "error", 0.0, object_name="red_block", pair="left", error="drop", detail="dropped"),
        TaskRecord(1.0, "progress", 0.0, subgoal="grasp red_block", pair="left", detail="undone"),
    ]
    s._records(drop)
    assert s.affect._arousal["error"] > 0.0 and s.affect._arousal["success"] == 0.0
    s._records([TaskRecord(2.0, "progress", 1 / 6, subgoal="grasp red_block", pair="left", detail="achieved")])
    assert s.affect._arousal["success"] > 0.0


def test_a_plan_with_an_unknown_fault_or_no_trials_is_refused_by_name():
    with pytest.raises(ValueError, match="'disconect' on 'polar-left' is not one"):
        SessionPlan(site="t", faults=[(1.0, 2.0, "polar-left", "disconect")])
    with pytest.raises(ValueError, match="'disconnect' on 'polar_left' is not one"):
        SessionPlan(site="t", faults=[(1.0, 2.0, "polar_left", "disconnect")])
    with pytest.raises(ValueError, match="trials_per_task must be >= 1"):
        SessionPlan(site="t", trials_per_task=0)
    with pytest.raises(ValueError, match="ppg_rate_hz must be one of"):
        SessionPlan(site="t", ppg_rate_hz=100.0)


def test_the_ppg_runs_at_the_135_hz_option_and_hr_goes_on_through_a_ppg_fault():
    plan = SessionPlan(site="t", tasks=(1,), trials_per_task=1, ppg_rate_hz=135.0,
                       faults=[(1.0, 4.0, "polar-left", "clipping")])  # fmt: skip
    _, out = _run(plan, 5.0, relay=False)
    decoder = PmdStreamDecoder(OffsetEstimator())
    decoder.configure(StreamKind.PPG, factor=1.0, sample_rate_hz=135.0)
    notes = [m for _, m in out if isinstance(m, BleNotification) and m.device_id == "sim-polar-left"]
    ppg = [decoder.decode(m.data, m.t_ns) for m in notes if m.characteristic == PMD_DATA_UUID and m.data[0] == 1]
    t = np.concatenate([b.host_timestamps_ns for b in ppg])
    assert np.median(np.diff(t)) == pytest.approx(NS_PER_S / 135.0, rel=0.01)
    hr = [m.t_ns for m in notes if m.characteristic != PMD_DATA_UUID]
    assert len([t for t in hr if T0 + 1.5 * NS_PER_S < t < T0 + 3.9 * NS_PER_S]) >= 2  # during the fault too


def test_the_forearm_whose_arm_moves_gets_the_motion_artefacts():
    s = SimSession(SessionPlan(site="t", tasks=(1,), trials_per_task=1, camera_hz=0.1, face_hz=0.1), T0)
    speed = {"left": [], "right": []}
    artefact = {"left": [], "right": []}
    t = T0
    while t < T0 + 30 * NS_PER_S:
        t += 10_000_000
        for pair in ("left", "right"):
            m = s.world.masters[pair]
            s.on_joint_command(
                "slave", JointCommand(t_ns=t, pair=pair, role="slave", q=list(m.q), gripper_m=m.gripper_m)
            )
        s.step(t)
        for i, side in enumerate(("left", "right")):
            speed[side].append(float(np.linalg.norm(s.world.masters[side].dq)))
            artefact[side].append(s.drive.artefact_sides[i] if s.drive is not None else 0.0)
    # the difference between the forearms' artefacts follows the difference between their arms' speeds
    dv = np.subtract(speed["left"], speed["right"])
    da = np.subtract(artefact["left"], artefact["right"])
    assert np.std(dv) > 0.05 and np.corrcoef(dv, da)[0, 1] > 0.6
