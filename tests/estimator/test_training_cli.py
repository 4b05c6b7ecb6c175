"""`asa train` / `asa export` / `asa train-face-heads` argument handling and outputs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from services.estimator.face.heads import FaceHeadWeights
from services.estimator.fusion.contract import manifest_path
from services.estimator.fusion.runtime import FusionModel
from services.estimator.training.cli import EXPORT, FACE_HEADS, TRAIN, Subcommand
from services.estimator.training.face_heads import synthetic_face_clips


def parse(command: Subcommand, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    return parser.parse_args(argv)


def test_train_on_sim_writes_a_checkpoint_and_a_loadable_model_then_export_reexports_it(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "estimator"
    args = parse(TRAIN, ["--data", "sim", "--out", str(out), "--seed", "1", "--epochs", "1", "--participants", "4"])
    assert TRAIN.run(args) == 0
    assert "held-out participants" in capsys.readouterr().out
    manifest = json.loads(manifest_path(out / "fusion.onnx").read_text())
    assert manifest["training"]["physio_pretraining"].startswith("synthetic EmoWear")
    assert manifest["training"]["config"]["seed"] == 1
    FusionModel.load(out / "fusion.onnx")

    again = tmp_path / "again.onnx"
    assert EXPORT.run(parse(EXPORT, [str(out / "fusion.pt"), "--out", str(again)])) == 0
    reexported = json.loads(manifest_path(again).read_text())
    assert reexported["metrics"] == manifest["metrics"] and reexported["training"] == manifest["training"]
    assert FusionModel.load(again).predict(np.zeros(manifest["token_dims"]["face"]), None, None, None).available


def test_train_reports_a_missing_study_directory_without_a_traceback(tmp_path: Path, capsys) -> None:
    args = parse(TRAIN, ["--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")])
    assert TRAIN.run(args) == 2
    assert "asa train:" in capsys.readouterr().err


def test_export_refuses_a_file_that_is_not_a_checkpoint(tmp_path: Path, capsys) -> None:
    bogus = tmp_path / "bogus.pt"
    bogus.write_bytes(b"not a checkpoint")
    assert EXPORT.run(parse(EXPORT, [str(bogus), "--out", str(tmp_path / "x.onnx")])) == 2
    assert "asa export:" in capsys.readouterr().err


def test_train_face_heads_writes_weights_the_runtime_heads_load(tmp_path: Path) -> None:
    clips = synthetic_face_clips(12, 8, np.random.default_rng(0))
    (tmp_path / "emb").mkdir()
    lines = ["ClipID,Boredom,Engagement,Confusion,Frustration "]
    for c in clips:
        np.savez(tmp_path / "emb" / f"{c.clip_id}.npz", embedding=c.embedding, happiness=c.happiness)
        engagement, frustration, confusion = c.levels
        lines.append(f"{c.clip_id}.avi,0,{engagement},{confusion},{frustration}")
    (tmp_path / "labels.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "heads.npz"
    argv = [str(tmp_path / "labels.csv"), "--embeddings", str(tmp_path / "emb"), "--out", str(out), "--epochs", "2"]
    assert FACE_HEADS.run(parse(FACE_HEADS, argv)) == 0
    assert FaceHeadWeights.load(out, embedding_dim=8).embedding_dim == 8


def test_train_and_baselines_refuse_a_data_directory_that_is_not_a_study(tmp_path, capsys):
    from services.cli import main as asa

    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "annotations.csv").write_text("participant,group,task,trial,t_s,state\n")
    cases = {
        tmp_path / "nothing": "not a directory (a training study is what asa sim study writes)",
        tmp_path / "half": "missing windows.npz",
    }
    for data, message in cases.items():
        train = ["train", "--data", str(data), "--out", str(tmp_path / "model")]
        for argv in (train, ["baselines", "--data", str(data)]):
            assert asa(argv) == 2
            err = capsys.readouterr().err
            assert f"{data}: {message}" in err and "Traceback" not in err
    assert not (tmp_path / "model").exists()
