#!/usr/bin/env bash
# Rebuilds the default estimator (models/estimator/fusion.onnx + fusion.json) from scratch on the simulator:
# a 6-participant batch study (2 per group, tasks 1–3, one trial each), then fusion training on its
# self-annotations, split by participant. About 8 minutes on 2 CPU cores.
# Then the neutral reference (neutral_reference.json): the same 6 participants' 60 s resting baselines, which
# per-participant normalisation moves features towards (services/estimator/baseline.py). About 3 minutes.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
out="${1:-runs/study-train}"
.venv/bin/asa sim study --participants 6 --tasks 1,2,3 --trials 1 --seed 1 --out "$out"
.venv/bin/asa train --data "$out" --out models/estimator --seed 1
.venv/bin/asa sim study --participants 6 --tasks 1 --trials 1 --seed 1 --baseline-s 60 --out "$out-baselines"
.venv/bin/python -m services.estimator.training.reference "$out-baselines"
