"""The review page's HTTP server (standard library), bound to this machine only, every asset local.

Routes: `/` the page, `/static/<file>` its script and style, `/api/review` the flags with the answers so far and
where to continue, `/api/clip/<i>` one flag's clip (signals, estimate, frame list), `/frame/<id>.jpg` one face
frame, `POST /api/answer` `{"index": i, "state": "focused"}` (saved before the reply), `POST /api/finish` (the
participant is done: `asa annotate` exits). Posts are JSON only and, when the browser names an Origin, from this
page's host (a web page elsewhere cannot answer for the participant).
"""

from __future__ import annotations

import logging
import re
import threading
from http import HTTPStatus
from http.server import ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlsplit

from common import localweb
from common.labels import AFFECT_STATES, CATEGORY_OF
from common.localweb import TEXT, LocalPageHandler
from services.study.annotate.clips import Clips
from services.study.annotate.session import Review, SessionError

log = logging.getLogger("asa.annotate.http")

STATIC_DIR = Path(__file__).with_name("static")
PAGE = "annotate.html"
_CLIP = re.compile(r"/api/clip/(\d+)\Z")
_FRAME = re.compile(r"/frame/(\d+)\.jpg\Z")


def load_assets(directory: Path = STATIC_DIR) -> dict[str, tuple[bytes, str]]:
    return localweb.load_assets(directory, [PAGE], "review")


class _Handler(LocalPageHandler):
    server: ReviewServer
    log = log
    what = "this review page"

    def do_GET(self) -> None:
        path = urlsplit(self.path).path
        srv = self.server
        clip, frame = _CLIP.match(path), _FRAME.match(path)
        if path in ("/", "/index.html"):
            self._asset(PAGE)
        elif path.startswith("/static/"):
            self._asset(path.removeprefix("/static/"))
        elif path == "/api/review":
            self.send_json(HTTPStatus.OK, srv.summary())
        elif clip and int(clip[1]) < len(srv.clips.clips):
            self.send_json(
                HTTPStatus.OK, {**srv.clips.clips[int(clip[1])], "answer": srv.review.answers.get(int(clip[1]))}
            )
        elif frame and int(frame[1]) < len(srv.clips.frames):
            self.send_body(
                HTTPStatus.OK, srv.clips.frames[int(frame[1])], "image/jpeg", {"Cache-Control": "max-age=3600"}
            )
        else:
            self.send_body(HTTPStatus.NOT_FOUND, f"no such page: {path}\n".encode(), TEXT)

    def do_POST(self) -> None:
        path = urlsplit(self.path).path
        if path not in ("/api/answer", "/api/finish"):
            self.send_body(HTTPStatus.NOT_FOUND, b"no such endpoint\n", TEXT)
            return
        if self.refused_post():
            return
        try:
            body = self.read_json()
            if path == "/api/finish":
                self.send_json(HTTPStatus.OK, self.server.summary())
                self.server.finished.set()
                return
            index, state = body.get("index"), body.get("state")
            if type(index) is not int or not isinstance(state, str):  # (a JSON true is a bool, not a flag)
                raise SessionError("an answer is {'index': <flag number>, 'state': <state name>}")
            self.server.answer(index, state)
        except (ValueError, AttributeError) as exc:
            self.send_json(HTTPStatus.BAD_REQUEST, {"error": str(exc)})
            return
        self.send_json(HTTPStatus.OK, self.server.summary())

    def _asset(self, name: str) -> None:
        self.send_asset(self.server.assets, name)


class ReviewServer(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, review: Review, clips: Clips, host: str = "127.0.0.1", port: int = 0):
        self.review = review
        self.clips = clips
        self.assets = load_assets()
        self.finished = threading.Event()
        self._lock = threading.Lock()
        try:
            super().__init__((host, port), _Handler)
        except OSError as exc:
            raise OSError(
                exc.errno, f"the review page cannot listen on {host}:{port}: {exc.strerror}; use --port"
            ) from None
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"

    def answer(self, index: int, state: str) -> None:
        with self._lock:  # one answer saved at a time
            self.review.answer(index, state)

    def summary(self) -> dict:
        review = self.review
        with self._lock:
            answers = dict(review.answers)
        flags = [
            {"index": i, "task": c["task"], "trial": c["trial"], "t_s": c["t_s"], "answer": answers.get(i),
             "reasons": [r["kind"] for r in c["reasons"]]}
            for i, c in enumerate(self.clips.clips)
        ]  # fmt: skip
        first = next((i for i in range(len(flags)) if i not in answers), len(flags))
        trial = review.flags[0].trial if review.flags else None
        return {
            "participant": trial.participant if trial else "",
            "group": trial.group if trial else "",
            "recording": [r["name"] for r in review.recording],
            "states": [{"name": s, "category": CATEGORY_OF[s]} for s in AFFECT_STATES],
            "flags": flags,
            "answered": len(answers),
            "continue_at": first,
            "annotations": str(review.annotations_path),
        }

    def start(self) -> None:
        self._thread = threading.Thread(target=self.serve_forever, args=(0.2,), name="annotate-http", daemon=True)
        self._thread.start()

    def close(self) -> None:
        if self._thread is not None:
            self.shutdown()
            self._thread.join(2.0)
        self.server_close()
