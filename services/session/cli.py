"""`asa session run --participant P --group A|B|C --out DIR`: one participant's guided study session
(services/session/runner.py), on the simulator (`--sim`, the default here) or on the live system (`--live`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common.argtypes import non_negative_seconds, positive_int, task_list
from services.session.protocol import SessionError
from services.session.runner import SessionOptions, SessionRunner, load_answers


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    p = sub.add_parser("run", help="run (or resume) one participant's session")
    p.add_argument("--participant", required=True, help="participant id, e.g. P07")
    p.add_argument("--group", required=True, choices=("A", "B", "C"), help="A manual, B geometry, C affect")
    p.add_argument("--out", type=Path, required=True, help="study directory (dataset layout; sessions/ inside)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="on the simulator's batch stack (default)")
    where.add_argument("--live", action="store_true", help="on the live system over Zenoh (the lab or `asa up`)")
    p.add_argument("--seed", type=int, default=1, help="simulator seed (the simulated participant)")
    p.add_argument("--tasks", type=task_list, default="1,2,3", help="comma-separated tasks (default 1,2,3)")
    p.add_argument("--trials", type=positive_int, default=3, help="trials per task (default 3)")
    p.add_argument("--baseline-s", type=non_negative_seconds, default=60.0, help="neutral-state baseline at rest (s)")
    p.add_argument("--adapt", action="store_true", help="adapt the estimator to the participant after each task")
    p.add_argument("--no-normalize", action="store_true", help="keep the estimator unnormalised after the baseline")
    p.add_argument("--answers", type=Path, help="JSON of scripted answers: consent, continue, surveys by task")
    p.add_argument("--traits", type=Path, help="simulator: JSON {trait: value} fixing the simulated operator's traits")
    p.add_argument("--record", action="store_true", help="simulator: record each task to MCAP under OUT/recordings")
    p.add_argument("--site", default="sim", help="live: the bus site")
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="live: router endpoint (repeatable)")
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="live: this host's Zenoh config (deploy/hosts/coordinator-host.json5 on a TLS lab)",
    )


def run(args: argparse.Namespace) -> int:
    try:
        opts = SessionOptions(
            participant=args.participant, group=args.group, out=args.out, seed=args.seed,
            tasks=[int(t) for t in args.tasks.split(",")], trials=args.trials, baseline_s=args.baseline_s,
            adapt=args.adapt, normalize=not args.no_normalize, answers=load_answers(args.answers),
        )  # fmt: skip
        if args.live:
            return _run_live(args, opts)
        from services.session.sim_backend import SimBackend

        traits = json.loads(args.traits.read_text()) if args.traits else None
        record = args.out / "recordings" if args.record else None
        backend = SimBackend(args.participant, args.group, args.seed, traits=traits, record_dir=record)
        return SessionRunner(opts, backend).run()
    except (SessionError, ValueError, OSError) as exc:
        print(f"asa session: {exc}", file=sys.stderr)
        return 2


def _run_live(args: argparse.Namespace, opts: SessionOptions) -> int:
    from common.bus import open_zenoh
    from common.config import client_bus
    from services.session.live_backend import LiveBackend

    bus = open_zenoh(client_bus(args.site, args.connect, args.zenoh_config))
    try:
        backend = LiveBackend(
            bus, args.site, args.participant, args.group, args.out / "recordings", print, input,
            normalize=opts.normalize,
        )  # fmt: skip
        return SessionRunner(opts, backend).run()
    finally:
        bus.close()
