"""The dashboard's HTTP server (standard library): pages and assets, the live SSE stream, camera, stop.

Routes: `/` operator view, `/experimenter` experimenter view, `/static/<file>` assets (all local, no CDN),
`/events` server-sent events (one JSON frame per view version, at most the push rate), `/api/view` the
current frame once, `/camera.jpg` the newest task-camera JPEG, `POST /api/stop` `{"active": bool, "reason": str}`.
A stop must come from this page: JSON only (a cross-site form cannot send it) and, when the browser names
an Origin, the same host.
"""

from __future__ import annotations

import logging
import socket
import threading
from collections.abc import Callable
from http import HTTPStatus
from http.server import ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlsplit

from common import localweb
from common.localweb import TEXT, LocalPageHandler
from services.dashboard.hub import Cursor, HubClosed, ViewHub

log = logging.getLogger("asa.dashboard.http")

STATIC_DIR = Path(__file__).with_name("static")
PAGES = {"/": "operator.html", "/operator": "operator.html", "/experimenter": "experimenter.html"}
StopHandler = Callable[[bool, str], None]


def load_assets(directory: Path = STATIC_DIR) -> dict[str, tuple[bytes, str]]:
    return localweb.load_assets(directory, PAGES.values(), "dashboard")


class _Handler(LocalPageHandler):
    server: DashboardHttpServer
    log = log
    what = "this dashboard"

    def do_GET(self) -> None:
        path = urlsplit(self.path).path
        srv = self.server
        if path in PAGES:
            self._asset(PAGES[path])
        elif path.startswith("/static/"):
            self._asset(path.removeprefix("/static/"))
        elif path == "/events":
            self._events()
        elif path == "/api/view":
            self.send_body(HTTPStatus.OK, srv.hub.frame(Cursor()), "application/json")
        elif path == "/camera.jpg":
            seq, jpeg = srv.hub.camera()
            if not jpeg:
                self.send_body(HTTPStatus.NO_CONTENT, b"", "image/jpeg")
            else:
                self.send_body(HTTPStatus.OK, jpeg, "image/jpeg", {"X-Frame-Seq": str(seq)})
        else:
            self.send_body(HTTPStatus.NOT_FOUND, f"no such page: {path}\n".encode(), TEXT)

    def do_POST(self) -> None:
        path = urlsplit(self.path).path
        if path != "/api/stop":
            self.send_body(HTTPStatus.NOT_FOUND, b"no such endpoint\n", TEXT)
            return
        if self.refused_post():
            return
        try:
            body = self.read_json()
            active, reason = body.get("active", True), body.get("reason", "")
            if not isinstance(active, bool) or not isinstance(reason, str):
                raise ValueError("'active' must be true or false and 'reason' a string")
        except (ValueError, AttributeError) as exc:
            self.send_json(HTTPStatus.BAD_REQUEST, {"error": f"stop request body: {exc}"})
            return
        self.server.on_stop(active, reason[:200])
        self.send_json(HTTPStatus.ACCEPTED, {"ok": True, "active": active})

    def _asset(self, name: str) -> None:
        self.send_asset(self.server.assets, name)

    def _events(self) -> None:
        hub = self.server.hub
        if not hub.join():
            self.send_body(HTTPStatus.SERVICE_UNAVAILABLE, b"too many live clients\n", TEXT)
            return
        try:
            self.connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # a banner must not wait
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.send_header("Connection", "close")
            self.end_headers()
            self.close_connection = True
            cursor = Cursor()
            self.wfile.write(b"retry: 1000\ndata: " + hub.frame(cursor) + b"\n\n")
            while True:
                frame = hub.next_frame(cursor, self.server.keepalive_s)
                self.wfile.write(b": keepalive\n\n" if frame is None else b"data: " + frame + b"\n\n")
        except (HubClosed, OSError):
            pass  # the dashboard stops, or the browser went away
        finally:
            hub.leave()


class DashboardHttpServer(ThreadingHTTPServer):
    daemon_threads = True  # stream threads never hold up shutdown
    allow_reuse_address = True

    def __init__(self, host: str, port: int, hub: ViewHub, on_stop: StopHandler, keepalive_s: float):
        self.hub = hub
        self.on_stop = on_stop
        self.keepalive_s = keepalive_s
        self.assets = load_assets()
        if ":" in host:
            self.address_family = socket.AF_INET6
        try:
            super().__init__((host, port), _Handler)
        except OSError as exc:
            reason = f"dashboard cannot listen on {host}:{port}: {exc.strerror}; set http.port"
            raise OSError(exc.errno, reason) from None
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return self.server_address[1]

    @property
    def url(self) -> str:
        host = self.server_address[0]
        return f"http://[{host}]:{self.port}/" if ":" in host else f"http://{host}:{self.port}/"

    def start(self) -> None:
        self._thread = threading.Thread(target=self.serve_forever, args=(0.2,), name="dashboard-http", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self.hub.close()
        if self._thread is not None:
            self.shutdown()
            self._thread.join(2.0)
        self.server_close()
