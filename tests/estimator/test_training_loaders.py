"""Loaders for DAiSEE labels and clip embeddings, EmoWear-format CSVs and the study layout; face-heads training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.labels import AFFECT_STATES
from services.estimator.face.heads import FaceHeadWeights
from services.estimator.motion import MOTION_FEATURE_NAMES
from services.estimator.physio import PHYSIO_FEATURE_NAMES
from services.estimator.training.emowear import QUADRANTS, load_emowear_csv
from services.estimator.training.face_heads import (
    face_heads_accuracy,
    load_daisee_labels,
    load_face_clips,
    synthetic_face_clips,
    train_face_heads,
)
from services.estimator.training.study import load_study

DAISEE = (
    "ClipID,Boredom,Engagement,Confusion,Frustration \n"  # DAiSEE's header really ends in a space
    "1100011002.avi,0,2,0,0\n"
    "1100011003.avi,1,3,2,1\n"
    "\n"
    "5000441001.avi,3,0,1,2\n"
)


def test_daisee_labels_strip_padded_headers_and_the_avi_suffix(tmp_path: Path) -> None:
    path = tmp_path / "TrainLabels.csv"
    path.write_text(DAISEE)
    labels = load_daisee_labels(path)
    assert sorted(labels) == ["1100011002", "1100011003", "5000441001"]
    # heads order: engagement, frustration, confusion
    assert labels["1100011003"].tolist() == [3, 1, 2]
    assert labels["5000441001"].tolist() == [0, 2, 1]


def test_daisee_labels_refuse_levels_outside_zero_to_three(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("ClipID, Boredom, Engagement, Confusion, Frustration\n1.avi,0,4,0,0\n")
    with pytest.raises(ValueError, match=r"bad.csv:2: levels must lie in 0–3"):
        load_daisee_labels(path)


def test_face_clips_come_from_npz_embeddings_and_clips_without_one_are_reported(tmp_path: Path) -> None:
    labels = {"a": np.array([1, 2, 3]), "b": np.array([0, 0, 0])}
    np.savez(tmp_path / "a.npz", embedding=np.ones((5, 8), np.float32), happiness=np.full(5, 0.5, np.float32))
    clips, absent = load_face_clips(labels, tmp_path)
    assert [c.clip_id for c in clips] == ["a"] and absent == ["b"]
    assert clips[0].embedding.shape == (5, 8) and clips[0].levels.tolist() == [1, 2, 3]


def test_trained_face_heads_predict_levels_better_than_untrained_heads() -> None:
    rng = np.random.default_rng(0)
    train, held = synthetic_face_clips(160, 16, rng), synthetic_face_clips(60, 16, rng)
    weights = train_face_heads(train, seed=0, epochs=25)
    trained = face_heads_accuracy(weights, held)
    untrained = face_heads_accuracy(FaceHeadWeights.untrained(16), held)
    assert np.mean(list(trained.values())) > np.mean(list(untrained.values())) + 0.2
    assert all(np.all(np.diff(row) <= 0) for row in weights.b_ord)  # CORAL thresholds stay ordered


def test_emowear_csv_gives_quadrants_and_masks_empty_cells(tmp_path: Path) -> None:
    names = list(PHYSIO_FEATURE_NAMES)
    header = ["participant", "sequence", "valence", "arousal", *names, "extra"]
    rows = [
        ["P1", "s1", "2", "8", *["1.5"] * 16, "x"],
        ["P1", "s2", "7", "3", "", *["2"] * 15, "x"],
        ["P2", "s1", "9", "9", "nan", *["3"] * 15, "x"],
        ["P2", "s2", "5", "5", *["4"] * 16, "x"],
    ]
    path = tmp_path / "emowear.csv"
    path.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")
    data = load_emowear_csv(path)
    assert [QUADRANTS[q] for q in data.quadrant] == ["LVHA", "HVLA", "HVHA", "LVLA"]
    assert data.physio_mask[:, 0].tolist() == [True, False, False, True]
    assert data.physio[1, 0] == 0.0 and data.physio[0, 0] == 1.5
    assert data.participant.tolist() == ["P1", "P1", "P2", "P2"]


def test_emowear_csv_names_missing_columns_and_bad_ratings(tmp_path: Path) -> None:
    path = tmp_path / "short.csv"
    path.write_text("participant,valence,arousal,hr_mean_bpm\nP1,5,5,70\n")
    with pytest.raises(ValueError, match="lacks columns.*rmssd_ms"):
        load_emowear_csv(path)
    header = ",".join(["participant", "valence", "arousal", *PHYSIO_FEATURE_NAMES])
    path.write_text(header + "\nP1,0," + "5," + ",".join(["1"] * 16) + "\n")
    with pytest.raises(ValueError, match="valence ratings must lie in 1–9"):
        load_emowear_csv(path)


def write_study(directory: Path) -> None:
    n = 8
    rng = np.random.default_rng(0)
    directory.mkdir()
    np.savez(
        directory / "windows.npz",
        participant=np.array(["P01"] * 6 + ["P02"] * 2),
        group=np.array(["C"] * 8),
        task=np.array([1] * 8),
        trial=np.array([1, 1, 1, 1, 2, 2, 1, 1]),
        t_s=np.array([10.0, 12.0, 14.0, 30.0, 10.0, 11.0, 5.0, 50.0]),
        face=rng.normal(size=(n, 144)).astype(np.float32),
        face_available=np.ones(n, bool),
        physio=rng.normal(size=(n, 16)).astype(np.float32),
        physio_mask=np.ones((n, 16), bool),
        motion=rng.normal(size=(n, 2, len(MOTION_FEATURE_NAMES))).astype(np.float32),
        motion_mask=np.ones((n, 2, len(MOTION_FEATURE_NAMES)), bool),
        physio_names=np.array(PHYSIO_FEATURE_NAMES),
        motion_names=np.array(MOTION_FEATURE_NAMES),
        backbone=np.array("fer-mini-xception"),
    )
    (directory / "annotations.csv").write_text(
        "participant,group,task,trial,t_s,state,flag\n"
        "P01,C,1,1,11.0,Frustrated,error\n"
        "P01,C,1,1,14.5,focused,check_in\n"
        "P01,C,1,2,40.0,sad,check_in\n"
        "P02,C,1,1,6.0,happy,state_shift\n"
    )


def test_study_windows_take_the_nearest_annotation_of_their_trial_within_three_seconds(tmp_path: Path) -> None:
    write_study(tmp_path / "study")
    ds = load_study(tmp_path / "study")
    # P01 trial 1: 10 s and 12 s → frustrated (11 s); 14 s → focused (14.5 s); 30 s unmatched.
    # P01 trial 2 has no annotation near its windows; P02: 5 s → happy, 50 s unmatched.
    assert [AFFECT_STATES[s] for s in ds.state] == ["frustrated", "frustrated", "focused", "happy"]
    assert ds.participant.tolist() == ["P01", "P01", "P01", "P02"]
    assert ds.trial.tolist() == ["C/1/1"] * 4
    assert ds.episode[0] == ds.episode[1] != ds.episode[2]
    assert "4 of 8 windows" in ds.description and "3 of 4 annotations" in ds.description
    assert ds.backbone == "fer-mini-xception" and ds.physio_names == PHYSIO_FEATURE_NAMES


def test_study_annotations_with_an_unknown_state_are_refused(tmp_path: Path) -> None:
    write_study(tmp_path / "study")
    path = tmp_path / "study" / "annotations.csv"
    path.write_text(path.read_text() + "P01,C,1,1,20.0,bored,check_in\n")
    with pytest.raises(ValueError, match=r"annotations.csv:6: unknown state 'bored'"):
        load_study(tmp_path / "study")
