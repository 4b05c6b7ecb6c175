"""Exported fusion model: ONNX/torch parity, the manifest, and the ONNX Runtime `FusionModel`."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES
from services.estimator.fusion.contract import INPUTS, OUTPUTS, manifest_path
from services.estimator.fusion.model import FusionDims, FusionNet, FusionProbabilities
from services.estimator.fusion.runtime import FusionModel
from services.estimator.motion import MOTION_FEATURE_NAMES
from services.estimator.physio import PHYSIO_FEATURE_NAMES
from services.estimator.training import export as export_module
from services.estimator.training.export import export_onnx, random_inputs
from services.estimator.training.train import TrainConfig, TrainedModel

FACE_DIM = 144


def untrained_model(seed: int = 0) -> TrainedModel:
    torch.manual_seed(seed)
    net = FusionNet(FusionDims(FACE_DIM, len(PHYSIO_FEATURE_NAMES), len(MOTION_FEATURE_NAMES))).eval()
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for scale in (net.face_scale, net.physio_scale, net.motion_scale):
            scale.mean.copy_(torch.randn(scale.mean.shape, generator=g) * 20)
            scale.std.copy_(torch.rand(scale.std.shape, generator=g) * 10 + 0.1)
    return TrainedModel(
        net, TrainConfig(), PHYSIO_FEATURE_NAMES, MOTION_FEATURE_NAMES, "synthetic", "untrained test model"
    )


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[TrainedModel, Path, dict]:
    model = untrained_model()
    path = tmp_path_factory.mktemp("fusion") / "fusion.onnx"
    return model, path, export_onnx(model, path)


def torch_outputs(net: FusionNet, inputs: tuple[torch.Tensor, ...]) -> list[np.ndarray]:
    with torch.no_grad():
        return [o.numpy() for o in FusionProbabilities(net)(*inputs)]


def every_availability_pattern(net: FusionNet) -> tuple[torch.Tensor, ...]:
    """One row per non-empty combination of (a_face, a_physio, a_motion_left, a_motion_right), masked inputs."""
    patterns = [p for p in itertools.product((0.0, 1.0), repeat=4) if any(p)]
    inputs = list(random_inputs(net, len(patterns), seed=5))
    for j, column in enumerate(torch.tensor(patterns).T):
        inputs[7 + j] = column
    return tuple(inputs)


def test_onnx_matches_torch_on_random_and_masked_inputs(exported: tuple[TrainedModel, Path, dict]) -> None:
    model, path, _ = exported
    session = FusionModel.load(path).session
    for inputs in (random_inputs(model.net, 256, seed=3), every_availability_pattern(model.net)):
        got = session.run(list(OUTPUTS), {n: x.numpy() for n, x in zip(INPUTS, inputs, strict=True)})
        for g, w in zip(got, torch_outputs(model.net, inputs), strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-5)


def test_predict_matches_torch_for_one_window_with_garbage_under_masks(
    exported: tuple[TrainedModel, Path, dict],
) -> None:
    model, path, _ = exported
    runtime = FusionModel.load(path)
    rng = np.random.default_rng(0)
    face = rng.normal(size=FACE_DIM).astype(np.float32)
    physio_mask = rng.random(16) > 0.3
    physio = np.where(physio_mask, rng.normal(size=16) * 30, np.nan).astype(np.float32)
    left = (rng.normal(size=22).astype(np.float32), rng.random(22) > 0.2)
    out = runtime.predict(face, (physio, physio_mask), left, None)

    clean = np.where(physio_mask, physio, 0.0)
    inputs = [face, clean, physio_mask, left[0] * left[1], left[1], np.zeros(22), np.zeros(22), 1.0, 1.0, 1.0, 0.0]
    batch = tuple(torch.tensor(np.asarray(x, np.float32)).reshape(1, *np.shape(x)) for x in inputs)
    want = torch_outputs(model.net, batch)
    assert out.available and out.tokens == {"face": True, "physio": True, "motion": True}
    np.testing.assert_allclose(out.p_states, want[0][0], atol=1e-5)
    np.testing.assert_allclose(out.r_categories, want[1][0], atol=1e-5)
    np.testing.assert_allclose(out.attention, want[2][0], atol=1e-5)


def test_every_modality_missing_gives_an_unavailable_uniform_estimate(exported) -> None:
    runtime = FusionModel.load(exported[1])
    empty_physio = (np.zeros(16, np.float32), np.zeros(16, bool))  # given but nothing observed: absent
    out = runtime.predict(None, empty_physio, None, None)
    assert not out.available and out.attention is None
    np.testing.assert_allclose(out.p_states, np.full(7, 1 / 7))
    np.testing.assert_allclose(out.r_categories, np.full(3, 1 / 3))
    assert np.isfinite(out.p_states).all() and np.isfinite(out.r_categories).all()


def test_a_window_after_an_unavailable_one_is_not_contaminated_by_reused_buffers(exported) -> None:
    runtime = FusionModel.load(exported[1])
    rng = np.random.default_rng(1)
    physio = (rng.normal(size=16).astype(np.float32) * 10, np.ones(16, bool))
    first = runtime.predict(rng.normal(size=FACE_DIM), physio, None, None)
    runtime.predict(None, None, (np.full(22, 1e3, np.float32), np.ones(22, bool)), None)
    again = runtime.predict(None, physio, None, None)
    fresh = FusionModel.load(exported[1]).predict(None, physio, None, None)
    np.testing.assert_array_equal(again.p_states, fresh.p_states)
    assert not np.allclose(first.p_states, again.p_states)


def test_predict_refuses_bad_input_with_the_field_named(exported) -> None:
    runtime = FusionModel.load(exported[1])
    with pytest.raises(ValueError, match="physio: values and mask must both be"):
        runtime.predict(None, (np.zeros(15), np.ones(15, bool)), None, None)
    with pytest.raises(ValueError, match=r"motion_left: observed features at \[3\]"):
        values = np.zeros(22, np.float32)
        values[3] = np.inf
        runtime.predict(None, None, (values, np.ones(22, bool)), None)
    with pytest.raises(ValueError, match="face token must be"):
        runtime.predict(np.zeros(FACE_DIM + 1), None, None, None)


def test_manifest_describes_the_graph_and_its_training(exported) -> None:
    _, path, manifest = exported
    on_disk = json.loads(manifest_path(path).read_text())
    assert on_disk == manifest
    for key in ("model_id", "onnx_sha256", "created", "torch_version", "opset", "exporter", "metrics", "training"):
        assert key in manifest
    assert [i["name"] for i in manifest["inputs"]] == list(INPUTS)
    assert [o["name"] for o in manifest["outputs"]] == list(OUTPUTS)
    assert manifest["physio_feature_names"] == list(PHYSIO_FEATURE_NAMES)
    assert manifest["motion_feature_names"] == list(MOTION_FEATURE_NAMES)
    assert manifest["token_dims"] == {"face": FACE_DIM, "physio": 16, "motion": len(MOTION_FEATURE_NAMES)}
    assert manifest["states"] == list(AFFECT_STATES) and manifest["categories"] == list(AFFECT_CATEGORIES)
    assert manifest["backbone"] == "synthetic" and manifest["training"]["data"] == "untrained test model"
    assert manifest["exporter"] == "dynamo" and manifest["parity_max_abs"] <= 1e-5


def test_load_refuses_a_model_for_other_features_or_a_changed_file(exported, tmp_path: Path) -> None:
    _, path, _ = exported
    with pytest.raises(ValueError, match="physio feature names"):
        FusionModel.load(path, physio_names=tuple(reversed(PHYSIO_FEATURE_NAMES)))
    with pytest.raises(ValueError, match="face token width"):
        FusionModel.load(path, face_dim=1296)
    FusionModel.load(path, physio_names=PHYSIO_FEATURE_NAMES, motion_names=MOTION_FEATURE_NAMES, face_dim=FACE_DIM)
    copy = tmp_path / "fusion.onnx"
    copy.write_bytes(path.read_bytes() + b"\0")
    manifest_path(copy).write_text(manifest_path(path).read_text())
    with pytest.raises(ValueError, match="onnx sha256"):
        FusionModel.load(copy)


def test_runtime_runs_without_importing_torch(exported) -> None:
    code = (
        "import sys, numpy as np\n"
        "from services.estimator.fusion.runtime import FusionModel\n"
        f"m = FusionModel.load({str(exported[1])!r})\n"
        f"out = m.predict(np.zeros({FACE_DIM}), None, None, None)\n"
        "assert out.available\n"
        "print(sorted(k for k in ('torch', 'onnx', 'onnxscript') if k in sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_export_falls_back_to_the_legacy_exporter(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    real_export = torch.onnx.export

    def no_dynamo(*args, **kwargs):
        if kwargs.get("dynamo", True):
            raise RuntimeError("dynamo unavailable")
        return real_export(*args, **kwargs)

    monkeypatch.setattr(export_module.torch.onnx, "export", no_dynamo)
    with pytest.warns(UserWarning, match="using dynamo=False"):
        manifest = export_onnx(untrained_model(seed=4), tmp_path / "legacy.onnx")
    assert manifest["exporter"] == "torchscript" and manifest["parity_max_abs"] <= 1e-5
    assert FusionModel.load(tmp_path / "legacy.onnx").predict(np.zeros(FACE_DIM), None, None, None).available
