"""`asa session run`: walks the experimenter through one participant's session, step by step (protocol.py),
on the simulator or the live system, and writes everything into the study dataset layout.

OUT/
  participants.csv trials.csv annotations.csv predictions.csv surveys.csv   (every session under OUT so far)
  recordings/                      MCAP per task (when recorded)
  sessions/<P>/session.json        ids, consent, steps done and their outputs (resume from here)
  sessions/<P>/baseline.json       the neutral-state baseline the estimator normalised against
  sessions/<P>/task<T>/            windows.npz + part.json: the estimator's inputs and outputs of task T
  sessions/<P>/models/             adapted fusion models (versioned) and adaptation.json (every decision)
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from services.estimator.baseline import baseline_summary, save_baseline
from services.session.protocol import SessionError, SessionState, now, open_session, steps
from services.session.survey import ask_terminal, check_answers

REPO_ROOT = Path(__file__).resolve().parents[2]
PARTICIPANT_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
Say = Callable[[str], None]
Ask = Callable[[str], str]


@dataclass
class SessionOptions:
    participant: str
    group: str
    out: Path
    seed: int = 1
    tasks: list[int] = field(default_factory=lambda: [1, 2, 3])
    trials: int = 3
    baseline_s: float = 60.0
    adapt: bool = False
    normalize: bool = True
    answers: dict | None = None  # scripted: {"consent": true, "surveys": {"1": {item: score}}, "continue": true}
    model_path: str = "models/estimator/fusion.onnx"

    def __post_init__(self) -> None:
        if not PARTICIPANT_ID.fullmatch(self.participant):
            raise ValueError(
                f"participant id must be letters, digits, - or _ (it names a directory), got {self.participant!r}"
            )
        if self.group not in ("A", "B", "C"):
            raise ValueError(f"group must be A, B or C, got {self.group!r}")
        if not self.tasks or any(t not in (1, 2, 3) for t in self.tasks) or len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"tasks must be distinct tasks out of 1, 2, 3, got {self.tasks}")
        if self.trials < 1:
            raise ValueError(f"trials per task must be at least 1, got {self.trials}")
        if not math.isfinite(self.baseline_s) or self.baseline_s < 0:
            raise ValueError(f"the baseline must be finite and at least 0 s, got {self.baseline_s}")


class SessionRunner:
    def __init__(self, opts: SessionOptions, backend, say: Say = print, ask: Ask = input) -> None:
        self.opts, self.backend, self.say = opts, backend, say

        def answer(prompt: str) -> str:
            try:
                return ask(prompt)
            except EOFError:  # stdin closed (a script, a service): nobody is there to answer
                raise SessionError(
                    "no one to answer (the input is closed); give the answers with --answers FILE, or run it in a "
                    "terminal; the steps done so far are kept"
                ) from None

        self.ask = answer
        self.dir = opts.out / "sessions" / opts.participant
        self.state_path = self.dir / "session.json"
        self.state: SessionState = open_session(
            self.state_path, opts.participant, opts.group, opts.seed, opts.tasks, opts.trials
        )

    # the walk
    def run(self) -> int:
        plan = steps(self.state.tasks, self.opts.adapt)
        todo = [s for s in plan if s not in self.state.done]
        if len(todo) < len(plan):
            self.say(f"resuming {self.opts.participant}: {len(plan) - len(todo)} of {len(plan)} steps done")
        for step in todo:
            n = plan.index(step) + 1
            self.say(f"\n[{n}/{len(plan)}] {self._title(step)}")
            output = self._do(step)
            if output is None:
                self.say("session paused; run the same command again to continue")
                return 1
            self.state.done.append(step)
            self.state.outputs[step] = output
            self.state.save(self.state_path)
        self.say(f"\nsession of {self.opts.participant} complete; dataset in {self.opts.out}")
        return 0

    @staticmethod
    def _title(step: str) -> str:
        kind, _, task = step.partition(":")
        return {
            "consent": "participant id and consent",
            "baseline": "sensor checks, then the neutral-state baseline (sit still, look at the camera)",
            "training_trial": "system training: one practice trial of task 1 (not scored)",
            "task": f"task {task}: the trials",
            "annotate": f"task {task}: self-annotation of the flagged moments",
            "adapt": f"task {task}: per-operator adaptation of the estimator",
            "survey": f"questionnaire for task {task}",
            "dataset": "writing the study dataset",
        }[kind]

    def _do(self, step: str) -> dict | None:
        kind, _, arg = step.partition(":")
        if kind == "consent":
            return self._consent()
        if kind == "baseline":
            return self._checks_and_baseline()
        if kind == "training_trial":
            run = self.backend.trials(1, 1, self._estimator(), training=True)
            return {"trials": run.trials}
        if kind == "task":
            return self._task(int(arg))
        if kind == "annotate":
            return self._annotate(int(arg))
        if kind == "adapt":
            return self._adapt(int(arg))
        if kind == "survey":
            return self._survey(int(arg))
        return self._dataset()

    # steps
    def _scripted(self, key: str) -> object | None:
        return None if self.opts.answers is None else self.opts.answers.get(key)

    def _consent(self) -> dict | None:
        scripted = self._scripted("consent")
        if scripted is None:
            text = self.ask(f"Participant {self.opts.participant} (group {self.opts.group}) has read the information"
                            " sheet and consents to recording face video, PPG, IMU and radar? [y/N] ")  # fmt: skip
            scripted = text.strip().lower() in ("y", "yes")
        if not scripted:
            self.say("no consent: nothing is recorded")
            return None
        self.state.consent, self.state.consent_at = True, now()
        return {"consent": True, "at": self.state.consent_at}

    def _checks_and_baseline(self) -> dict | None:
        results, baseline = self.backend.checks_and_baseline(self.opts.baseline_s)
        for r in results:
            self.say(f"  {'ok  ' if r.ok else 'FAIL'} {r.message}")
        failed = [r.name for r in results if not r.ok]
        if failed:
            go_on = self._scripted("continue")
            if go_on is None:
                go_on = self.ask(f"{len(failed)} check(s) failed; continue anyway? [y/N] ").strip().lower() == "y"
            if not go_on:
                return None
        save_baseline(baseline, self.dir / "baseline.json")
        summary = baseline_summary(baseline)
        self.say("  baseline: " + ", ".join(f"{k} {v:.3g}" for k, v in summary.items() if v is not None))
        return {"checks": [r.__dict__ for r in results], "baseline": summary, "path": str(self.dir / "baseline.json")}

    def _model(self) -> str:
        """The model for the next task: the newest adopted adaptation, or the base model."""
        adopted = [o["model"] for k, o in self.state.outputs.items() if k.startswith("adapt:") and o.get("model")]
        return adopted[-1] if adopted else self.opts.model_path

    def _estimator(self) -> tuple[str, ...]:
        settings = [f"model_path={self._model()!r}"]
        heads = (REPO_ROOT / self.opts.model_path).with_name("face_heads.npz")
        if self._model() != self.opts.model_path and heads.exists():  # an adapted model keeps the base's face heads
            settings.append(f"face_heads_path={str(heads)!r}")
        if self.opts.normalize and (self.dir / "baseline.json").exists():
            settings.append(f"baseline_path={str(self.dir / 'baseline.json')!r}")
        return tuple(settings)

    def _task(self, task: int) -> dict:
        from sim.study import _write_part

        run = self.backend.trials(task, self.state.trials, self._estimator())
        _write_part(run, self.dir / f"task{task}", {"simulated_s": 0.0, "wall_s": 0.0})
        for t in run.trials:
            self.say(f"  trial {t['trial']}: {t['duration_s']:.0f} s, completion {t['completion']:.0%}")
        return {"trials": run.trials, "sim_annotations": run.annotations, "sim_survey": run.surveys,
                "model": self._model()}  # fmt: skip

    def _annotate(self, task: int) -> dict:
        ran = self.state.outputs[f"task:{task}"]
        rows = self.backend.annotations(task, ran)
        self.say(f"  {len(rows)} moments annotated")
        return {"annotations": rows}

    def _adapt(self, task: int) -> dict:
        from services.session.adaptation import adapt_after

        done_tasks = [t for t in self.state.tasks if f"annotate:{t}" in self.state.done]
        annotations = [a for t in done_tasks for a in self.state.outputs[f"annotate:{t}"]["annotations"]]
        decision = adapt_after(self.dir, done_tasks, annotations, Path(self.opts.model_path), self.opts.normalize)
        self.say(f"  {decision['reason']}")
        return decision

    def _survey(self, task: int) -> dict:
        scripted = (self._scripted("surveys") or {}).get(str(task))
        if scripted is not None:
            answers = check_answers(scripted, task)
        elif self.backend.kind == "sim":
            answers = {r["item"]: int(r["score"]) for r in self.state.outputs[f"task:{task}"]["sim_survey"]}
            answers = check_answers(answers, task)
        else:
            answers = ask_terminal(task, self.ask, self.say)
        return {"answers": answers}

    def _dataset(self) -> dict:
        from services.session.dataset import write_session_dataset

        paths = write_session_dataset(self.opts.out)
        return {"files": [p.name for p in paths]}


def load_answers(path: Path | None) -> dict | None:
    if path is None:
        return None
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SessionError(f"--answers {path}: {exc}") from None
