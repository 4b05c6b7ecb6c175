"""Sensor disconnect/reconnect loops: the Verity Sense client against the protocol-level fake peripheral, its
link dropped 300 times mid-stream (real PMD control-point bytes, real backoff sleeps). Measured: time from link
loss to all four streams running again, frames lost, and whether anything leaks (tasks, notify handlers, RSS)."""

from __future__ import annotations

import asyncio
import resource
import time

import numpy as np
import pytest

from services.sensor_hub.backoff import BackoffPolicy
from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.client import PolarClient
from services.sensor_hub.polar.config import PolarDeviceConfig
from tests.sensor_hub.polar.fake_peripheral import FakeVerity

pytestmark = pytest.mark.drill
M = pmd.MeasurementType
ALL = sorted((M.PPG, M.ACC, M.GYRO, M.MAG))


def test_three_hundred_link_losses_each_end_with_all_streams_back_and_nothing_leaked():
    fake = FakeVerity()
    delivered: dict[str, int] = {}
    states: list[bool] = []
    client = PolarClient(
        PolarDeviceConfig(side="left", name="Polar Sense DRILL", reconnect=BackoffPolicy(initial_s=0.001, max_s=0.01)),
        fake,
        on_samples=lambda kind, side, t, samples, unit: delivered.__setitem__(kind, delivered.get(kind, 0) + 1),
        on_heart_rate=lambda side, t, m: None,
        on_availability=lambda side, available, reason: states.append(available),
        clock=fake.host_clock,
    )
    cycles, recover_s, tasks_after = 300, [], []

    async def until(predicate, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError("the client did not get its streams back")
            await asyncio.sleep(0.0005)

    async def main() -> None:
        task = asyncio.create_task(client.run())
        try:
            # The fake counts a stream as running once it takes the START write, the client only once the answer
            # arrives; frames sent in between wait in the client and die with the link. Wait for the client's word.
            await until(lambda: sorted(fake.streaming) == ALL and states[-1])
            for i in range(cycles):
                fake.emit_frames(2)
                fake.drop_link()
                t0 = time.monotonic()
                await until(lambda: sorted(fake.streaming) == ALL and states[-1])
                recover_s.append(time.monotonic() - t0)
                if i in (10, cycles - 1):
                    tasks_after.append(len(asyncio.all_tasks()))
            fake.emit_frames(2)
            await until(lambda: delivered.get("mag", 0) >= 2 * (cycles + 1))
        finally:
            client.request_stop()
            await asyncio.wait_for(task, timeout=10)

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    asyncio.run(main())
    rss_growth_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    frames_sent = 2 * (cycles + 1)
    assert all(delivered[k] == frames_sent for k in ("ppg", "acc", "gyro", "mag")), delivered  # no frame lost
    assert client.health.sessions == cycles + 1
    assert tasks_after[0] == tasks_after[1]  # no task left behind per reconnect
    assert not fake.violations, fake.violations
    p50, p99 = np.percentile(recover_s, [50, 99]) * 1e3
    print(f"drill: {cycles} link losses: all 4 streams back in p50 {p50:.1f} ms / p99 {p99:.1f} ms "
          f"(backoff 1 ms first try); {frames_sent} frames per stream sent, all delivered while linked; "
          f"tasks steady at {tasks_after[1]}; peak RSS +{rss_growth_mib:.1f} MiB")  # fmt: skip
