"""The study protocol as a list of steps, and the session file that makes a run resumable.

The paper's protocol (§User Study, §Data Collection): ids and consent; sensor checks then a neutral-state
baseline (one step: the participant sits still for both); a training trial; the trials (tasks × trials in the
participant's group), each task followed by a retrospective self-annotation (and, optionally, per-operator
adaptation on it); then the questionnaire for every task. The session file (`OUT/sessions/<P>/session.json`)
is rewritten atomically after every step, so a session killed at any moment resumes at the first step not
yet done.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import msgspec

from common.labels import GROUPS


class SessionError(ValueError):
    """A session that cannot start or resume as asked (wrong group for a known participant, no consent)."""


class SessionState(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    participant: str
    group: str
    seed: int
    tasks: list[int]
    trials: int
    experimenter: str = ""
    consent: bool = False
    consent_at: str = ""
    done: list[str] = msgspec.field(default_factory=list)
    outputs: dict[str, dict] = msgspec.field(default_factory=dict)  # step → what it produced (JSON-able)
    started: str = ""
    updated: str = ""

    def save(self, path: Path) -> None:
        self.updated = now()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(msgspec.json.format(msgspec.json.encode(self), indent=2) + b"\n")
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> SessionState:
        try:
            return msgspec.json.decode(path.read_bytes(), type=cls)
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise SessionError(f"{path}: unreadable session file ({exc}); move it away to start over") from None


def now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def steps(tasks: list[int], adapt: bool) -> list[str]:
    """Step names in protocol order; `task:T` runs every trial of task T."""
    out = ["consent", "baseline", "training_trial"]
    for i, task in enumerate(tasks):
        out += [f"task:{task}", f"annotate:{task}"]
        if adapt and i < len(tasks) - 1:
            out.append(f"adapt:{task}")
    return out + [f"survey:{task}" for task in tasks] + ["dataset"]


def open_session(path: Path, participant: str, group: str, seed: int, tasks: list[int], trials: int) -> SessionState:
    """The session to continue (same participant and group) or a new one."""
    if group not in GROUPS:
        raise SessionError(f"group must be one of {GROUPS}, got {group!r}")
    if path.exists():
        state = SessionState.load(path)
        if (state.participant, state.group) != (participant, group):
            raise SessionError(
                f"{path} belongs to participant {state.participant} in group {state.group}, not {participant}/{group}"
            )
        return state
    return SessionState(participant=participant, group=group, seed=seed, tasks=list(tasks), trials=trials,
                        started=now())  # fmt: skip
