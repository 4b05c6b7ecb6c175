from common import keys
from common.bus import InProcNetwork, Mode
from common.config import ServiceConfig
from common.messages import Health, OperatorStop, TaskEvent
from common.runtime import Service, ServiceContext, start_batch

SITE = "sim"


class CountingService(Service):
    """Counts stops and publishes a progress event every 100 ms of event time."""

    name = "counter"

    def start(self, ctx: ServiceContext) -> None:
        self.stops = 0
        self.ticks: list[int] = []
        self.ctx = ctx
        ctx.subscribe(keys.operator_stop(ctx.site), OperatorStop, self.on_stop, mode=Mode.FIFO)
        ctx.every(0.1, self.on_tick)

    def on_stop(self, key: str, msg: OperatorStop) -> None:
        self.stops += 1
        if msg.reason == "boom":
            raise RuntimeError("handler failure must not stop the service")

    def on_tick(self, now_ns: int) -> None:
        self.ticks.append(now_ns)
        self.ctx.publish(
            keys.task_events(self.ctx.site),
            TaskEvent(t_ns=now_ns, participant="p", group="A", task=1, trial=1, kind="progress"),
        )

    def health_extra(self) -> dict[str, float]:
        return {"stops": float(self.stops)}


def test_batch_service_runs_timers_on_virtual_time_and_reports_health():
    net = InProcNetwork(SITE)
    probe = net.session()
    health, events = [], []
    probe.subscribe(keys.health(SITE, "counter"), Health, lambda k, m: health.append(m))
    probe.subscribe(keys.task_events(SITE), TaskEvent, lambda k, m: events.append(m.t_ns))
    svc = start_batch(CountingService, ServiceConfig(), net)
    t0 = net.clock.now_ns()
    probe.publish(keys.operator_stop(SITE), OperatorStop(t_ns=t0, source="t", reason="boom"))
    probe.publish(keys.operator_stop(SITE), OperatorStop(t_ns=t0, source="t"))
    net.run_for(2.05)
    assert svc.service.stops == 2  # the failing handler was logged and counted, the next one still ran
    assert svc.ctx.handler_errors == 1
    assert len(svc.service.ticks) == 20
    assert [t - t0 for t in svc.service.ticks[:3]] == [100_000_000, 200_000_000, 300_000_000]
    assert len(events) == 20
    assert len(health) == 2 and health[-1].extra["stops"] == 2.0
    assert health[-1].tx_rate_hz[keys.task_events(SITE)] == 10.0
    assert probe.alive(keys.liveliness(SITE, "counter")) == [keys.liveliness(SITE, "counter")]
    svc.close()
    net.run_for(0.0)
    assert probe.alive(keys.liveliness(SITE, "counter")) == []
