"""The session runner's simulator: every protocol step on the batch stack (the in-process bus, a virtual
clock, every service's real core), the simulated participant answering for the participant.

Each step that needs the world starts its own stack for the participant (same seed, so the same operator
traits): the sensor checks and the baseline at rest, the training trial, then each task with all its trials.
So a resumed session reruns at most the step that was cut short, and reruns it identically. The simulated
participant annotates its own flagged moments after each trial (sim/annotation.py) and answers the
questionnaire from what it lived through (sim/operator/survey.py), computed when the task runs.
"""

from __future__ import annotations

from pathlib import Path

from common.messages import OperatorBaseline
from services.session.baseline import SETTLE_S
from services.session.checks import CheckResult, SensorChecks
from sim.study import ParticipantRun, start_participant

WARMUP_S = 3.0
CHECK_S = 5.0
TRIAL_BUDGET_S = 240.0


class SimBackend:
    """Runs the protocol's world steps on the simulator (module doc)."""

    kind = "sim"

    def __init__(self, participant: str, group: str, seed: int, traits: dict[str, float] | None = None,
                 record_dir: Path | None = None) -> None:  # fmt: skip
        self.participant, self.group, self.seed = participant, group, seed
        self.traits = traits
        self.record_dir = record_dir

    def _recorder(self, name: str) -> tuple[str, ...] | None:
        if self.record_dir is None:
            return None
        return (f"directory={str(self.record_dir)!r}", f"name={name!r}", f"participant={self.participant!r}",
                f"group={self.group!r}", "exclude=['sim/**', 'raw/rgbd/**']")  # fmt: skip

    def checks_and_baseline(self, baseline_s: float) -> tuple[list[CheckResult], OperatorBaseline]:
        """The sensor checks over the first seconds at rest, then the baseline (the participant keeps resting)."""
        ps = start_participant(self.participant, self.group, self.seed, [1], 1, baseline_s=baseline_s,
                               traits=self.traits)  # fmt: skip
        bus, site = ps.network.session(), ps.network.site
        checks = SensorChecks(bus, site, self.participant)
        ps.network.run_for(WARMUP_S)  # the estimator's first face tokens; the bands' first batches
        checks.begin(ps.network.clock.now_ns())
        ps.network.run_for(CHECK_S)
        results = checks.results(ps.network.clock.now_ns())
        checks.close()
        recording = ps.run.baseline  # begun at the stack's start: the checks fall inside its settle time
        if recording is None:
            raise RuntimeError("the simulator started without a baseline recording")
        ps.network.run_for(baseline_s + SETTLE_S - WARMUP_S - CHECK_S + 0.5)  # the rest of the rest
        baseline = recording.result(ps.network.clock.now_ns())
        ps.run.baseline = None
        ps.stack.close()
        return results, baseline

    def trials(self, task: int, trials: int, estimator: tuple[str, ...], training: bool = False) -> ParticipantRun:
        """Every trial of `task` (one for the training trial), the estimator configured with `estimator`."""
        name = f"{self.participant}-training" if training else f"{self.participant}-task{task}"
        ps = start_participant(self.participant, self.group, self.seed, [task], trials, traits=self.traits,
                               estimator=estimator, recorder=self._recorder(name))  # fmt: skip
        ps.run_until_done(max_s=trials * TRIAL_BUDGET_S)
        return ps.finish()

    def annotations(self, task: int, ran: dict) -> list[dict]:
        """The simulated participant's own self-annotations of the task's flagged moments (made as it ran)."""
        return [a for a in ran["sim_annotations"] if a["task"] == task]
