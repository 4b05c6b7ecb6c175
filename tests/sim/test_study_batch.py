"""`asa sim study` end to end: two participants in parallel, their baselines and questionnaires, resumable,
and the analysis reads what it wrote."""

import argparse
import json

import numpy as np

from services.cli import main as asa
from services.session.survey import QUESTIONNAIRE
from services.study.dataset import load_dataset
from sim import study


def _args(out, **kw):
    base = dict(participants=2, seed=3, out=out, tasks="1", trials=1, jobs=2, baseline_s=15.0, traits=None)
    return argparse.Namespace(**(base | kw))


def test_a_two_participant_batch_study_writes_the_dataset_and_resumes(tmp_path, capsys):
    out = tmp_path / "study"
    assert study.run(_args(out)) == 0
    ds = load_dataset(out)
    assert ds.participants.participant.tolist() == ["P01", "P02"] and ds.participants.group.tolist() == ["A", "B"]
    assert len(ds.trials) == 2 and len(ds.annotations) > 5 and len(ds.predictions) > 100
    p01 = ds.predictions.t_s[ds.predictions.participant == "P01"]
    assert abs(float(np.median(np.diff(p01))) - 0.2) < 1e-6  # the batch estimator's 5 Hz (study.BATCH_ESTIMATOR)
    assert len(ds.surveys) == 2 * len(QUESTIONNAIRE)
    assert sorted(p.name for p in (out / "baselines").glob("*.json")) == ["P01.json", "P02.json"]
    summary = json.loads((out / "study.json").read_text())
    assert summary["participants"] == 2 and summary["windows"] > 100
    assert json.loads((out / "analysis" / "proportions.json").read_text())["groups"].keys() == {"A", "B"}
    assert (out / "analysis" / "report.md").exists() and (out / "analysis" / "fig_state_proportions.png").exists()

    capsys.readouterr()
    assert study.run(_args(out)) == 0  # everything is there: nothing runs again
    assert "2 participants, 0 to run" in capsys.readouterr().out

    assert asa(["analyze", "report", str(out), "--out", str(tmp_path / "analysis")]) == 0
    report = json.loads((tmp_path / "analysis" / "surveys.json").read_text())
    assert set(report["groups"]) == {"A", "B"}


def test_a_participant_whose_services_raise_is_refused_and_the_study_says_so(tmp_path, capsys):
    """A joint target of 3 angles for a 6-joint arm makes the simulator's handler raise; live it would log it and
    go on, a study must not keep that participant's data."""
    import pytest

    from common import keys
    from common.messages import JointCommand

    ps = study.start_participant("P01", "A", 1, [1], 1)
    pub = ps.network.session().publisher(keys.sim_arm_target(ps.network.site, "left", "slave"), JointCommand)
    ps.network.run_for(0.5)
    pub.put(JointCommand(t_ns=ps.network.clock.now_ns(), pair="left", role="slave", q=[0.0, 0.1, 0.2]))
    ps.network.run_for(0.5)
    with pytest.raises(study.BatchRunError, match=r"P01: service handlers raised during the batch run \(sim 1×"):
        ps.finish()


def test_a_bad_traits_file_is_refused_before_any_participant_runs(tmp_path, capsys):
    cases = {
        '{"P01": {"smile_bogus": 1}}': "P01: unknown operator traits ['smile_bogus']",
        '{"P01": {"expressiveness": "high"}}': "traits ['expressiveness'] must be finite numbers",
        '{"P01": {"smile': "not a readable JSON file",
        "[1, 2]": "must be an object of participant",
        '{"P01": [1]}': "P01 must be an object of trait name",
    }
    for text, message in cases.items():
        path = tmp_path / "traits.json"
        path.write_text(text)
        assert study.run(_args(tmp_path / "study", traits=path)) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "study" / "parts").exists()  # nothing ran
    path.write_text('{"P01": {"smile_when_confused": true, "base_hr_bpm": 90}}')
    assert study._trait_file(path) == {"P01": {"smile_when_confused": 1.0, "base_hr_bpm": 90.0}}


def test_the_cli_refuses_impossible_study_sizes_tasks_and_baselines(tmp_path, capsys):
    import pytest

    cases = {
        ("--participants", "0"): "--participants: must be at least 1, got 0",
        ("--trials", "two"): "--trials: 'two' is not a whole number",
        ("--jobs", "0"): "--jobs: must be at least 1, got 0",
        ("--tasks", "1,4"): "--tasks: must be distinct tasks out of 1, 2, 3",
        ("--baseline-s", "-5"): "--baseline-s: must be at least 0 s",
    }
    for (flag, value), message in cases.items():
        with pytest.raises(SystemExit) as exit_:
            asa(["sim", "study", "--out", str(tmp_path / "study"), flag, value])
        assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "study").exists()


def test_a_study_without_annotations_keeps_its_dataset_and_says_why_there_is_no_report(tmp_path, capsys):
    from services.study.dataset import StudyDataset, write_dataset
    from services.study.tables import ParticipantRow, TrialRow

    dataset = StudyDataset.from_rows(
        participants=[ParticipantRow("P01", "A")],
        trials=[TrialRow("P01", "A", 1, 1, 10.0, 1.0)],
        annotations=[],
        predictions=[],
        surveys=[],
    )
    write_dataset(tmp_path, dataset)
    assert study.write_report(tmp_path) == 1
    err = capsys.readouterr().err
    assert "no report" in err and "annotations.csv has no rows" in err
    assert (tmp_path / "trials.csv").exists() and not (tmp_path / "analysis" / "report.md").exists()
