"""The simulated participant's post-trial questionnaire: scores on the 0–10 scale from what the participant
lived through in a task (its difficulty, their own adverse share, completion, how often the robot took over)
and their traits, with answer noise.

Calibrated by eye to the paper's §Post-trial Survey: mental workload rises from task 1 to task 2 (group A 4.3 →
7.4) and stays high in task 3; assisted groups report more physical fatigue in task 1 (learning the
assistant); mastery and overall control follow completion and skill and rise with help that came when it was
needed; steering responsiveness is about the same in every group (6.3–6.6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.labels import CATEGORY_OF
from sim.operator.traits import OperatorTraits

DIFFICULTY = {1: 0.3, 2: 1.0, 3: 0.7}  # the affect process's task_difficulty (sim/config/operator.toml)
NOISE_SD = 0.8


@dataclass(frozen=True)
class TaskExperience:
    """What one participant lived through in one task (over its trials)."""

    task: int
    adverse_share: float  # share of their self-annotations in an adverse state
    completion: float  # mean task progress at the trials' ends, 0–1
    assists: int  # assist episodes the robot carried out
    first_task: bool  # the first task of the session (still learning the assistant)


def answer_survey(traits: OperatorTraits, exp: TaskExperience, rng: np.random.Generator) -> dict[str, int]:
    """One score per questionnaire item (services.session.survey.QUESTIONNAIRE)."""
    d = DIFFICULTY[exp.task]
    helped = min(exp.assists, 3) / 3.0
    learning = helped if exp.first_task else 0.0
    raw = {
        "mental_workload": 2.2 + 5.5 * d + 3.0 * exp.adverse_share + 0.6 * learning,
        "physical_fatigue": 1.5 + 3.5 * d + 1.5 * (traits.fatigability - 1.0) + 1.5 * learning,
        "adverse_affect": 1.0 + 2.5 * d + 8.0 * exp.adverse_share * traits.reactivity,
        "satisfaction": 3.0 + 5.0 * exp.completion - 4.0 * exp.adverse_share + 0.8 * helped,
        "task_mastery": 2.0 + 4.0 * exp.completion * traits.skill + 1.5 * helped - 2.0 * exp.adverse_share,
        "overall_control": 3.5 + 2.0 * traits.skill + 1.2 * helped - 3.0 * exp.adverse_share,
        "steering_responsiveness": 6.4 + 0.6 * (traits.skill - 1.0),
    }
    return {k: int(np.clip(round(v + rng.normal(0.0, NOISE_SD)), 0, 10)) for k, v in raw.items()}


def task_experience(
    task: int, trials: list[dict], annotations: list[dict], assists: int, first_task: bool
) -> TaskExperience | None:
    """A task's experience from the study's rows (trials.csv and annotations.csv rows as dicts); None if the
    participant did no trial of it."""
    done = [t for t in trials if t["task"] == task]
    if not done:
        return None
    states = [a["state"] for a in annotations if a["task"] == task]
    adverse = sum(CATEGORY_OF[s] == "adverse" for s in states) / len(states) if states else 0.0
    completion = float(np.mean([t["completion"] for t in done]))
    return TaskExperience(task, adverse, completion, assists, first_task)
