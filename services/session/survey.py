"""The post-trial questionnaire (the paper's §Evaluation Metrics): a modified NASA-TLX and the control/dominance
items, each on the 11-point scale, asked per task; answers become surveys.csv rows.

Scale: 0 = strongly disagree / no burden, 5 = neutral / moderate burden, 10 = strongly agree / extreme burden.
The composite dominance score (mean of the three control items) is computed by `asa analyze surveys`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from services.study.surveys import SURVEY_ITEMS
from services.study.tables import SurveyRow

SCALE = (0, 10)
ANCHORS = "0 = strongly disagree / no burden · 5 = neutral / moderate · 10 = strongly agree / extreme"


@dataclass(frozen=True)
class SurveyItem:
    name: str  # the surveys.csv item (services.study.surveys.SURVEY_ITEMS)
    dimension: str
    question: str


QUESTIONNAIRE: tuple[SurveyItem, ...] = (
    SurveyItem("mental_workload", "mental and perceptual workload",
               "How mentally and perceptually demanding was this task (thinking, looking, deciding)?"),
    SurveyItem("physical_fatigue", "physical fatigue", "How physically tiring was this task for your arms and hands?"),
    SurveyItem("adverse_affect", "adverse affect (cognitive stress)",
               "How stressed, frustrated or irritated did you feel during this task?"),
    SurveyItem("satisfaction", "task satisfaction", "I am satisfied with how I performed this task."),
    SurveyItem("task_mastery", "task mastery", "I felt I mastered this task."),
    SurveyItem("overall_control", "overall control", "I felt in control of the robot arms throughout this task."),
    SurveyItem("steering_responsiveness", "steering responsiveness",
               "The arms responded to my steering as I expected."),
)  # fmt: skip
assert tuple(i.name for i in QUESTIONNAIRE) == SURVEY_ITEMS  # one list of items: the analysis reads the same


class SurveyError(ValueError):
    """An answer that is not an integer score on the scale, or a missing item."""


def parse_score(text: str, item: str) -> int:
    """An integer 0–10; anything else is refused with what was wrong."""
    text = text.strip()
    try:
        score = int(text)
    except ValueError:
        raise SurveyError(f"{item}: {text!r} is not a whole number; answer 0–10") from None
    lo, hi = SCALE
    if not lo <= score <= hi:
        raise SurveyError(f"{item}: {score} is outside the scale {lo}–{hi}")
    return score


def ask_terminal(task: int, read: Callable[[str], str] = input, write: Callable[[str], None] = print) -> dict[str, int]:
    """Asks every item of one task in the terminal, repeating a question until its answer is valid."""
    write(f"\nQuestionnaire — task {task}. {ANCHORS}")
    answers: dict[str, int] = {}
    for n, item in enumerate(QUESTIONNAIRE, start=1):
        while item.name not in answers:
            text = read(f"  {n}/{len(QUESTIONNAIRE)} [{item.dimension}] {item.question} (0–10): ")
            try:
                answers[item.name] = parse_score(text, item.name)
            except SurveyError as exc:
                write(f"  {exc}")
    return answers


def check_answers(answers: Mapping[str, object], task: int) -> dict[str, int]:
    """Scripted answers (a file, the simulated participant): every item present, each a score on the scale."""
    missing = [i.name for i in QUESTIONNAIRE if i.name not in answers]
    if missing:
        raise SurveyError(f"task {task}: no answer for {missing}")
    unknown = sorted(set(answers) - set(SURVEY_ITEMS))
    if unknown:
        raise SurveyError(f"task {task}: unknown items {unknown}; the items are {list(SURVEY_ITEMS)}")
    return {i.name: parse_score(str(answers[i.name]), i.name) for i in QUESTIONNAIRE}


def survey_rows(participant: str, group: str, task: int, answers: Mapping[str, int]) -> list[SurveyRow]:
    return [SurveyRow(participant, group, task, i.name, float(answers[i.name])) for i in QUESTIONNAIRE]


def rows_of(participant: str, group: str, per_task: Iterable[tuple[int, Mapping[str, int]]]) -> list[SurveyRow]:
    return [row for task, answers in per_task for row in survey_rows(participant, group, task, answers)]
