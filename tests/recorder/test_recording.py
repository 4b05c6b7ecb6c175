"""MCAP recording: identical messages back, Foxglove-readable schemas and image views, replay timing."""

from __future__ import annotations

import json

import numpy as np
from mcap.reader import make_reader

from common import codec, keys
from common.bus import InProcNetwork
from common.config import load_config
from common.images import encode_face_frame, encode_rgbd
from common.messages import (
    AffectEstimate,
    ArmState,
    CameraIntrinsics,
    ModalityAvailability,
    OperatorStop,
    PpgBatch,
    TaskEvent,
)
from common.runtime import start_batch
from services.recorder.node import Recorder, RecorderConfig
from services.recorder.reader import read_metadata, read_recording
from services.recorder.replay import replay_live, schedule_batch, select
from services.recorder.writer import RecordingWriter

SITE = "sim"


def _messages(t0: int):
    img = np.full((48, 64, 3), 100, np.uint8)
    intr = CameraIntrinsics(width=64, height=48, fx=60.0, fy=60.0, ppx=32.0, ppy=24.0)
    avail = ModalityAvailability(face=False, physio=True, motion_left=True, motion_right=False, reasons={"face": "x"})
    return [
        (
            keys.ppg(SITE, "left"),
            PpgBatch(
                t_ns=t0,
                side="left",
                device_id="d",
                rate_hz=55.0,
                sample_t_ns=[t0 - 1, t0],
                samples=[[1, 2, 3, 4], [5, 6, 7, 8]],
            ),
        ),
        (
            keys.arm_state(SITE, "left", "slave"),
            ArmState(
                t_ns=t0 + 1,
                pair="left",
                role="slave",
                q=[0.1] * 6,
                dq=[0.0] * 6,
                gripper_m=0.04,
                mode="manual",
                enabled=True,
            ),
        ),
        (
            keys.affect(SITE, "p01"),
            AffectEstimate(
                t_ns=t0 + 2,
                operator="p01",
                p_states=[1 / 7] * 7,
                r_categories=[1 / 3] * 3,
                p_adverse=4 / 7,
                state="neutral",
                category="neutral",
                availability=avail,
                available=True,
                model_id="m",
            ),
        ),
        (keys.face_frame(SITE), encode_face_frame(t0 + 3, "face", img)),
        (
            keys.sim_rgbd_camera(SITE, "overhead"),
            encode_rgbd(t0 + 4, "overhead", img, np.arange(48 * 64, dtype=np.uint16).reshape(48, 64), 0.001, intr),
        ),
        (keys.operator_stop(SITE), OperatorStop(t_ns=t0 + 5, source="test", reason="é ünïcode")),
    ]


def test_recorded_messages_come_back_identical_down_to_the_wire_bytes(tmp_path):
    writer = RecordingWriter(tmp_path, "rec", {"participant": "p01"})
    sent = _messages(1_700_000_000_000_000_000)
    for i, (key, msg) in enumerate(sent):
        writer.write(key, msg, log_time_ns=msg.t_ns + 10, sequence=i)
    writer.close()
    got = list(read_recording(writer.paths[0]))
    assert [(r.key, r.message) for r in got] == sent
    assert all(r.payload == codec.encode(m) for r, (_, m) in zip(got, sent, strict=True))
    assert all(r.encoding == codec.encoding_of(type(m)) for r, (_, m) in zip(got, sent, strict=True))
    assert read_metadata(writer.paths[0])["asa.session"]["participant"] == "p01"


def test_channels_carry_json_schemas_and_images_get_a_foxglove_view(tmp_path):
    writer = RecordingWriter(tmp_path, "rec", {})
    for key, msg in _messages(1_700_000_000_000_000_000):
        writer.write(key, msg, log_time_ns=msg.t_ns)
    writer.close()
    with open(writer.paths[0], "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    assert schemas["PpgBatch"].encoding == "jsonschema"
    ppg_schema = json.loads(schemas["PpgBatch"].data)
    assert ppg_schema["type"] == "object" and "samples" in ppg_schema["properties"]
    topics = {c.topic: c for c in summary.channels.values()}
    assert topics[keys.face_frame(SITE) + "/view"].message_encoding == "json"
    assert schemas["foxglove.CompressedImage"].name == "foxglove.CompressedImage"
    with open(writer.paths[0], "rb") as f:
        views = [m for _, c, m in make_reader(f).iter_messages() if c.topic.endswith("/view")]
    face_view = json.loads(views[0].data)
    assert face_view["format"] == "jpeg" and face_view["frame_id"] == "face" and face_view["timestamp"]["sec"] > 0


def test_rotation_by_size_starts_new_files_that_all_read_back(tmp_path):
    writer = RecordingWriter(tmp_path, "rot", {}, max_bytes=20_000, chunk_size=4_000)
    sent = []
    rng = np.random.default_rng(0)
    for i in range(300):
        noise = rng.bytes(100).hex()  # incompressible, so the file really grows
        msg = TaskEvent(t_ns=i, participant="p", group="C", task=1, trial=1, kind="progress", detail=noise)
        writer.write(keys.task_events(SITE), msg, log_time_ns=i)
        if i % 20 == 0:
            writer.flush()
        sent.append(msg)
    writer.close()
    assert len(writer.paths) > 1
    assert all(path.stat().st_size >= 20_000 for path in writer.paths[:-1])  # each full when the next began
    assert [r.message for r in read_recording(writer.paths)] == sent


def test_the_recorder_service_records_everything_but_the_excluded_links(tmp_path):
    net = InProcNetwork(SITE)
    cfg = load_config(
        None, RecorderConfig, [f"directory={str(tmp_path)!r}", "name='svc'", "runtime.health_period_s=100.0"]
    )
    svc = start_batch(Recorder, cfg, net)
    probe = net.session()
    sent = _messages(net.clock.now_ns())
    for key, msg in sent:
        probe.publish(key, msg)
    probe.publish_raw(keys.sim_serial(SITE, "ld6002"), "application/msgpack;SerialBytes/v1", b"\x80")
    probe.publish_raw(keys.operator_stop(SITE), "application/msgpack;OperatorStop/v1", b"\xc1garbage")
    # the simulated arms' and face camera's own links (their content is under arm/ and raw/face): not recorded
    arm, face = sent[1][1], next(m for k, m in sent if k == keys.face_frame(SITE))
    for _ in range(2):
        probe.publish(keys.sim_arm_joints(SITE, "left", "slave"), arm)
        probe.publish(keys.sim_face_camera(SITE), face)
    net.run_for(0.01)
    svc.close()
    got = [(r.key, r.message) for r in read_recording(svc.service.writer.paths[0])]
    assert got == sent  # the overhead camera's link among them: the only record of its frames
    assert svc.service.undecodable == 1 and svc.service.excluded == 5


def test_replay_keeps_the_recorded_timing_scaled_by_speed(tmp_path):
    writer = RecordingWriter(tmp_path, "timing", {})
    offsets_ms = [0, 100, 150, 400, 1000]
    for i, dt in enumerate(offsets_ms):
        msg = TaskEvent(t_ns=i, participant="p", group="C", task=1, trial=1, kind="progress")
        writer.write(keys.task_events(SITE), msg, log_time_ns=1_000_000_000_000 + dt * 1_000_000)
    writer.close()
    now = [0.0]
    sleeps = []

    def sleep(s):
        sleeps.append(s)
        now[0] += s

    class Sink:
        published = []

        def publish_raw(self, key, encoding, payload, reliable=True):
            self.published.append((now[0], key))

    sink = Sink()
    n = replay_live(sink, select(read_recording(writer.paths[0]), [], [], None), 2.0, clock=lambda: now[0], sleep=sleep)
    assert n == 5
    assert [round(t, 6) for t, _ in sink.published] == [dt / 1000 / 2.0 for dt in offsets_ms]


def test_replay_filters_keys_and_remaps_the_site_and_batch_replay_uses_log_times(tmp_path):
    writer = RecordingWriter(tmp_path, "filter", {})
    t0 = 1_800_000_000_000_000_000
    for key, msg in _messages(t0):
        writer.write(key, msg, log_time_ns=msg.t_ns)
    writer.close()
    picked = list(select(read_recording(writer.paths[0]), ["raw/**"], ["raw/face"], "lab2"))
    assert [k for k, _ in picked] == [keys.ppg("lab2", "left")]
    net = InProcNetwork(SITE)
    arrivals = []
    net.session().subscribe(keys.everything(SITE), None, lambda raw: arrivals.append((net.clock.now_ns(), raw.key)))
    net.clock.advance_to(t0 - 1)
    assert schedule_batch(net, select(read_recording(writer.paths[0]), [], [], None)) == 6
    net.run_until(t0 + 10)
    assert [t - t0 for t, _ in arrivals] == [0, 1, 2, 3, 4, 5]


def test_a_non_finite_float_is_recorded_as_null_and_comes_back_as_nan(tmp_path):
    import math

    from common.messages import ArmState, RadarVitals

    t0 = 1_700_000_000_000_000_000
    nan = float("nan")
    arm = ArmState(
        t_ns=t0, pair="left", role="master", q=[0.0] * 6, dq=[nan] * 6, gripper_m=nan, mode="teach", enabled=True
    )  # fmt: skip  (a PiPER before its first velocity and gripper frames)
    radar = RadarVitals(t_ns=t0 + 1, device_id="ld6002", breath_bpm=None, heart_bpm=70.0, phases=[0.1, nan, 0.2])
    writer = RecordingWriter(tmp_path, "rec", {})
    writer.write("asa/s/arm/left/master/state", arm, log_time_ns=t0)
    writer.write("asa/s/raw/radar", radar, log_time_ns=t0 + 1)
    writer.close()
    got = [r.message for r in read_recording(writer.paths[0])]
    assert len(got) == 2
    back_arm, back_radar = got
    assert all(math.isnan(v) for v in back_arm.dq) and math.isnan(back_arm.gripper_m) and back_arm.q == arm.q
    assert back_radar.breath_bpm is None and back_radar.heart_bpm == 70.0  # an optional None stays None
    assert back_radar.phases[0] == 0.1 and math.isnan(back_radar.phases[1])


def test_a_file_cut_anywhere_reads_back_a_prefix_of_its_messages(tmp_path):
    writer = RecordingWriter(tmp_path, "rec", {})
    sent = _messages(1_700_000_000_000_000_000)
    for i, (key, msg) in enumerate(sent):
        writer.write(key, msg, log_time_ns=msg.t_ns + 10, sequence=i)
    writer.close()
    data = writer.paths[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    for end in range(8, len(data), max(1, len(data) // 300)):  # a disk full or a copy taken mid-write
        cut.write_bytes(data[:end])
        got = [(r.key, r.message) for r in read_recording(cut)]
        assert got == sent[: len(got)]


def test_a_recorder_restarted_under_the_same_name_goes_on_after_the_files_it_left(tmp_path):
    sent = _messages(1_700_000_000_000_000_000)
    first = RecordingWriter(tmp_path, "p01", {})
    for i, (key, msg) in enumerate(sent):
        first.write(key, msg, log_time_ns=msg.t_ns + 10, sequence=i)
    first.close()  # (or killed: the file stays)
    again = RecordingWriter(tmp_path, "p01", {})
    key, msg = sent[0]
    again.write(key, msg, log_time_ns=msg.t_ns + 10)
    again.close()
    assert [p.name for p in again.paths] == ["p01-001.mcap"]
    assert [(r.key, r.message) for r in read_recording(first.paths[0])] == sent  # untouched


def test_every_recorded_file_names_the_running_services_configs_model_and_trial(tmp_path):
    from sim.stack import start_stack

    net = InProcNetwork("rec")
    recorder = [f"directory={str(tmp_path)!r}", "name='s'", "max_bytes=200000", "exclude=['sim/**', 'raw/rgbd/**']"]
    sim = ["tasks=[1]", "trials_per_task=1", "camera_hz=2.0", "face_hz=2.0"]
    stack = start_stack(net, overrides={"sim": sim, "recorder": recorder}, with_recorder=True)
    try:
        net.run_for(12.0)
    finally:
        stack.close()
    files = sorted(tmp_path.glob("s-*.mcap"))
    assert len(files) >= 3  # rotated by size
    estimator_cfg = stack.services["estimator"].service.config
    metas = [read_metadata(path) for path in files]
    first = next(i for i, m in enumerate(metas) if "asa.service:estimator" in m)  # its first health report
    assert first < len(files) - 1
    for meta in metas[first:]:  # that file and every one rotated after it
        assert meta["asa.trial:1:1"]["task"] == "1"
        est = meta["asa.service:estimator"]
        assert est["model_id"].startswith("fusion-") and est["config_sha256"] == _sha(estimator_cfg)
        assert {"asa.service:sim", "asa.service:arm_controller", "asa.service:coordinator"} <= set(meta)


def _sha(cfg) -> str:
    import hashlib

    import msgspec

    return hashlib.sha256(msgspec.json.encode(cfg)).hexdigest()[:16]
