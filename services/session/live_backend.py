"""The session runner on the live system: the lab's services over Zenoh (or `asa up`'s simulator stack),
the experimenter pacing the trials at the keyboard.

Sensor checks and the baseline listen to the live streams in wall-clock time; the baseline is then sent to
the estimator on the bus (keys.operator_baseline), which normalises from its next estimate. Trials are
started and ended with the same TaskEvents `asa trial` publishes; the estimates and their input windows are
collected as they arrive. Self-annotation runs `asa annotate` on the task's recordings (the recorder
service writes them). An adapted model is written beside the participant's data: the estimator box loads it
when its `estimator.model_path` points there (it reloads a replaced model file by itself).
"""

from __future__ import annotations

import csv
import subprocess
import sys
import time
from pathlib import Path

from common.bus import Bus
from common.messages import OperatorBaseline, TaskEvent
from common.time import wall_ns
from services.session.baseline import SETTLE_S, BaselineRecording, send_baseline
from services.session.checks import CheckResult, SensorChecks
from sim.study import ParticipantRun, collect, flush_windows

CHECK_S = 5.0


class LiveBackend:
    kind = "live"

    def __init__(
        self, bus: Bus, site: str, participant: str, group: str, recordings: Path, say, ask, *, normalize: bool = True
    ) -> None:
        self.bus, self.site, self.participant, self.group = bus, site, participant, group
        self.recordings, self.say, self.ask = recordings, say, ask
        self.normalize = normalize  # False (--no-normalize): the estimator never gets the baseline
        self.run: ParticipantRun | None = None

    def checks_and_baseline(self, baseline_s: float) -> tuple[list[CheckResult], OperatorBaseline]:
        checks = SensorChecks(self.bus, self.site, self.participant)
        checks.begin(wall_ns())
        time.sleep(CHECK_S)
        results = checks.results(wall_ns())
        checks.close()
        self.ask("Baseline: the participant sits still and looks at the camera. Enter to start ")
        recording = BaselineRecording(self.bus, self.site, self.participant)
        recording.begin(wall_ns())
        end = time.monotonic() + SETTLE_S + baseline_s
        while (left := end - time.monotonic()) > 0:
            self.say(f"\r  baseline: {left:4.0f} s left")
            time.sleep(min(1.0, left))
        baseline = recording.result(wall_ns())
        if self.normalize:  # else the session's models see raw features, as its adaptation trains on them
            send_baseline(self.bus, self.site, baseline)
        return results, baseline

    def _event(self, kind: str, task: int, trial: int, success: bool | None = None, progress: float = 0.0) -> int:
        t = wall_ns()
        ev = TaskEvent(t_ns=t, participant=self.participant, group=self.group, task=task, trial=trial, kind=kind,
                       success=success, progress=progress)  # fmt: skip
        from common import keys

        self.bus.publish(keys.task_events(self.site), ev)
        return t

    def trials(self, task: int, trials: int, estimator: tuple[str, ...], training: bool = False) -> ParticipantRun:
        self.run = run = ParticipantRun(self.participant, self.group)  # what the trials collect, as they run
        collect(run, self.bus, self.site)
        for trial in range(1, trials + 1):
            self.ask(f"  task {task}, trial {trial}{' (training)' if training else ''}: Enter to start ")
            self._event("start", task, trial)
            answer = self.ask("  Enter when done · f = failed · e = error (trial goes on) ").strip().lower()
            while answer == "e":
                self._event("error", task, trial)
                answer = self.ask("  error noted · Enter when done · f = failed ").strip().lower()
            done = self.ask("  completion 0–100 % [100]: ").strip() or "100"
            progress = min(100.0, max(0.0, float(done))) / 100.0
            self._event("end", task, trial, success=answer != "f", progress=progress)
        time.sleep(0.5)  # the end event and the last estimates come back over the bus
        flush_windows(run)
        return run

    def annotations(self, task: int, ran: dict) -> list[dict]:
        """Runs `asa annotate` on the task's recordings (the participant reviews them) and reads its rows."""
        files = sorted(self.recordings.glob("*.mcap"))
        out = self.recordings.parent / f"annotations-task{task}"
        if not files:
            self.say(f"  no recordings in {self.recordings}: is the recorder running? no annotations for task {task}")
            return []
        command = ["annotate", *map(str, files), "--out", str(out), "--task", str(task)]  # this task's moments only
        subprocess.run([sys.executable, "-m", "services.cli", *command], check=False)
        path = out / "annotations.csv"
        if not path.exists():
            return []
        with path.open(newline="") as f:
            rows = [r for r in csv.DictReader(f) if r["participant"] == self.participant and int(r["task"]) == task]
        return [r | {"task": int(r["task"]), "trial": int(r["trial"]), "t_s": float(r["t_s"])} for r in rows]
