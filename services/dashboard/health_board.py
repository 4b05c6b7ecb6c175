"""Service health for the experimenter: liveliness tokens, Health reports (rates, drops, decode errors), devices.

Staleness is judged against the newest report of any service, not the wall clock, so a replayed recording's
reports read the same as live ones.
"""

from __future__ import annotations

from common.messages import Health, SensorStatus
from services.dashboard.view import Device, ServiceRow

MAX_SERVICES = 64  # a misbehaving publisher inventing names must not grow the table without bound
MAX_DEVICES = 64


def service_of(liveliness_key: str) -> str:
    """`asa/<site>/health/<service>` → `<service>`."""
    return liveliness_key.rstrip("/").rsplit("/", 1)[-1]


class HealthBoard:
    def __init__(self, stale_s: float):
        self.stale_ms = stale_s * 1e3
        self._alive: dict[str, bool] = {}
        self._reports: dict[str, Health] = {}
        self._devices: dict[str, SensorStatus] = {}

    def on_liveliness(self, key: str, alive: bool) -> None:
        name = service_of(key)
        if name in self._alive or len(self._alive) < MAX_SERVICES:
            self._alive[name] = alive

    def on_health(self, msg: Health) -> None:
        if msg.service in self._reports or len(self._reports) < MAX_SERVICES:
            self._reports[msg.service] = msg

    def on_sensor(self, msg: SensorStatus) -> None:
        if msg.device_id in self._devices or len(self._devices) < MAX_DEVICES:
            self._devices[msg.device_id] = msg

    def clear_reports(self) -> None:
        """A new session: reports and device states of the old one are forgotten (liveliness is kept)."""
        self._reports.clear()
        self._devices.clear()

    def services(self) -> list[ServiceRow]:
        newest = max((h.t_ns for h in self._reports.values()), default=0) / 1e6
        rows = []
        for name in sorted(set(self._alive) | set(self._reports)):
            h = self._reports.get(name)
            if h is None:
                rows.append(ServiceRow(name=name, alive=self._alive.get(name)))
                continue
            rows.append(
                ServiceRow(
                    name=name,
                    alive=self._alive.get(name),
                    reported=True,
                    stale=newest - h.t_ns / 1e6 > self.stale_ms,
                    status=h.status,
                    host=h.host,
                    uptime_s=round(h.uptime_s, 1),
                    rss_mb=round(h.rss_bytes / 2**20, 1),
                    cpu_percent=round(h.cpu_percent, 1),
                    loop_lag_p99_ms=round(h.loop_lag_p99_ms, 2),
                    rx_hz=round(sum(h.rx_rate_hz.values()), 1),
                    tx_hz=round(sum(h.tx_rate_hz.values()), 1),
                    drops=sum(h.drops.values()),
                    decode_errors=sum(h.decode_errors.values()),
                )
            )
        return rows

    def devices(self) -> list[Device]:
        return [
            Device(
                device_id=s.device_id,
                kind=s.kind,
                side=s.side,
                available=s.available,
                reason=s.reason,
                rate_hz=round(s.rate_hz, 1),
            )
            for _, s in sorted(self._devices.items())
        ]
