"""One device per thread: a stuck Polar never stalls the other side."""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from services.sensor_hub.polar.client import PolarClient
from services.sensor_hub.polar.config import PolarDeviceConfig
from services.sensor_hub.polar.transport import BleTransport
from services.sensor_hub.threads import DeviceThread

from .polar.fake_peripheral import FakeVerity


class StuckTransport(BleTransport):
    """A driver whose connect blocks its thread (a hung BLE stack) until released."""

    def __init__(self) -> None:
        self.entered = threading.Event()
        self.release = threading.Event()

    async def connect(self) -> None:
        self.entered.set()
        self.release.wait()
        raise ConnectionError("stuck adapter released")

    async def disconnect(self) -> None: ...

    async def mtu(self) -> int:
        return 247

    def has_characteristic(self, uuid: str) -> bool:
        return False

    async def read(self, uuid: str) -> bytes:
        return b""

    async def write(self, uuid: str, data: bytes) -> None: ...

    async def start_notify(self, uuid: str, callback: Callable[[bytes], None]) -> None: ...

    async def stop_notify(self, uuid: str) -> None: ...

    def set_disconnect_callback(self, callback: Callable[[], None]) -> None: ...


def test_stuck_right_device_does_not_stall_left_device() -> None:
    delivered = threading.Condition()
    batches: list[tuple[str, str]] = []

    def on_samples(kind: str, side: str, host_ns: np.ndarray, samples: np.ndarray, unit: str) -> None:
        with delivered:
            batches.append((side, kind))
            delivered.notify_all()

    left_fake = FakeVerity(auto_frames=2)
    left = PolarClient(
        PolarDeviceConfig(side="left", name="L"), left_fake, on_samples=on_samples, clock=left_fake.host_clock
    )
    stuck = StuckTransport()
    right = PolarClient(PolarDeviceConfig(side="right", name="R"), stuck, on_samples=on_samples)
    threads = [DeviceThread("polar-left", left.run_forever, left.request_stop)]
    threads.append(DeviceThread("polar-right", right.run_forever, right.request_stop))
    for thread in threads:
        thread.start()
    try:
        assert stuck.entered.wait(10)
        with delivered:
            assert delivered.wait_for(lambda: len(batches) >= 8, timeout=10), "left side stalled"
        assert {side for side, _ in batches} == {"left"}
        assert sorted({kind for _, kind in batches}) == ["acc", "gyro", "mag", "ppg"]
        assert threads[0].stop(timeout_s=10)
        assert not right.health.available
    finally:
        stuck.release.set()
        assert threads[1].stop(timeout_s=10)
    assert left.health.reason == "stopped" and threads[0].error is None
