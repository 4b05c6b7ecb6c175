"""Where the face-model build puts its artifacts (git-ignored, made by `python -m models.face.build_fer`)."""

from pathlib import Path

BUILD_DIR = Path(__file__).resolve().parent / "build"
FER_ONNX = BUILD_DIR / "fer_mini_xception.onnx"
BUILD_COMMAND = "python -m models.face.build_fer"


def manifest_path(onnx_path: Path) -> Path:
    """The JSON manifest that sits beside a built ONNX file."""
    return onnx_path.with_suffix(".json")
