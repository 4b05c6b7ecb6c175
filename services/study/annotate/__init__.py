"""`asa annotate RECORDING…`: the participant's retrospective self-annotation (the paper's §Data Collection).

The rules in `flags` pick candidate state-shift moments of the recording; a local web page (`server`, `static/`)
shows the participant the face video and the signals around each one (`clips`) and takes one of the seven states
by keyboard or click; `session` saves every answer at once into annotations.csv and a review state file, so the
review resumes where it stopped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from common.labels import GROUPS
from services.study.annotate.clips import Clips, ClipWindow, build_clips
from services.study.annotate.flags import Flag, FlagRules, flag_moments, trials_of
from services.study.annotate.recording import Recording, RecordingError, face_frames, open_recording
from services.study.annotate.session import Review, open_review


def find_flags(recording: Recording, rules: FlagRules) -> list[Flag]:
    """The recording's flags, its trials' participant and group completed from the session metadata."""
    if not trials_of(recording.messages):
        names = ", ".join(p.name for p in recording.paths)
        raise RecordingError(
            f"{names}: no trials (no TaskEvent 'start'); annotations are timed from a trial's start, "
            "so a recording without one cannot be annotated"
        )
    flags = []
    for f in flag_moments(recording.messages, rules):
        t = f.trial
        t = replace(t, participant=t.participant or recording.metadata.get("participant", ""),
                    group=t.group or recording.metadata.get("group", ""))  # fmt: skip
        if not t.participant or t.group not in GROUPS:
            raise RecordingError(
                f"task {t.task} trial {t.trial}: participant {t.participant!r}, group {t.group!r}; the TaskEvents "
                f"and the recording's metadata must name the participant and a group ({', '.join(GROUPS)})"
            )
        flags.append(replace(f, trial=t))
    return flags


def load_review(
    paths: Sequence[Path],
    out: Path,
    rules: FlagRules,
    window: ClipWindow,
    restart: bool = False,
    tasks: Sequence[int] | None = None,
) -> tuple[Review, Clips]:
    """Opens (or resumes) the review of a recording and cuts the clips around its flags; with `tasks`, only the
    moments of those tasks' trials (a session reviews each task after it, on the recording so far)."""
    recording = open_recording(paths)

    def flags() -> list[Flag]:
        found = find_flags(recording, rules)
        return found if tasks is None else [f for f in found if f.trial.task in tasks]

    review = open_review(out, recording.paths, flags, restart)
    frames = face_frames(recording.paths, [window.bounds_ns(f) for f in review.flags])
    return review, build_clips(review.flags, recording.messages, frames, window)


__all__ = ["ClipWindow", "Clips", "Flag", "FlagRules", "RecordingError", "Review", "find_flags", "load_review"]
