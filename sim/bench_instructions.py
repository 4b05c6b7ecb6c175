"""`asa bench sim-instructions`: what a stretch of `asa bench sim`'s session costs in CPU instructions, counted
by valgrind's callgrind, with every stream on and then with each one off.

Wall-clock rates on a shared 2-core machine move by ±15 % from run to run, more than most single changes to
the simulator gain; instruction counts of the same deterministic session repeat within ~0.2 %. So this is the
measure for comparing two versions of the code (run it in each tree: `PYTHONPATH=TREE asa bench
sim-instructions`), and the breakdown says where the session's work goes. Instructions are not time (a memcpy
or a cache miss is few instructions and many cycles), so `asa bench sim` stays the measure of speed.

The session is `asa bench sim`'s (face 10 Hz, RGB-D 15 Hz, 100 Hz physics). It runs uncounted up to `from_s`
(the first trial, arms moving), then `simulated_s` are counted. Each count is one run of this module under
valgrind (`--child`), which turns counting on (`callgrind_control -i on`) only once it has stepped to
`from_s`, so imports and set-up are not counted, and with Python's cyclic collector off (a full collection
falls in or out of a stretch with any change to what allocates). About a minute per run; the breakdown is six.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common.runtime.health import peak_rss_bytes

# each stream and the plan settings that switch it off
STREAMS: dict[str, dict[str, float]] = {
    "rgbd": {"camera_hz": 0.0},
    "face": {"face_hz": 0.0},
    "signals": {"signal_hz": 0.0},
    "arm_states": {"arm_state_hz": 0.0},
}
RUN_TIMEOUT_S = 900.0
_SUMMARY = re.compile(rb"^(?:summary|totals): (\d+)", re.MULTILINE)


class InstructionCountError(RuntimeError):
    """A counted run that did not produce a count (valgrind failed, the child raised, or it timed out)."""


def run_benchmark(simulated_s: float = 3.0, from_s: float = 20.0, breakdown: bool = True) -> dict:
    """Instructions of `simulated_s` of the session from `from_s` on; with `breakdown`, the share of them each
    stream takes (the drop when it is switched off) and the share of the world, operator and rules alone."""
    missing = [tool for tool in ("valgrind", "callgrind_control") if shutil.which(tool) is None]
    if missing:
        return {"available": False, "reason": f"{' and '.join(missing)} not found (Debian: apt install valgrind)"}
    total = count_instructions({}, simulated_s, from_s)
    figures: dict = {
        "available": True,
        "simulated_s": simulated_s,
        "from_s": from_s,
        "instructions": total,
        "instructions_per_simulated_s": round(total / simulated_s),
    }
    if breakdown:
        shares = {name: (total - count_instructions(off, simulated_s, from_s)) / total for name, off in STREAMS.items()}
        quiet = {k: v for off in STREAMS.values() for k, v in off.items()}
        shares["world"] = count_instructions(quiet, simulated_s, from_s) / total
        figures["shares"] = {name: round(share, 3) for name, share in shares.items()}
    figures["peak_rss_bytes"] = peak_rss_bytes()  # this process's: the counted runs are children
    return figures


def count_instructions(overrides: dict[str, float], simulated_s: float, from_s: float) -> int:
    """Callgrind's instruction count of `simulated_s` of the session (plan `overrides` applied) from `from_s`."""
    if not (simulated_s > 0.0 and from_s >= 0.0):
        raise ValueError(f"need simulated_s > 0 and from_s >= 0, got {simulated_s}, {from_s}")
    with tempfile.TemporaryDirectory(prefix="asa-callgrind-") as tmp:
        flag, out, log = Path(tmp, "flag"), Path(tmp, "callgrind.out"), Path(tmp, "valgrind.log")
        spec = json.dumps({"overrides": overrides, "simulated_s": simulated_s, "from_s": from_s})
        cmd = [
            "valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}",
            sys.executable, "-m", "sim.bench_instructions", "--child", spec, str(flag),
        ]  # fmt: skip
        with log.open("wb") as err:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
            try:
                _await(lambda: flag.exists() and flag.read_text() == "ready", proc)
                subprocess.run(["callgrind_control", "-i", "on", str(proc.pid)], check=True, capture_output=True)
                flag.write_text("go")
                rc = proc.wait(timeout=RUN_TIMEOUT_S)
            except (subprocess.SubprocessError, InstructionCountError) as exc:
                proc.kill()
                proc.wait()
                raise InstructionCountError(f"counted run failed ({exc}); valgrind said: {_tail(log)}") from exc
        found = _SUMMARY.search(out.read_bytes()) if out.exists() else None
        if rc != 0 or found is None:
            raise InstructionCountError(f"counted run exited {rc} without a count; valgrind said: {_tail(log)}")
        return int(found.group(1))


def _await(ready, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while not ready():
        if proc.poll() is not None:
            raise InstructionCountError(f"the child exited {proc.returncode} before it was ready")
        if time.monotonic() > deadline:
            raise InstructionCountError(f"the child was not ready after {RUN_TIMEOUT_S:.0f} s")
        time.sleep(0.05)


def _tail(path: Path, n: int = 6) -> str:
    """The last lines the child itself wrote to stderr (a traceback), else valgrind's own."""
    lines = path.read_text(errors="replace").splitlines() if path.exists() else []
    own = [line for line in lines if not line.startswith("==")]
    return " | ".join((own or lines)[-n:]) or "(nothing)"


def _child(spec: dict, flag: Path) -> None:
    """Runs under valgrind: steps uncounted to from_s, says so, waits for counting to be on, steps the counted
    stretch and exits at once (os._exit: no teardown in the count)."""
    from common.images import single_thread_worker
    from sim.bench_session import T0_NS, _run
    from sim.session import SessionPlan, SimSession

    single_thread_worker()  # as `asa bench sim` runs it; and no pool thread's spinning in the count

    plan = SessionPlan(site="bench", frames="raw", **{"camera_hz": 15.0, "face_hz": 10.0, **spec["overrides"]})
    session, dt_ns = SimSession(plan, T0_NS), 10_000_000
    t = _run(session, T0_NS, T0_NS + round(spec["from_s"] * 1e9), dt_ns, until_done=False, counts={})
    # no cyclic collection in the count: a full one (the heap holds numba's, scipy's and cv2's objects) costs
    # hundreds of millions of instructions and falls in or out of a stretch with any change to what allocates
    gc.collect()
    gc.freeze()
    gc.disable()
    flag.write_text("ready")
    while flag.read_text() != "go":
        time.sleep(0.02)
    _run(session, t, t + round(spec["simulated_s"] * 1e9), dt_ns, until_done=False, counts={})
    sys.stdout.flush()
    os._exit(0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim.bench_instructions", description=__doc__.splitlines()[0])
    parser.add_argument("--child", nargs=2, metavar=("SPEC", "FLAG"), help=argparse.SUPPRESS)
    parser.add_argument("--simulated-s", type=float, default=3.0)
    parser.add_argument("--from-s", type=float, default=20.0)
    parser.add_argument("--no-breakdown", action="store_true")
    args = parser.parse_args(argv)
    if args.child:
        _child(json.loads(args.child[0]), Path(args.child[1]))
        return 0
    print(json.dumps(run_benchmark(args.simulated_s, args.from_s, breakdown=not args.no_breakdown)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
