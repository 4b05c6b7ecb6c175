"""The questionnaire: the 11-point scale at the boundary, the terminal flow, and surveys.csv."""

import numpy as np
import pytest

from services.session.survey import QUESTIONNAIRE, SurveyError, ask_terminal, check_answers, parse_score, rows_of
from services.study.dataset import StudyDataset, load_dataset, write_dataset
from services.study.surveys import COMPOSITE, survey_results, surveys_json
from services.study.tables import ParticipantRow, TrialRow
from sim.operator.survey import TaskExperience, answer_survey
from sim.operator.traits import OperatorTraits


@pytest.mark.parametrize("text, score", [("0", 0), (" 10 ", 10), ("5", 5)])
def test_scores_on_the_scale_are_taken(text, score):
    assert parse_score(text, "satisfaction") == score


@pytest.mark.parametrize("text, why", [("11", "outside"), ("-1", "outside"), ("5.5", "whole number"), ("", "whole")])
def test_anything_else_is_refused_with_what_was_wrong(text, why):
    with pytest.raises(SurveyError, match=why):
        parse_score(text, "satisfaction")


def test_terminal_repeats_a_question_until_its_answer_is_valid():
    replies = iter(["eleven", "12", "7", *["3"] * (len(QUESTIONNAIRE) - 1)])
    said = []
    answers = ask_terminal(2, read=lambda prompt: next(replies), write=said.append)
    assert answers["mental_workload"] == 7 and set(answers) == {i.name for i in QUESTIONNAIRE}
    assert sum("0–10" in s or "outside" in s or "whole number" in s for s in said) >= 2


def test_scripted_answers_must_cover_every_item_and_only_known_ones():
    full = {i.name: 5 for i in QUESTIONNAIRE}
    assert check_answers(full, 1) == full
    with pytest.raises(SurveyError, match="no answer for"):
        check_answers({k: v for k, v in full.items() if k != "task_mastery"}, 1)
    with pytest.raises(SurveyError, match="unknown items"):
        check_answers(full | {"joy": 3}, 1)


def test_surveys_csv_has_the_layout_and_the_analysis_reads_it(tmp_path):
    answers = [(1, {i.name: 4 for i in QUESTIONNAIRE}), (2, {i.name: 8 for i in QUESTIONNAIRE})]
    rows = rows_of("P01", "C", answers)
    ds = StudyDataset.from_rows([ParticipantRow("P01", "C")], [TrialRow("P01", "C", 1, 1, 60.0, 1.0)], surveys=rows)
    write_dataset(tmp_path, ds)
    lines = (tmp_path / "surveys.csv").read_text().splitlines()
    assert lines[0] == "participant,group,task,item,score"
    assert lines[1].startswith("P01,C,1,mental_workload,4")
    assert len(lines) == 1 + 2 * len(QUESTIONNAIRE)
    stats = surveys_json(survey_results(load_dataset(tmp_path).surveys))
    assert stats[COMPOSITE]["groups"]["C"]["2"]["mean"] == pytest.approx(8.0)
    assert stats["groups"]["C"]["1"]["mental_workload"]["mean"] == pytest.approx(4.0)


def _traits(**kw) -> OperatorTraits:
    base = dict(participant="p", base_hr_bpm=70, hrv_scale=1, breath_bpm=14, perfusion=0.01, reactivity=1,
                expressiveness=1, skill=1, fatigability=1, annotation_noise=0.1)  # fmt: skip
    return OperatorTraits(**(base | kw))


def test_simulated_answers_follow_difficulty_and_the_adverse_share():
    rng = np.random.default_rng(0)

    def mean(item: str, exp: TaskExperience) -> float:
        return float(np.mean([answer_survey(_traits(), exp, rng)[item] for _ in range(200)]))

    easy, hard = TaskExperience(1, 0.1, 1.0, 0, False), TaskExperience(2, 0.1, 1.0, 0, False)
    assert mean("mental_workload", hard) > mean("mental_workload", easy) + 2  # the paper: 4.3 → 7.4
    calm, upset = TaskExperience(2, 0.0, 1.0, 0, False), TaskExperience(2, 0.5, 1.0, 0, False)
    assert mean("adverse_affect", upset) > mean("adverse_affect", calm) + 2
    scores = [s for _ in range(50) for s in answer_survey(_traits(skill=1.6), upset, rng).values()]
    assert min(scores) >= 0 and max(scores) <= 10
