"""HSEmotion support, on a tiny ONNX graph with the same contract (conv → global pool → flatten → Gemm)."""

from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from models.face.hsemotion_surgery import add_embedding_output, main
from services.estimator.face.backbone import HSEMOTION_LABELS, IMAGENET_MEAN, IMAGENET_STD, HSEmotionBackbone

SIZE, FEATURES = 16, 6
RNG = np.random.default_rng(0)
CONV_W = RNG.normal(size=(FEATURES, 3, 3, 3)).astype(np.float32)
GEMM_W = RNG.normal(size=(len(HSEMOTION_LABELS), FEATURES)).astype(np.float32)
GEMM_B = RNG.normal(size=len(HSEMOTION_LABELS)).astype(np.float32)


def _tiny_hsemotion(outputs: int = len(HSEMOTION_LABELS)) -> onnx.ModelProto:
    nodes = [
        helper.make_node("Conv", ["input", "conv_w"], ["conv"], pads=[1, 1, 1, 1]),
        helper.make_node("Relu", ["conv"], ["relu"]),
        helper.make_node("GlobalAveragePool", ["relu"], ["pool"]),
        helper.make_node("Flatten", ["pool"], ["features"]),
        helper.make_node("Gemm", ["features", "fc_w", "fc_b"], ["logits"], transB=1),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny_hsemotion",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["N", 3, SIZE, SIZE])],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["N", outputs])],
        [
            numpy_helper.from_array(a, n)
            for a, n in ((CONV_W, "conv_w"), (_gemm_w(outputs), "fc_w"), (_gemm_b(outputs), "fc_b"))
        ],
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])


def _gemm_w(outputs: int) -> np.ndarray:
    """The emotion rows, then (a multi-task model's) valence and arousal rows."""
    extra = np.full((max(0, outputs - len(GEMM_W)), FEATURES), 5.0, np.float32)
    return np.vstack([GEMM_W, extra])[:outputs]


def _gemm_b(outputs: int) -> np.ndarray:
    return np.concatenate([GEMM_B, np.full(max(0, outputs - len(GEMM_B)), 9.0, np.float32)])[:outputs]


def _features(x: np.ndarray) -> np.ndarray:
    """conv (pad 1) → relu → global mean, in numpy."""
    padded = np.pad(x, ((0, 0), (0, 0), (1, 1), (1, 1)))
    windows = np.lib.stride_tricks.sliding_window_view(padded, (3, 3), axis=(2, 3))
    conv = np.einsum("ncHWij,ocij->noHW", windows, CONV_W)
    return np.maximum(conv, 0).mean(axis=(2, 3))


def test_surgery_exposes_the_gemm_input_as_the_embedding() -> None:
    model = add_embedding_output(_tiny_hsemotion())
    assert [o.name for o in model.graph.output] == ["logits", "embedding"]
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    x = RNG.normal(size=(2, 3, SIZE, SIZE)).astype(np.float32)
    logits, embedding = session.run(["logits", "embedding"], {"input": x})
    np.testing.assert_allclose(embedding, _features(x), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(logits, embedding @ GEMM_W.T + GEMM_B, rtol=1e-5, atol=1e-5)
    assert model.graph.output[1].type.tensor_type.shape.dim[1].dim_value == FEATURES


def test_surgery_is_idempotent_and_leaves_the_input_model_alone() -> None:
    original = _tiny_hsemotion()
    once = add_embedding_output(original)
    assert len(original.graph.output) == 1
    assert len(add_embedding_output(once).graph.output) == 2


def test_surgery_refuses_a_graph_without_gemm() -> None:
    model = _tiny_hsemotion()
    del model.graph.node[-1]
    with pytest.raises(ValueError, match="no Gemm node"):
        add_embedding_output(model)


def test_surgery_cli_writes_the_modified_model(tmp_path: Path) -> None:
    source, dest = tmp_path / "enet.onnx", tmp_path / "enet.embed.onnx"
    onnx.save(_tiny_hsemotion(), str(source))
    assert main([str(source), str(dest)]) == 0
    assert "embedding" in [o.name for o in onnx.load(str(dest)).graph.output]


def test_hsemotion_backbone_preprocesses_imagenet_style_and_softmaxes_logits(tmp_path: Path) -> None:
    path = tmp_path / "enet_b0_8_best_afew.onnx"
    onnx.save(_tiny_hsemotion(), str(path))
    backbone = HSEmotionBackbone(path)
    assert backbone.input_size == SIZE and backbone.embedding_dim == FEATURES and backbone.color == "rgb"
    crop = RNG.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)
    out = backbone.infer(crop)
    x = ((crop / 255.0 - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1)[None].astype(np.float32)
    features = _features(x)[0]
    logits = features @ GEMM_W.T + GEMM_B
    probs = np.exp(logits - logits.max()) / np.exp(logits - logits.max()).sum()
    np.testing.assert_allclose(out.embedding, features, rtol=1e-4, atol=1e-5)
    assert list(out.emotions) == list(HSEMOTION_LABELS)
    np.testing.assert_allclose(list(out.emotions.values()), probs, rtol=1e-4, atol=1e-6)
    assert out.happiness == out.emotions["Happiness"]


def test_missing_hsemotion_file_says_where_to_get_it(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="EmotiEffLib"):
        HSEmotionBackbone(tmp_path / "enet_b0_8_best_afew.onnx")


def test_a_valence_arousal_multi_task_model_gives_its_first_eight_outputs_as_the_emotions(tmp_path: Path) -> None:
    plain, mtl = tmp_path / "enet_b0_8_best_afew.onnx", tmp_path / "enet_b0_8_va_mtl.onnx"
    onnx.save(_tiny_hsemotion(), str(plain))
    onnx.save(_tiny_hsemotion(len(HSEMOTION_LABELS) + 2), str(mtl))  # + valence, arousal (large logits)
    crop = RNG.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)
    a, b = HSEmotionBackbone(plain).infer(crop), HSEmotionBackbone(mtl).infer(crop)
    assert list(b.emotions) == list(HSEMOTION_LABELS)
    np.testing.assert_allclose(list(b.emotions.values()), list(a.emotions.values()), rtol=1e-5)
    onnx.save(_tiny_hsemotion(5), str(tmp_path / "other.onnx"))
    with pytest.raises(ValueError, match="5 outputs"):
        HSEmotionBackbone(tmp_path / "other.onnx")


def test_the_estimator_serves_the_hsemotion_backbone_it_is_configured_with(tmp_path: Path) -> None:
    from common.bus import InProcNetwork
    from common.config import load_config
    from common.runtime import start_batch
    from services.estimator.node import Estimator, EstimatorConfig

    path = tmp_path / "enet_b0_8_best_afew.onnx"
    onnx.save(_tiny_hsemotion(), str(path))
    cfg = load_config(None, EstimatorConfig, [f"face_backbone={str(path)!r}"])
    # the default fusion model was trained on the fer backbone's tokens: refused, by name
    with pytest.raises(ValueError, match="face backbone is FerMiniXception, expected HSEmotionBackbone"):
        start_batch(Estimator, cfg, InProcNetwork("t"))
