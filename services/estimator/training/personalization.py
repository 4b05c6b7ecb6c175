"""`python -m services.estimator.training.personalization STUDY_DIR [--test-task 3]`: what calibration buys,
per participant — weighted F1 on a later task of the base model, the base model on baseline-normalised
features, and the model adapted on the participant's own earlier tasks (normalised features, heads
fine-tuned, adopted only when the held-back part says so; otherwise it is the normalised base model).

The study needs baselines (`asa sim study --baseline-s 60`, baselines/<P>.json) and the test task in every
participant's schedule. Writes STUDY_DIR/personalization.json and prints the table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from services.estimator.baseline import FeatureNormalizer, NeutralReference, load_baseline
from services.estimator.training.adapt import AdaptConfig, adapt_fusion, net_from_onnx, weighted_f1
from services.estimator.training.dataset import FusionDataset
from services.estimator.training.study import load_study
from services.session.adaptation import REFERENCE, REPO_ROOT, normalized

DEFAULT_MODEL = REPO_ROOT / "models" / "estimator" / "fusion.onnx"


def _task_of(ds: FusionDataset) -> np.ndarray:
    return np.array([int(t.split("/")[1]) for t in ds.trial.tolist()])


def evaluate(study: Path, model: Path = DEFAULT_MODEL, test_task: int = 3, cfg: AdaptConfig | None = None) -> dict:
    ds = load_study(study)
    ds = ds.subset(ds.availability.any(axis=1))
    reference = NeutralReference.load(REFERENCE)
    base = net_from_onnx(model)
    rows = {}
    for p in ds.participants():
        own = ds.of_participants([p])
        tasks = _task_of(own)
        earlier, test = own.subset(np.flatnonzero(tasks < test_task)), own.subset(np.flatnonzero(tasks == test_task))
        if len(test) == 0 or len(earlier) == 0:
            continue
        norm = FeatureNormalizer(load_baseline(study / "baselines" / f"{p}.json"), reference)
        adaptation = adapt_fusion(base, normalized(earlier, norm), p, cfg or AdaptConfig())
        adapted = adaptation.net if adaptation.adopted else base
        rows[p] = {
            "base": weighted_f1(base, test),
            "normalized": weighted_f1(base, normalized(test, norm)),
            "adapted": weighted_f1(adapted, normalized(test, norm)),
            "adopted": adaptation.adopted,
            "decision": adaptation.reason,
            "test_windows": len(test),
            "adaptation_windows": adaptation.windows,
        }
    means = {k: float(np.mean([r[k] for r in rows.values()])) for k in ("base", "normalized", "adapted")}
    return {"study": str(study), "model": str(model), "test_task": test_task, "participants": rows, "mean": means}


def table(result: dict) -> str:
    lines = ["| participant | base | normalised | adapted | adaptation |", "|---|---|---|---|---|"]
    for p, r in result["participants"].items():
        lines.append(f"| {p} | {r['base']:.3f} | {r['normalized']:.3f} | {r['adapted']:.3f} | "
                     f"{'adopted' if r['adopted'] else 'kept base'} |")  # fmt: skip
    m = result["mean"]
    lines.append(f"| mean | {m['base']:.3f} | {m['normalized']:.3f} | {m['adapted']:.3f} | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.estimator.training.personalization", description=__doc__)
    parser.add_argument("study", type=Path)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    parser.add_argument("--test-task", type=int, default=3)
    args = parser.parse_args(argv)
    try:
        result = evaluate(args.study, args.model, args.test_task)
    except (OSError, ValueError) as exc:
        print(f"personalization: {exc}", file=sys.stderr)
        return 2
    (args.study / "personalization.json").write_text(json.dumps(result, indent=2) + "\n")
    print(table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
