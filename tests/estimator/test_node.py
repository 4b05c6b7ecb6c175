"""The estimator service on the in-process bus: raw samples in, 10 Hz estimates with availability out."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from common import keys
from common.bus import InProcNetwork
from common.config import load_config
from common.images import encode_face_frame
from common.messages import (
    AffectEstimate,
    FaceToken,
    ImuBatch,
    PhysioFeatureVector,
    PpgBatch,
    RadarVitals,
    SensorStatus,
)
from common.runtime import start_batch
from common.time import NS_PER_S
from services.estimator.node import REPO_ROOT, Estimator, EstimatorConfig
from sim.face_render import FaceParams, render_face
from sim.signals.imu import ImuSynth, still
from sim.signals.ppg import PpgSynth

SITE = "sim"
MODEL = REPO_ROOT / "models/estimator/fusion.onnx"
pytestmark = pytest.mark.skipif(not MODEL.exists(), reason="no default fusion model: run `asa train --data sim`")


class Rig:
    def __init__(self, model_path=MODEL, sides=("left", "right"), face=True):
        self.net = InProcNetwork(SITE)
        cfg = load_config(None, EstimatorConfig, [f"model_path={str(model_path)!r}", "runtime.health_period_s=100.0"])
        self.svc = start_batch(Estimator, cfg, self.net)
        self.probe = self.net.session()
        self.estimates: list[AffectEstimate] = []
        self.physio: list[PhysioFeatureVector] = []
        self.faces: list[FaceToken] = []
        self.probe.subscribe(keys.affect(SITE, "p01"), AffectEstimate, lambda k, m: self.estimates.append(m))
        self.probe.subscribe(keys.physio_features(SITE, "p01"), PhysioFeatureVector, lambda k, m: self.physio.append(m))
        self.probe.subscribe(keys.face_token(SITE, "p01"), FaceToken, lambda k, m: self.faces.append(m))
        t0 = self.net.clock.now_ns()
        rng = np.random.default_rng(0)
        self.ppg = {s: PpgSynth(55, rng, t0_ns=t0) for s in sides}
        self.imu = {s: ImuSynth(rng, t0_ns=t0) for s in sides}
        self.face = face
        self.seq = 0

    def run(self, seconds: float, step_s: float = 0.1) -> None:
        for _ in range(round(seconds / step_s)):
            t_end = self.net.clock.now_ns() + int(step_s * NS_PER_S)
            for side, synth in self.ppg.items():
                t, counts = synth.step(t_end, hr_bpm=70.0)
                if len(t):
                    self.probe.publish(
                        keys.ppg(SITE, side),
                        PpgBatch(
                            t_ns=int(t[-1]),
                            side=side,
                            device_id=side,
                            rate_hz=55.0,
                            sample_t_ns=t.tolist(),
                            samples=counts.tolist(),
                        ),
                    )
            for side, synth in self.imu.items():
                for kind, (t, v) in synth.step(t_end, still()).items():
                    if len(t):
                        self.probe.publish(
                            keys.imu(SITE, side, kind),
                            ImuBatch(
                                t_ns=int(t[-1]),
                                side=side,
                                device_id=side,
                                sensor=kind,
                                unit="x",
                                rate_hz=52.0,
                                sample_t_ns=t.tolist(),
                                samples=v.tolist(),
                            ),
                        )
            if self.face:
                img = render_face(FaceParams(smile=0.8), rng=np.random.default_rng(self.seq))
                self.probe.publish(
                    keys.face_frame(SITE), encode_face_frame(self.net.clock.now_ns(), "face", img, self.seq)
                )
                self.seq += 1
            self.probe.publish(
                keys.radar(SITE), RadarVitals(t_ns=self.net.clock.now_ns(), device_id="r", breath_bpm=15.0)
            )
            self.net.run_until(t_end)


def test_estimates_flow_at_10_hz_with_every_modality_once_the_windows_fill():
    rig = Rig()
    rig.run(12.0)
    assert 115 <= len(rig.estimates) <= 121  # 10 Hz over 12 s
    last = rig.estimates[-1]
    assert last.available and last.model_id.startswith("fusion-")
    assert last.availability.physio and last.availability.face and last.availability.motion_left
    assert sum(last.p_states) == pytest.approx(1.0, abs=1e-5) and sum(last.r_categories) == pytest.approx(1.0, abs=1e-5)
    assert last.p_adverse == pytest.approx(sum(last.p_states[3:]), abs=1e-6)  # eq. affect-adverse
    assert abs(last.t_ns - last.source_t_ns) < NS_PER_S  # the test stamps a step's samples up to its end
    physio = rig.physio[-1]
    beats = np.array(rig.ppg[physio.side].pop_beats())
    window = beats[beats > physio.t_ns - 10 * NS_PER_S]
    truth = 60e9 / np.diff(window).mean()
    assert physio.values[physio.names.index("hr_mean_bpm")] == pytest.approx(truth, abs=2.0)
    assert rig.faces[-1].available and len(rig.faces[-1].context) == 16


def test_with_no_inputs_at_all_estimates_keep_coming_flagged_unavailable():
    rig = Rig(sides=(), face=False)
    rig.net.run_for(2.0)
    assert len(rig.estimates) >= 19
    assert all(not e.available for e in rig.estimates)
    e = rig.estimates[-1]
    assert e.p_states == pytest.approx([1 / 7] * 7) and set(e.availability.reasons) >= {"face", "physio", "motion_left"}


def test_a_polar_reported_unavailable_masks_its_side_and_the_estimate_keeps_flowing():
    rig = Rig()
    rig.run(11.0)
    status = SensorStatus(
        t_ns=rig.net.clock.now_ns(), device_id="x", kind="polar", side="left", available=False, reason="BLE link lost"
    )
    rig.probe.publish(keys.sensor_status(SITE, "x"), status)
    n = len(rig.estimates)
    rig.run(1.0)
    latest = rig.estimates[-1]
    assert len(rig.estimates) > n and latest.available
    assert not latest.availability.motion_left and latest.availability.motion_right
    assert latest.availability.reasons["motion_left"] == "BLE link lost"
    assert latest.availability.physio  # the right side's PPG still gives the physiology token


def _model_copy(tmp_path):
    """The default model and its manifest, copied where a test may replace them."""
    model = tmp_path / "fusion.onnx"
    shutil.copy(MODEL, model)
    shutil.copy(MODEL.with_suffix(".json"), model.with_suffix(".json"))
    return model


def test_the_model_is_reloaded_when_its_file_is_replaced(tmp_path):
    model = _model_copy(tmp_path)
    rig = Rig(model_path=model)
    rig.run(1.0)
    model.touch()
    import os

    st = os.stat(model)
    os.utime(model, ns=(st.st_atime_ns, st.st_mtime_ns + 10_000_000))
    rig.run(1.5)
    assert rig.svc.service.reloads == 1


def test_an_export_that_lands_the_model_before_its_manifest_is_reloaded_once_both_are_in(tmp_path):
    import hashlib
    import json

    import onnx

    model = _model_copy(tmp_path)
    rig = Rig(model_path=model)
    rig.run(1.0)
    old_id = rig.svc.service.fusion.model_id
    new = onnx.load(str(MODEL))
    new.doc_string = "retrained"  # another model file, the same graph
    onnx.save(new, str(model))  # the exporter's first file ...
    rig.run(1.5)
    assert rig.svc.service.reloads == 0 and rig.svc.service.fusion.model_id == old_id  # refused: old manifest
    manifest = json.loads(MODEL.with_suffix(".json").read_text())
    sha = hashlib.sha256(model.read_bytes()).hexdigest()
    manifest |= {"onnx_sha256": sha, "model_id": f"fusion-{sha[:12]}"}
    model.with_suffix(".json").write_text(json.dumps(manifest))  # ... and its manifest, later
    rig.run(1.5)
    assert rig.svc.service.reloads == 1 and rig.svc.service.fusion.model_id == f"fusion-{sha[:12]}"


def test_a_model_trained_on_another_face_backbone_is_refused_at_start(tmp_path):
    import json

    model = tmp_path / "fusion.onnx"
    shutil.copy(MODEL, model)
    manifest = json.loads(MODEL.with_suffix(".json").read_text())
    model.with_suffix(".json").write_text(json.dumps(manifest | {"backbone": "synthetic"}))
    with pytest.raises(ValueError, match="face backbone"):
        Rig(model_path=model)
