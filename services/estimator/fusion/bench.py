"""Fusion benchmark: `python -m services.estimator.fusion.bench [N]`.

Trains a small model on synthetic windows (timed: the training-time figure), exports it, then times
`FusionModel.predict` (batch 1, one ONNX Runtime thread) in a fresh subprocess that imports only the runtime,
so `peak_rss_bytes` is the runtime's own footprint (numpy + onnxruntime + the model), not torch's.
fusion_p50_ms / fusion_p99_ms cover the whole call (input checks, buffer fill, session run); session_p99_ms
is the session run alone. Target: fusion_p99_ms ≤ 1.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common.runtime.health import peak_rss_bytes
from services.estimator.fusion.contract import OUTPUTS, input_widths
from services.estimator.fusion.runtime import FusionModel

N_VARIANTS = 64  # distinct windows cycled through while timing (random masks and absent tokens)
WARMUP = 200


def _inputs(model: FusionModel, rng: np.random.Generator) -> list[tuple]:
    widths = model.manifest["token_dims"]
    windows = []
    for _ in range(N_VARIANTS):
        face = rng.standard_normal(widths["face"]).astype(np.float32) if rng.random() > 0.2 else None
        sides = [
            (rng.standard_normal(widths[k]).astype(np.float32), rng.random(widths[k]) > 0.1)
            if rng.random() > 0.15
            else None
            for k in ("physio", "motion", "motion")
        ]
        windows.append((face, *sides))
    return windows


def time_runtime(onnx_path: Path, n: int) -> dict:
    """Latency of predict and of the bare session run over n calls each; peak RSS of this process."""
    model = FusionModel.load(onnx_path)
    windows = _inputs(model, np.random.default_rng(0))
    for i in range(WARMUP):
        model.predict(*windows[i % N_VARIANTS])
    calls = np.empty(n)
    for i in range(n):
        start = time.perf_counter()
        model.predict(*windows[i % N_VARIANTS])
        calls[i] = time.perf_counter() - start
    widths = model.manifest["token_dims"]
    feeds = {
        name: np.ones((1, w) if w else (1,), np.float32)
        for name, w in input_widths(widths["face"], widths["physio"], widths["motion"]).items()
    }
    sessions = np.empty(n)
    for i in range(n):
        start = time.perf_counter()
        model.session.run(list(OUTPUTS), feeds)
        sessions[i] = time.perf_counter() - start
    return {
        "fusion_p50_ms": float(np.percentile(calls, 50) * 1e3),
        "fusion_p99_ms": float(np.percentile(calls, 99) * 1e3),
        "session_p50_ms": float(np.percentile(sessions, 50) * 1e3),
        "session_p99_ms": float(np.percentile(sessions, 99) * 1e3),
        "calls": n,
        "peak_rss_bytes": peak_rss_bytes(),
        "runtime_imports_torch": "torch" in sys.modules,
    }


def run_benchmark(n: int = 5000) -> dict:
    """Train (timed), export, and time the runtime in a subprocess; returns the figures."""
    from services.estimator.training.export import export_onnx
    from services.estimator.training.synthetic import synthetic_dataset
    from services.estimator.training.train import TrainConfig, train_fusion

    dataset = synthetic_dataset(8, np.random.default_rng(0))
    config = TrainConfig(epochs=3, val_fraction=0.25)
    start = time.perf_counter()
    model = train_fusion(dataset, config)
    train_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fusion.onnx"
        manifest = export_onnx(model, path)
        child = subprocess.run(
            [sys.executable, "-m", "services.estimator.fusion.bench", "--runtime", str(path), str(n)],
            capture_output=True,
            text=True,
            check=True,
        )
    figures = json.loads(child.stdout)
    return figures | {
        "train_s": train_s,
        "train_windows": len(dataset),
        "train_epochs": config.epochs,
        "train_window_epochs_per_s": len(dataset.of_participants(model.split["train"])) * config.epochs / train_s,
        "exporter": manifest["exporter"],
        "parity_max_abs": manifest["parity_max_abs"],
        "trainer_peak_rss_bytes": peak_rss_bytes(),
    }


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--runtime":
        print(json.dumps(time_runtime(Path(sys.argv[2]), int(sys.argv[3]))))
    else:
        print(json.dumps(run_benchmark(int(sys.argv[1]) if len(sys.argv) > 1 else 5000), indent=2))
