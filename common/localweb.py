"""What ASA's local web pages share (the dashboard, the self-annotation review): assets read once and served by
name only, and a request handler whose posts are JSON, small, and from the page's own host.

A cross-site form cannot send JSON, and a browser names the Origin of a script's post: so a web page elsewhere
cannot press the dashboard's stop or answer for a participant.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler
from pathlib import Path
from urllib.parse import urlsplit

CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".svg": "image/svg+xml",
}
MAX_BODY = 4096
TEXT = "text/plain; charset=utf-8"


def load_assets(directory: Path, required: Iterable[str], what: str) -> dict[str, tuple[bytes, str]]:
    """Every servable file of `directory` by name, read once: only these names are ever answered (no path
    traversal). FileNotFoundError names the `required` pages that are missing."""
    assets = {
        p.name: (p.read_bytes(), CONTENT_TYPES[p.suffix]) for p in directory.iterdir() if p.suffix in CONTENT_TYPES
    }
    missing = sorted(set(required) - set(assets))
    if missing:
        raise FileNotFoundError(f"{what} pages {missing} are missing from {directory}")
    return assets


class LocalPageHandler(BaseHTTPRequestHandler):
    """Sends assets, bodies and JSON; `refused_post()` answers a post that is not JSON, too large or from
    another origin. Subclasses set `log`, `what` (the page, for messages) and route in do_GET/do_POST."""

    protocol_version = "HTTP/1.1"
    timeout = 15.0  # a browser that stops reading frees its thread after this
    log = logging.getLogger("asa.http")
    what = "this page"

    def log_message(self, format: str, *args: object) -> None:  # the base class's signature
        self.log.debug("%s " + format, self.address_string(), *args)

    def refused_post(self) -> bool:
        """True (and the refusal sent) unless the post is JSON of at most MAX_BODY bytes from this host."""
        refusal = None
        length = int(self.headers.get("Content-Length") or 0)
        origin = self.headers.get("Origin")
        if self.headers.get_content_type() != "application/json":
            refusal = f"posts to {self.what} must be application/json"
        elif length > MAX_BODY:
            refusal = f"request body is {length} bytes (limit {MAX_BODY})"
        elif origin and urlsplit(origin).netloc != self.headers.get("Host", ""):
            refusal = f"origin {origin!r} is not {self.what}"
        if refusal is None:
            return False
        self.send_json(HTTPStatus.FORBIDDEN if refusal.startswith("origin") else HTTPStatus.BAD_REQUEST,
                       {"error": refusal})  # fmt: skip
        return True

    def read_json(self) -> object:
        """The post's body as JSON ({} when empty); ValueError when it is not JSON."""
        return json.loads(self.rfile.read(int(self.headers.get("Content-Length") or 0)) or b"{}")

    def send_asset(self, assets: dict[str, tuple[bytes, str]], name: str) -> None:
        asset = assets.get(name)
        if asset is None:
            self.send_body(HTTPStatus.NOT_FOUND, f"no such asset: {name}\n".encode(), TEXT)
            return
        self.send_body(HTTPStatus.OK, *asset)

    def send_body(self, status: HTTPStatus, body: bytes, ctype: str, headers: dict[str, str] | None = None) -> None:
        """One response; not cached unless `headers` say otherwise."""
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        for k, v in ({"Cache-Control": "no-store"} | (headers or {})).items():
            self.send_header(k, v)
        self.end_headers()
        if body and self.command != "HEAD":
            self.wfile.write(body)

    def send_json(self, status: HTTPStatus, obj: object) -> None:
        self.send_body(status, json.dumps(obj).encode(), "application/json")
