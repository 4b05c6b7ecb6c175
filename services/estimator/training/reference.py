"""`python -m services.estimator.training.reference STUDY_DIR [--out FILE]`: the neutral reference (the training
population's mean resting baseline) from a study's baselines/*.json (`asa sim study --baseline-s 60`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from services.estimator.baseline import BaselineError, NeutralReference, load_baseline

DEFAULT_OUT = Path(__file__).resolve().parents[3] / "models" / "estimator" / "neutral_reference.json"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.estimator.training.reference", description=__doc__)
    parser.add_argument("study", type=Path, help="study directory with baselines/<participant>.json")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"reference file (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    files = sorted((args.study / "baselines").glob("*.json"))
    try:
        reference = NeutralReference.from_baselines(load_baseline(p) for p in files)
    except BaselineError as exc:
        print(f"reference: {exc} (from {len(files)} files in {args.study / 'baselines'})", file=sys.stderr)
        return 2
    reference.save(args.out)
    print(
        f"reference: {len(files)} baselines → {args.out} (resting HR {reference.physio.get('hr_mean_bpm', 0):.1f} bpm)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
