"""The study dataset layout from every session under OUT (sessions/<P>/session.json and its task folders)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from services.session.protocol import SessionState
from services.study.dataset import StudyDataset, write_dataset
from services.study.tables import AnnotationRow, ParticipantRow, PredictionRow, SurveyRow, TrialRow


def write_session_dataset(out: Path) -> list[Path]:
    """participants/trials/annotations/predictions/surveys CSVs and windows.npz (for `asa train --data OUT`) of
    the sessions that have run at least one task; returns the files written."""
    participants, trials, annotations, predictions, surveys, windows = [], [], [], [], [], []
    for path in sorted(Path(out).glob("sessions/*/session.json")):
        state = SessionState.load(path)
        ran = [t for t in state.tasks if f"task:{t}" in state.done]
        if not ran:
            continue
        p, g = state.participant, state.group
        participants.append(ParticipantRow(p, g))
        for task in ran:
            trials += [TrialRow(**t) for t in state.outputs[f"task:{task}"]["trials"]]
            annotations += [
                AnnotationRow(**a) for a in state.outputs.get(f"annotate:{task}", {}).get("annotations", [])
            ]
            part = json.loads((path.parent / f"task{task}" / "part.json").read_text())
            predictions += [PredictionRow(p, g, r["task"], r["trial"], r["t_s"], tuple(r["p"]), tuple(r["r"]), "fusion")
                            for r in part["predictions"]]  # fmt: skip
            answers = state.outputs.get(f"survey:{task}", {}).get("answers", {})
            surveys += [SurveyRow(p, g, task, item, float(score)) for item, score in answers.items()]
            windows.append(dict(np.load(path.parent / f"task{task}" / "windows.npz")))
    ds = StudyDataset.from_rows(participants, trials, annotations, predictions, surveys)
    written = write_dataset(out, ds)
    if windows:
        from services.estimator.training.study import WINDOW_ARRAYS

        merged = {k: np.concatenate([w[k] for w in windows]) for k in WINDOW_ARRAYS[:-3]}
        merged |= {k: windows[0][k] for k in WINDOW_ARRAYS[-3:]}
        np.savez_compressed(Path(out) / "windows.npz", **merged)
        written.append(Path(out) / "windows.npz")
    return written
