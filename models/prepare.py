"""`python -m models.prepare`: builds the model files the services load, skipping what is already built.

Run by deploy/up.sh and deploy/test.sh. Each step is idempotent and prints one line.
"""

from __future__ import annotations

import sys

STEPS: tuple[tuple[str, str], ...] = (  # (description, "module:function") — each returns a status line
    ("default face backbone (fer mini-Xception → ONNX)", "models.face.build_fer:prepare"),
)


def main() -> int:
    import importlib

    for description, target in STEPS:
        module, _, attr = target.partition(":")
        status = getattr(importlib.import_module(module), attr)()
        print(f"models: {description}: {status}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
