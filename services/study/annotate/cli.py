"""`asa annotate RECORDING… --out DIR`: open the participant's review of a recording in the browser.

Exit status 0 when the participant presses Finish (or Ctrl-C: every answer is already saved), 2 on a missing or
unreadable recording, one without trials, a review state of another recording, or a broken annotations.csv.
"""

from __future__ import annotations

import argparse
import signal
import sys
import webbrowser
from pathlib import Path

from services.study.annotate import ClipWindow, FlagRules, RecordingError, load_review
from services.study.annotate.clips import plain_words
from services.study.annotate.session import SessionError
from services.study.tables import DatasetError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recordings", nargs="+", type=Path, help="the session's recording file(s) (.mcap), in order")
    parser.add_argument("--out", type=Path, required=True, help="study directory: annotations.csv is merged there")
    parser.add_argument("--min-spacing", type=float, default=FlagRules.min_spacing_s, metavar="S",
                        help=f"seconds between flags at least (default {FlagRules.min_spacing_s:g})")  # fmt: skip
    parser.add_argument("--hr-jump", type=float, default=FlagRules.hr_jump_bpm, metavar="BPM",
                        help=f"heart-rate change that flags a moment (default {FlagRules.hr_jump_bpm:g})")  # fmt: skip
    parser.add_argument("--before", type=float, default=ClipWindow.before_s, metavar="S",
                        help=f"seconds of video before each flag (default {ClipWindow.before_s:g})")  # fmt: skip
    parser.add_argument("--after", type=float, default=ClipWindow.after_s, metavar="S",
                        help=f"seconds of video after each flag (default {ClipWindow.after_s:g})")  # fmt: skip
    parser.add_argument("--host", default="127.0.0.1", help="address of the review page (default this machine only)")
    parser.add_argument("--port", type=int, default=0, help="port of the review page (default: a free one)")
    parser.add_argument("--no-browser", action="store_true", help="print the page's address, do not open it")
    parser.add_argument("--restart", action="store_true", help="discard this recording's saved review, begin again")
    parser.add_argument("--task", type=int, action="append", default=None, metavar="N",
                        help="review only the moments of task N's trials (repeatable; default every task)")  # fmt: skip
    parser.add_argument("--list", action="store_true", help="print the flagged moments and exit (no page)")


def run(args: argparse.Namespace) -> int:
    from services.study.annotate.server import ReviewServer

    try:
        rules = FlagRules(min_spacing_s=args.min_spacing, hr_jump_bpm=args.hr_jump)
        window = ClipWindow(before_s=args.before, after_s=args.after)
        review, clips = load_review(
            args.recordings, args.out, rules, window, restart=args.restart, tasks=getattr(args, "task", None)
        )
    except (RecordingError, SessionError, DatasetError, ValueError) as exc:
        print(f"asa annotate: {exc}", file=sys.stderr)
        return 2
    n, done = len(review.flags), len(review.answers)
    for t in sorted({f.trial for f in review.flags if not f.trial.finished}, key=lambda t: t.t0_ns):
        print(f"asa annotate: note: task {t.task} trial {t.trial} has no end in the recording; "
              "its moments run to the recording's end", file=sys.stderr)  # fmt: skip
    if args.list or n == 0:
        for i, f in enumerate(review.flags):
            answer = review.answers.get(i, "-")
            why = "; ".join(plain_words(r, f.t_ns) for r in f.reasons)
            print(f"{i + 1:3d}  task {f.trial.task} trial {f.trial.trial}  t={f.t_s:8.2f} s  {answer:10s}  {why}")
        print(f"asa annotate: {n} flagged moments, {done} answered; review state {review.state_path}")
        return 0
    try:
        server = ReviewServer(review, clips, args.host, args.port)
    except OSError as exc:
        print(f"asa annotate: {exc}", file=sys.stderr)
        return 2
    server.start()
    where = f"continuing at moment {review.first_unanswered() + 1}" if done else "starting"
    print(
        f"asa annotate: {n} moments, {done} answered, {where}; open {server.url}  (Ctrl-C to stop; answers are saved)"
    )
    sys.stdout.flush()
    if not args.no_browser:
        webbrowser.open(server.url)
    # Ctrl-C stops the review even when this process was started with SIGINT ignored (a parent that ignores it
    # passes that on across exec, and Python then installs no handler); the wait wakes twice a second, so the
    # handler runs whichever thread the signal reached
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        while not server.finished.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    print(f"asa annotate: {len(review.answers)} of {n} answered → {review.annotations_path}")
    return 0
