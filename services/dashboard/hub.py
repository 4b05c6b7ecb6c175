"""Between the service thread and the HTTP threads: only the latest view, per-client timeline deltas.

The service thread publishes a view (encoded once) and the timeline's points; each client's stream thread
waits for a newer version and sends a frame built from the latest one. A client that falls behind skips the
versions it missed (drop to latest) and gets the points it has not seen, or all of them after a reset, so no
queue grows with a slow browser.
"""

from __future__ import annotations

import bisect
import threading
from dataclasses import dataclass

import msgspec

from services.dashboard.timeline import Point
from services.dashboard.view import DashboardView

_encoder = msgspec.json.Encoder()


class HubClosed(Exception):
    """The dashboard is stopping: stream threads end."""


@dataclass(slots=True)
class Cursor:
    """What one client has: the view version and the timeline epoch and point it last got."""

    version: int = 0
    epoch: int = -1
    last_seq: float = 0.0


class ViewHub:
    def __init__(self, max_clients: int):
        self.max_clients = max_clients
        self._cond = threading.Condition()
        self._closed = False
        self._version = 0
        self._view_json = b"null"
        self._points: tuple[Point, ...] = ()
        self._epoch = 0
        self._camera: tuple[int, bytes] = (0, b"")
        self.clients = 0
        self.frames_sent = 0
        self.versions_skipped = 0  # versions a slow client never saw: the drop-to-latest count

    def publish(self, view: DashboardView, points: tuple[Point, ...], epoch: int) -> None:
        view_json = _encoder.encode(view)
        with self._cond:
            self._version += 1
            self._view_json, self._points, self._epoch = view_json, points, epoch
            self._cond.notify_all()

    def set_camera(self, seq: int, jpeg: bytes) -> None:
        with self._cond:
            self._camera = (seq, jpeg)

    def camera(self) -> tuple[int, bytes]:
        with self._cond:
            return self._camera

    def join(self) -> bool:
        """Admits one more live client; False when `max_clients` are connected."""
        with self._cond:
            if self._closed or self.clients >= self.max_clients:
                return False
            self.clients += 1
            return True

    def leave(self) -> None:
        with self._cond:
            self.clients -= 1

    def next_frame(self, cursor: Cursor, timeout_s: float) -> bytes | None:
        """The next frame for this client once a newer view exists; None after `timeout_s` without one."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._closed or self._version > cursor.version, timeout_s):
                return None
            if self._closed:
                raise HubClosed
            if cursor.version:
                self.versions_skipped += self._version - cursor.version - 1
            self.frames_sent += 1
            return self._frame(cursor)

    def frame(self, cursor: Cursor) -> bytes:
        """The current frame, whatever the cursor's version (for one-shot requests)."""
        with self._cond:
            return self._frame(cursor)

    def _frame(self, cursor: Cursor) -> bytes:
        full = cursor.epoch != self._epoch
        points = self._points
        if not full:
            points = points[bisect.bisect_right(points, cursor.last_seq, key=lambda p: p[0]) :]
        cursor.version, cursor.epoch = self._version, self._epoch
        if self._points:
            cursor.last_seq = self._points[-1][0]
        timeline = _encoder.encode({"epoch": self._epoch, "full": full, "points": points})
        return b'{"v":%d,"view":%s,"timeline":%s}' % (self._version, self._view_json, timeline)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
