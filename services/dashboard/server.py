"""The dashboard's HTTP server (standard library): pages and assets, the live SSE stream, camera, stop.

Routes: `/` operator view, `/experimenter` experimenter view, `/static/<file>` assets (all local, no CDN),
`/events` server-sent events (one JSON frame per view version, at most the push rate), `/api/view` the
current frame once, `/camera.jpg` the newest task-camera JPEG, `POST /api/stop` `{"active": bool, "reason": str}`.
A stop must come from this page: JSON only (a cross-site form cannot send it) and, when the browser names
an Origin, the same host.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlsplit

from services.dashboard.hub import Cursor, HubClosed, ViewHub

log = logging.getLogger("asa.dashboard.http")

STATIC_DIR = Path(__file__).with_name("static")
CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".svg": "image/svg+xml",
}
PAGES = {"/": "operator.html", "/operator": "operator.html", "/experimenter": "experimenter.html"}
MAX_BODY = 4096
StopHandler = Callable[[bool, str], None]


def load_assets(directory: Path = STATIC_DIR) -> dict[str, tuple[bytes, str]]:
    """Every servable file by name, read once: only these names are ever answered (no path traversal)."""
    files = [p for p in directory.iterdir() if p.suffix in CONTENT_TYPES]
    assets = {p.name: (p.read_bytes(), CONTENT_TYPES[p.suffix]) for p in files}
    missing = sorted(set(PAGES.values()) - set(assets))
    if missing:
        raise FileNotFoundError(f"dashboard pages {missing} are missing from {directory}")
    return assets


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    timeout = 15.0  # a browser that stops reading frees its thread after this
    server: DashboardHttpServer

    def log_message(self, format: str, *args: object) -> None:  # the base class's signature
        log.debug("%s " + format, self.address_string(), *args)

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
            self._send(HTTPStatus.OK, srv.hub.frame(Cursor()), "application/json")
        elif path == "/camera.jpg":
            seq, jpeg = srv.hub.camera()
            if not jpeg:
                self._send(HTTPStatus.NO_CONTENT, b"", "image/jpeg")
            else:
                self._send(HTTPStatus.OK, jpeg, "image/jpeg", {"X-Frame-Seq": str(seq)})
        else:
            self._send(HTTPStatus.NOT_FOUND, f"no such page: {path}\n".encode(), "text/plain; charset=utf-8")

    def do_POST(self) -> None:
        path = urlsplit(self.path).path
        if path != "/api/stop":
            self._send(HTTPStatus.NOT_FOUND, b"no such endpoint\n", "text/plain; charset=utf-8")
            return
        refusal = self._refusal()
        if refusal is not None:
            self._json(HTTPStatus.FORBIDDEN if "origin" in refusal else HTTPStatus.BAD_REQUEST, {"error": refusal})
            return
        length = int(self.headers.get("Content-Length") or 0)
        try:
            body = json.loads(self.rfile.read(length) or b"{}")
            active, reason = body.get("active", True), body.get("reason", "")
            if not isinstance(active, bool) or not isinstance(reason, str):
                raise ValueError("'active' must be true or false and 'reason' a string")
        except (ValueError, AttributeError) as exc:
            self._json(HTTPStatus.BAD_REQUEST, {"error": f"stop request body: {exc}"})
            return
        self.server.on_stop(active, reason[:200])
        self._json(HTTPStatus.ACCEPTED, {"ok": True, "active": active})

    def _refusal(self) -> str | None:
        if self.headers.get_content_type() != "application/json":
            return "stop requests must be application/json"
        length = int(self.headers.get("Content-Length") or 0)
        if length > MAX_BODY:
            return f"stop request body is {length} bytes (limit {MAX_BODY})"
        origin = self.headers.get("Origin")
        if origin and urlsplit(origin).netloc != self.headers.get("Host", ""):
            return f"origin {origin!r} is not this dashboard"
        return None

    def _asset(self, name: str) -> None:
        asset = self.server.assets.get(name)
        if asset is None:
            self._send(HTTPStatus.NOT_FOUND, f"no such asset: {name}\n".encode(), "text/plain; charset=utf-8")
            return
        self._send(HTTPStatus.OK, asset[0], asset[1])

    def _send(self, status: HTTPStatus, body: bytes, ctype: str, extra: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if body and self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, status: HTTPStatus, obj: object) -> None:
        self._send(status, json.dumps(obj).encode(), "application/json")

    def _events(self) -> None:
        hub = self.server.hub
        if not hub.join():
            self._send(HTTPStatus.SERVICE_UNAVAILABLE, b"too many live clients\n", "text/plain; charset=utf-8")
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
