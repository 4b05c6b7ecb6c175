"""The session runner's live backend over a real Zenoh router: the experimenter's keys become the trial events
`asa trial` would publish, and the estimates published meanwhile are collected with their input windows."""

import time

from common import keys
from common.bus import Mode
from common.messages import AffectEstimate, ModalityAvailability, PhysioFeatureVector, TaskEvent
from services.estimator.physio import PHYSIO_FEATURE_NAMES
from services.session.live_backend import LiveBackend
from tests.integration.harness import wait_until


def test_trials_publish_start_error_and_end_and_collect_the_estimates(site, tmp_path):
    site.start_router()
    runner_bus, lab_bus = site.bus(), site.bus()
    events: list[TaskEvent] = []
    lab_bus.subscribe(keys.task_events(site.name), TaskEvent, lambda k, m: events.append(m), mode=Mode.FIFO,
                      capacity=64)  # fmt: skip

    def estimator_at(t_ns: int) -> None:  # what the live estimator publishes for one window
        values = [70.0] * len(PHYSIO_FEATURE_NAMES)
        lab_bus.publish(
            keys.physio_features(site.name, "P09"),
            PhysioFeatureVector(
                t_ns=t_ns, side="left", names=list(PHYSIO_FEATURE_NAMES), values=values, mask=[True] * len(values)
            ),
        )
        lab_bus.publish(keys.affect(site.name, "P09"), AffectEstimate(
            t_ns=t_ns, operator="P09", p_states=[1 / 7] * 7, r_categories=[1 / 3] * 3, p_adverse=0.2,
            state="neutral", category="neutral", availability=ModalityAvailability(face=False, physio=True,
            motion_left=False, motion_right=False), available=True, model_id="m"))  # fmt: skip

    replies = iter(["", "e", "", "80"])  # start · error · done · 80 % complete

    def ask(prompt: str) -> str:
        reply = next(replies)
        if reply == "e":  # the trial is running: the estimator's windows arrive now
            start = wait_until(lambda: next((e for e in events if e.kind == "start"), None), what="trial start")
            for i in range(5):  # at the estimator's 10 Hz
                estimator_at(start.t_ns + (i + 1) * 100_000_000)
                time.sleep(0.1)
            wait_until(lambda: len(run_seen()) == 5, what="estimates collected")
        return reply

    backend = LiveBackend(runner_bus, site.name, "P09", "C", tmp_path / "recordings", lambda s: None, ask)

    def run_seen() -> list:
        return backend.run.predictions if backend.run is not None else []

    run = backend.trials(2, 1, estimator=())
    wait_until(lambda: any(e.kind == "end" for e in events), what="trial end")
    assert [e.kind for e in events] == ["start", "error", "end"]
    end = events[-1]
    assert (end.participant, end.group, end.task, end.trial, end.success, end.progress) == ("P09", "C", 2, 1, True, 0.8)
    assert len(run.predictions) == 5 and {p["task"] for p in run.predictions} == {2}
    assert run.windows["physio"][0] == [70.0] * len(PHYSIO_FEATURE_NAMES)
    assert backend.annotations(2, {}) == []  # no recorder files: said, and nothing invented
    runner_bus.close()
    lab_bus.close()


def test_without_normalisation_the_estimator_is_never_sent_the_baseline(monkeypatch, tmp_path):
    from common.bus import InProcNetwork
    from common.messages import OperatorBaseline
    from services.session import live_backend

    monkeypatch.setattr(live_backend, "CHECK_S", 0.0)
    monkeypatch.setattr(live_backend, "SETTLE_S", 0.0)
    for normalize, sent in ((False, 0), (True, 1)):
        net = InProcNetwork("lab")
        got: list[OperatorBaseline] = []
        net.session().subscribe(
            keys.operator_baseline("lab", "P09"), OperatorBaseline, lambda k, m, got=got: got.append(m)
        )
        backend = LiveBackend(net.session(), "lab", "P09", "C", tmp_path, lambda s: None, lambda q: "",
                              normalize=normalize)  # fmt: skip
        _, baseline = backend.checks_and_baseline(0.0)
        net.run_for(0.0)
        assert baseline.operator == "P09" and len(got) == sent
