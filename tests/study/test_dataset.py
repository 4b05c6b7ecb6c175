"""Study dataset loading and writing: round trips, and bad rows refused with the file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from services.study.dataset import StudyDataset, load_dataset, write_dataset
from services.study.synthetic import synthetic_study
from services.study.tables import DEFAULT_METHOD, DatasetError, Predictions
from tests.study.builders import prediction, study

P_HEAD = "participant,group,task,trial,t_s," + ",".join(
    [f"p_{s}" for s in ("neutral", "focused", "happy", "fatigued", "frustrated", "stressed", "sad")]
    + ["r_neutral", "r_productive", "r_adverse"]
)
P_ROW = "P1,A,1,1,{t},0.1,0.6,0.1,0.05,0.05,0.05,0.05,0.1,0.7,0.2"

FILES = {
    "participants.csv": "participant,group\nP1,A\nP2,B\n",
    "trials.csv": "participant,group,task,trial,duration_s,completion\nP1,A,1,1,100,1\nP2,B,1,1,90.5,0.5\n",
    "annotations.csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,3.5,neutral\nP1,A,1,1,50,focused\n",
    "predictions.csv": f"{P_HEAD}\n{P_ROW.format(t=3.0)}\n{P_ROW.format(t=4.0)}\n",
    "surveys.csv": "participant,group,task,item,score\nP1,A,1,mental_workload,7\nP2,B,1,satisfaction,10\n",
}


def _write(root: Path, **changes: str) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for name, text in {**FILES, **{k.replace("_csv", ".csv"): v for k, v in changes.items()}}.items():
        if text is not None:
            (root / name).write_text(text)
    return root


def _refused(root: Path, message: str) -> None:
    with pytest.raises(DatasetError) as err:
        load_dataset(root)
    assert message in str(err.value), str(err.value)


def test_a_valid_dataset_loads_typed_columns(tmp_path):
    ds = load_dataset(_write(tmp_path))
    assert ds.trials.duration_s.tolist() == [100.0, 90.5]
    assert ds.annotations.state.tolist() == ["neutral", "focused"]
    assert ds.annotations.task.dtype == np.int64
    assert ds.predictions.p.shape == (2, 7) and ds.predictions.r.shape == (2, 3)
    assert ds.predictions.methods() == (DEFAULT_METHOD,)  # no method column
    assert ds.surveys.score.tolist() == [7.0, 10.0]
    assert ds.annotation_trial.tolist() == [0, 0]


def test_write_then_load_gives_the_same_tables(tmp_path):
    ds = synthetic_study(3, np.random.default_rng(4), annotations_per_trial=8, prediction_hz=2.0)
    write_dataset(tmp_path, ds)
    back = load_dataset(tmp_path)
    for name in ("participants", "trials", "annotations", "predictions", "surveys"):
        a, b = getattr(ds, name), getattr(back, name)
        for col in a.COLUMNS:
            np.testing.assert_array_equal(getattr(a, col.name), getattr(b, col.name), err_msg=f"{name}.{col.name}")


def test_names_that_need_quoting_survive_a_round_trip(tmp_path):
    key = ('P"1, x', "A", 1, 1)
    ds = study([(*key, 10.0)], [(*key, 1.0, "happy")], [prediction(key, 1.0, {"happy": 1.0}, method="a,b")])
    write_dataset(tmp_path, ds)
    back = load_dataset(tmp_path)
    assert back.annotations.participant.tolist() == ['P"1, x']
    assert back.predictions.method.tolist() == ["a,b"]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,3,neutral\nP1,A,1,1,4,angry\n"},
            "annotations.csv line 3: state 'angry' is not one of neutral, focused, happy, fatigued, frustrated, "
            "stressed, sad",
        ),
        (
            {"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,3,Focused\n"},
            "line 2: state 'Focused'",
        ),
        (
            {"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,-2,focused\nP1,A,1,1,nan,happy\n"},
            "line 3: t_s nan is not a finite number",
        ),
        ({"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,nan,focused\n"}, "t_s nan is not a fin"),
        ({"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,abc,focused\n"}, "line 2: t_s 'abc' is"),
        (
            {"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1.5,1,3,focused\n"},
            "task '1.5' is not an ",
        ),
        (
            {"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,3,focused\nP1,A,2,1,3,focused\n"},
            "annotations.csv line 3: no trials.csv row for participant P1, group A, task 2, trial 1",
        ),
        (
            {"annotations_csv": "participant,group,task,t_s,state\nP1,A,1,3,focused\n"},
            "line 1: missing column(s) trial",
        ),
        (
            {"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,3,focused\n\nP1,A,1,1,3\n"},
            "annotations.csv line 4: 5 fields, the header has 6",
        ),
        (
            {"annotations_csv": "participant,group,task,trial,t_s,state\nP1,A,1,1,3,focused\n\nP1,A,1,1,3,sleepy\n"},
            "annotations.csv line 4: state 'sleepy'",  # the blank line is counted
        ),
        (
            {"trials_csv": "participant,group,task,trial,duration_s,completion\nP1,D,1,1,100,1\n"},
            "group 'D' is not one",
        ),
        ({"trials_csv": "participant,group,task,trial,duration_s,completion\nP1,A,1,1,0,1\n"}, "duration_s 0.0 is not"),
        (
            {"trials_csv": "participant,group,task,trial,duration_s,completion\nP1,A,1,1,9,1.2\n"},
            "completion 1.2 is out",
        ),
        (
            {"trials_csv": "participant,group,task,trial,duration_s,completion\nP1,A,1,1,100,1\nP1,A,1,1,80,1\n"},
            "trials.csv line 3: duplicate trial (participant P1, task 1, trial 1) (also at trials.csv line 2)",
        ),
        (
            {"trials_csv": "participant,group,task,trial,duration_s,completion\nP1,A,1,1,100,1\nP9,A,1,1,80,1\n"},
            "trials.csv line 3: participant 'P9' is not in participants.csv",
        ),
        (
            {"trials_csv": "participant,group,task,trial,duration_s,completion\nP1,A,1,1,100,1\nP2,C,1,1,80,1\n"},
            "trials.csv line 3: participant P2 is in group B in participants.csv, not C",
        ),
        (
            {"predictions_csv": f"{P_HEAD}\n{P_ROW.format(t=1)}\n{P_ROW.format(t=2).replace('0.6', '1.6', 1)}\n"},
            "predictions.csv line 3: p_focused = 1.6 is outside [0, 1]",
        ),
        (
            {"predictions_csv": f"{P_HEAD}\n{P_ROW.format(t=1).replace('0.6', '0.5', 1)}\n"},
            "predictions.csv line 2: p_* sum to 0.9, not 1 (tolerance 0.001)",
        ),
        (
            {"predictions_csv": f"{P_HEAD}\n{P_ROW.format(t=1).replace('0.7,0.2', '0.7,0.3')}\n"},
            "r_* sum to 1.1",
        ),
        (
            {"predictions_csv": f"{P_HEAD}\n{P_ROW.format(t=1)}\n{P_ROW.format(t=1)}\n"},
            "predictions.csv line 3: duplicate prediction of method 'predictions' at t_s 1.0",
        ),
        (
            {"surveys_csv": "participant,group,task,item,score\nP1,A,1,mental_workload,11\n"},
            "score 11.0 is outside 0–10",
        ),
        ({"surveys_csv": "participant,group,task,item,score\nP1,A,1,Mental Load,5\n"}, "item 'Mental Load' is not"),
        ({"participants_csv": "participant,group\nP1,A\nP1,B\n"}, "participants.csv line 3: duplicate participant"),
        ({"participants_csv": ""}, "participants.csv line 1: empty file"),
    ],
)
def test_bad_rows_are_refused_with_file_and_line(tmp_path, changes, message):
    _refused(_write(tmp_path, **changes), message)


def test_probabilities_within_the_tolerance_of_one_are_accepted(tmp_path):
    row = P_ROW.format(t=1).replace("0.6", "0.6005", 1)  # Σp = 1.0005
    assert len(load_dataset(_write(tmp_path, predictions_csv=f"{P_HEAD}\n{row}\n")).predictions) == 1


def test_optional_files_may_be_absent_but_trials_may_not(tmp_path):
    root = _write(tmp_path)
    for name in ("annotations.csv", "predictions.csv", "surveys.csv"):
        (root / name).unlink()
    ds = load_dataset(root)
    assert len(ds.annotations) == len(ds.predictions) == len(ds.surveys) == 0
    (root / "trials.csv").unlink()
    _refused(root, "trials.csv: missing")


def test_extra_columns_are_ignored_and_a_method_column_is_read(tmp_path):
    text = f"{P_HEAD},method,video\n{P_ROW.format(t=1)},qwen,rec/a.mp4\n{P_ROW.format(t=1)},fusion,rec/a.mp4\n"
    ds = load_dataset(_write(tmp_path, predictions_csv=text))
    assert ds.predictions.methods() == ("qwen", "fusion")


def test_write_dataset_refuses_bad_rows_before_writing(tmp_path):
    good = study([("P1", "A", 1, 1, 10.0)], [("P1", "A", 1, 1, 1.0, "happy")])
    bad = StudyDataset(good.participants, good.trials, good.annotations.take(np.array([0, 0])))
    object.__setattr__(bad.annotations, "state", np.array(["happy", "angry"]))
    with pytest.raises(DatasetError, match="annotations row 1: state 'angry'"):
        write_dataset(tmp_path / "out", bad)
    assert not (tmp_path / "out").exists()


def test_tables_concatenate_per_trial_chunks():
    a = Predictions.from_rows([prediction(("P1", "A", 1, 1), 0.0, {"happy": 1.0})])
    b = Predictions.from_rows([prediction(("P1", "A", 1, 2), 0.5, {"sad": 1.0}, method="x")])
    both = Predictions.concat([a, b])
    assert both.trial.tolist() == [1, 2] and both.method.tolist() == ["fusion", "x"]
    assert [r.t_s for r in both.rows()] == [0.0, 0.5]


def test_synthetic_study_has_the_papers_shape_and_loads():
    ds = synthetic_study(30, np.random.default_rng(0), prediction_hz=1.0)
    ds.check()
    assert len(ds.participants) == 30 and len(ds.trials) == 270
    assert sorted(np.unique(ds.participants.group, return_counts=True)[1].tolist()) == [10, 10, 10]
    assert 40 < len(ds.annotations) / 270 < 60
    assert len(ds.predictions) == pytest.approx(270 * 150, rel=0.1)  # 1 Hz over ~150 s trials
