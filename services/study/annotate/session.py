"""One participant's review of one recording: its flags, the answers so far, and the annotations they make.

The state lives in `<out>/annotate-<recording>.json` beside `annotations.csv`, rewritten (atomically) at every
answer together with the CSV, so closing the window, a crash or a power cut loses nothing: reopening the same
recording continues at the first unanswered flag, with the flags as they were first found. annotations.csv is
merged, never overwritten wholesale: rows of other recordings stay; this review's rows replace any earlier row
at the same participant, group, task, trial and t_s.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from common.labels import AFFECT_STATES
from services.study.annotate.flags import Flag, Reason, Trial
from services.study.dataset import load_table
from services.study.files import write_columns
from services.study.tables import AnnotationRow, Annotations

STATE_VERSION = 1


class SessionError(ValueError):
    """A review state that does not fit: another recording's file, a bad answer."""


@dataclass
class Review:
    out: Path
    recording: list[dict[str, Any]]  # name and size of each file: what this review belongs to
    flags: list[Flag]
    answers: dict[int, str] = field(default_factory=dict)

    @property
    def state_path(self) -> Path:
        return state_path(self.out, self.recording[0]["name"])

    @property
    def annotations_path(self) -> Path:
        return self.out / Annotations.FILE

    def first_unanswered(self) -> int:
        """The index of the first flag without an answer; len(flags) when all are answered."""
        return next((i for i in range(len(self.flags)) if i not in self.answers), len(self.flags))

    def answer(self, index: int, state: str) -> None:
        if not 0 <= index < len(self.flags):
            raise SessionError(f"flag {index} does not exist; this review has flags 0–{len(self.flags) - 1}")
        if state not in AFFECT_STATES:
            raise SessionError(f"state {state!r} is not one of {', '.join(AFFECT_STATES)}")
        self.answers[index] = state
        self.save()

    def rows(self) -> list[AnnotationRow]:
        return [_row(self.flags[i], state) for i, state in sorted(self.answers.items())]

    def save(self, also_replace: Iterable[tuple] = ()) -> None:
        """Writes the state file, then merges the answered rows into annotations.csv (rows at this review's
        flags, or at `also_replace`, are this review's to write)."""
        state = {
            "version": STATE_VERSION,
            "recording": self.recording,
            "flags": [_flag_json(f) for f in self.flags],
            "answers": {str(i): s for i, s in sorted(self.answers.items())},
        }
        _replace(self.state_path, lambda p: p.write_text(json.dumps(state, indent=1) + "\n", encoding="utf-8"))
        write_annotations(self.annotations_path, self.rows(), {*self.keys(), *also_replace})

    def keys(self) -> set[tuple]:
        return {_key(_row(f, "")) for f in self.flags}


def state_path(out: Path, recording_name: str) -> Path:
    return Path(out) / f"annotate-{Path(recording_name).stem}.json"


def recording_identity(paths: Sequence[Path]) -> list[dict[str, Any]]:
    return [{"name": Path(p).name, "bytes": Path(p).stat().st_size, "sha256": _digest(Path(p))} for p in paths]


def _digest(path: Path, size: int | None = None) -> str:
    """sha256 of the file's first `size` bytes (all of it by default)."""
    h, left = hashlib.sha256(), path.stat().st_size if size is None else size
    with open(path, "rb") as f:
        while left > 0 and (chunk := f.read(min(left, 1 << 20))):
            h.update(chunk)
            left -= len(chunk)
    return h.hexdigest()


def _grown_from(saved: list[dict[str, Any]], paths: Sequence[Path]) -> bool:
    """Whether these files are the saved ones, or the saved ones written on (a recorder still recording, the
    next file of a rotation): the same names, each at least as long and beginning with the same bytes."""
    if [r["name"] for r in saved] != [Path(p).name for p in paths[: len(saved)]] or len(paths) < len(saved):
        return False
    for r, p in zip(saved, paths, strict=False):
        size = Path(p).stat().st_size
        if "sha256" not in r:  # a review saved before prefixes were hashed: the same size only
            if size != r["bytes"]:
                return False
        elif size < r["bytes"] or _digest(Path(p), r["bytes"]) != r["sha256"]:
            return False
    return True


def open_review(
    out: Path, paths: Sequence[Path], find_flags: Callable[[], list[Flag]], restart: bool = False
) -> Review:
    """The saved review of these recording files in `out`, or (none yet, or `restart`) a new one with the
    flags `find_flags` returns."""
    out = Path(out)
    path = state_path(out, Path(paths[0]).name)
    if path.exists() and not restart:
        review = _load(out, path)
        if not _grown_from(review.recording, paths):  # reads each saved file's prefix once, nothing more
            now = [{"name": Path(p).name, "bytes": Path(p).stat().st_size} for p in paths]
            raise SessionError(
                f"{path} is the review of {_names(review.recording)}, not of {_names(now)} as they are now; "
                "pass --restart to begin this recording's review again"
            )
        review.save()  # the answers back in annotations.csv, whatever has happened to it since
        return review  # its moments: those of the recording as it was when the review began
    earlier: set[tuple] = set()
    if path.exists():  # restart: the earlier review's rows go with it
        try:
            earlier = _load(out, path).keys()
        except SessionError:
            pass  # an unreadable state file has no rows to take back
    out.mkdir(parents=True, exist_ok=True)
    review = Review(out, recording_identity(paths), find_flags())
    review.save(also_replace=earlier)
    return review


def _names(identity: list[dict[str, Any]]) -> str:
    return ", ".join(f"{r['name']} ({r['bytes']} bytes)" for r in identity)


def _load(out: Path, path: Path) -> Review:
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
        if state.get("version") != STATE_VERSION:
            raise SessionError(f"{path}: review state version {state.get('version')}, this tool reads {STATE_VERSION}")
        flags = [_flag_from_json(f) for f in state["flags"]]
        answers = {int(i): str(s) for i, s in state["answers"].items()}
        recording = list(state["recording"])
    except (ValueError, KeyError, TypeError) as exc:
        if isinstance(exc, SessionError):
            raise
        raise SessionError(f"{path}: not a review state file ({exc}); pass --restart to begin again") from None
    bad = [s for s in answers.values() if s not in AFFECT_STATES]
    if bad or any(not 0 <= i < len(flags) for i in answers):
        raise SessionError(f"{path}: answers out of range or not states ({bad}); pass --restart to begin again")
    return Review(out, recording, flags, answers)


def _flag_json(f: Flag) -> dict[str, Any]:
    t = f.trial
    return {
        "participant": t.participant, "group": t.group, "task": t.task, "trial": t.trial,
        "trial_t0_ns": t.t0_ns, "trial_t1_ns": t.t1_ns, "trial_finished": t.finished,
        "t_ns": f.t_ns, "t_s": f.t_s, "reasons": [[r.kind, r.detail, r.t_ns] for r in f.reasons],
    }  # fmt: skip


def _flag_from_json(d: dict[str, Any]) -> Flag:
    trial = Trial(
        str(d["participant"]), str(d["group"]), int(d["task"]), int(d["trial"]),
        int(d["trial_t0_ns"]), int(d["trial_t1_ns"]), bool(d["trial_finished"]),
    )  # fmt: skip
    return Flag(trial, int(d["t_ns"]), tuple(Reason(str(k), str(v), int(t)) for k, v, t in d["reasons"]))


def _row(f: Flag, state: str) -> AnnotationRow:
    t = f.trial
    return AnnotationRow(t.participant, t.group, t.task, t.trial, f.t_s, state)


def _key(r: AnnotationRow) -> tuple:
    return (r.participant, r.group, r.task, r.trial, r.t_s)


def write_annotations(path: Path, rows: list[AnnotationRow], replaces: Iterable[tuple] = ()) -> None:
    """Merges `rows` into the annotations.csv at `path`: earlier rows at the keys in `replaces` (or at a row's
    own key) are dropped, the others kept; rows sorted by participant, task, trial and time."""
    kept: list[AnnotationRow] = []
    if path.exists():
        table, _ = load_table(path, Annotations)  # refuses a broken file (with its line) rather than drop rows
        drop = set(replaces) | {_key(r) for r in rows}
        kept = [r for r in table.rows() if _key(r) not in drop]
    merged = sorted(kept + rows, key=lambda r: (r.participant, r.group, r.task, r.trial, r.t_s))
    table = Annotations.from_rows(merged) if merged else Annotations.empty()
    table.check(lambda i: f"annotation row {i}")
    _replace(path, lambda p: write_columns(p, table.csv_columns()))


def _replace(path: Path, write: Callable[[Path], object]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)
