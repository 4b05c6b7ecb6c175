"""The review's clips and its HTTP API on a hand-made recording: face frames of the camera around each flag,
thinned and held once, read from complete and from killed-recorder files; answers saved through the API, posts
from elsewhere or malformed refused."""

from __future__ import annotations

import json
import shutil
import urllib.error
import urllib.request

import numpy as np
import pytest

from common import keys
from common.images import encode_face_frame
from services.recorder.writer import RecordingWriter
from services.study.annotate import ClipWindow, FlagRules, load_review
from services.study.annotate.server import ReviewServer
from tests.study.test_annotate_flags import at, estimate, task

SITE = "lab"
FACE = np.full((48, 64, 3), 120, np.uint8)


def _messages():
    """A trial 0–40 s with errors at 10 and 13 s (two flags at 2 s spacing), a face camera at 10 Hz, and the
    simulator's own face link (not the camera) at the same times."""
    out = [(keys.task_events(SITE), task(0.0, "start"))]
    out += [(keys.affect(SITE, "P07"), estimate(i / 2, "productive")) for i in range(80)]
    out += [
        (keys.task_events(SITE), task(10.0, "error", detail="dropped")),
        (keys.task_events(SITE), task(13.0, "error")),
    ]
    for i in range(400):
        out.append((keys.face_frame(SITE), encode_face_frame(at(i / 10), "face", FACE, seq=i)))
        out.append((keys.sim_face_camera(SITE), encode_face_frame(at(i / 10), "sim", FACE, seq=10_000 + i)))
    out.append((keys.task_events(SITE), task(40.0, "end")))
    return sorted(out, key=lambda km: km[1].t_ns)


def _write(directory, close: bool = True):
    writer = RecordingWriter(directory, "rec", {"participant": "P07", "group": "C"}, chunk_size=64 << 10)
    for key, msg in _messages():
        writer.write(key, msg, log_time_ns=msg.t_ns + 1000)
    if close:
        writer.close()
    else:
        writer.flush()  # what a killed recorder leaves: chunks, no summary or footer
    return writer.paths[0]


RULES = FlagRules(min_spacing_s=2.0)
WINDOW = ClipWindow(before_s=2.0, after_s=2.0, fps=5.0)


@pytest.mark.parametrize("complete", [True, False], ids=["indexed", "killed-recorder"])
def test_each_flag_gets_the_face_cameras_frames_around_it_thinned_and_held_once(tmp_path, complete):
    path = _write(tmp_path / "rec", close=complete)
    if not complete:
        path = shutil.copy(path, tmp_path / "killed.mcap")
    review, clips = load_review([path], tmp_path / "study", RULES, WINDOW)
    assert [f.t_s for f in review.flags] == [10.0, 13.0]
    first, second = clips.clips
    times = [t for t, _ in first["frames"]]
    assert times[0] == -2.0 and times[-1] == 2.0 and np.allclose(np.diff(times), 0.2)  # 5 fps of the 10 Hz camera
    ids = [fid for _, fid in first["frames"] + second["frames"]]
    assert len(clips.frames) == len(set(ids)) < len(ids)  # 11–12 s is in both windows: those JPEGs once
    assert first["window"] == [-2.0, 2.0] and first["estimate"]["state"] == "focused"
    assert first["reasons"][0]["text"] == "Something went wrong in the task (dropped)"
    assert len(first["p_adverse"]) == 9 and first["p_adverse"][0] == [-2.0, 0.1]


@pytest.fixture
def server(tmp_path):
    review, clips = load_review([_write(tmp_path / "rec")], tmp_path / "study", RULES, WINDOW)
    srv = ReviewServer(review, clips)
    srv.start()
    yield srv
    srv.close()


def _post(url: str, body: object, headers: dict[str, str] | None = None) -> tuple[int, dict]:
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    req = urllib.request.Request(url, data, {"Content-Type": "application/json", **(headers or {})}, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=10) as res:
            return res.status, json.loads(res.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def test_an_answer_through_the_api_is_in_annotations_csv_when_the_reply_comes(server, tmp_path):
    code, summary = _post(server.url + "api/answer", {"index": 1, "state": "frustrated"})
    assert code == 200 and summary["answered"] == 1 and summary["continue_at"] == 0
    assert (tmp_path / "study" / "annotations.csv").read_text().splitlines()[1:] == ["P07,C,2,1,13.0,frustrated"]
    with urllib.request.urlopen(server.url + "api/clip/1", timeout=10) as res:
        assert json.loads(res.read())["answer"] == "frustrated"
    fid = server.clips.clips[0]["frames"][0][1]
    with urllib.request.urlopen(server.url + f"frame/{fid}.jpg", timeout=10) as res:
        assert res.headers["Content-Type"] == "image/jpeg" and res.read()[:2] == b"\xff\xd8"


def test_posts_from_another_origin_or_malformed_are_refused_and_nothing_is_saved(server, tmp_path):
    url = server.url + "api/answer"
    assert _post(url, {"index": 0, "state": "sad"}, {"Origin": "http://example.com"})[0] == 403
    req = urllib.request.Request(url, b"index=0&state=sad", {"Content-Type": "application/x-www-form-urlencoded"})
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(req, timeout=10)
    assert err.value.code == 400
    code, reply = _post(url, {"index": 0, "state": "Sad"})
    assert code == 400 and "'Sad' is not one of" in reply["error"]
    assert _post(url, {"index": 7, "state": "sad"})[0] == 400
    assert _post(url, b"{not json")[0] == 400
    assert _post(url, {"index": True, "state": "sad"})[0] == 400  # a JSON true is no flag number
    assert server.review.answers == {}
    assert (tmp_path / "study" / "annotations.csv").read_text().splitlines()[1:] == []


def test_finish_ends_the_review(server):
    assert not server.finished.is_set()
    assert _post(server.url + "api/finish", {})[0] == 200
    assert server.finished.wait(10), "the finish was answered but the review did not end"  # set after the reply
