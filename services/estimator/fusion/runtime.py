"""Fusion inference in ONNX Runtime on the CPU (numpy + onnxruntime only; no torch on the estimator box).

`FusionModel.load(path)` reads the manifest beside the .onnx, checks it against the graph and, where the caller
says what it feeds, against the caller's feature names, face width and backbone. `predict` takes one window:
the face token (or None), physiology (values, mask) (or None), and each forearm's motion (values, mask) (or
None). A token is available when given with at least one observed feature (the face token when given); masked
entries are ignored whatever they hold. With no token available the graph is not run: the estimate is
"unavailable" with uniform distributions (a softmax over all-masked tokens means nothing).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnxruntime as ort

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES
from services.estimator.fusion.contract import FORMAT_VERSION, INPUTS, OUTPUTS, TOKENS, input_widths, manifest_path

Features = tuple[np.ndarray, np.ndarray]  # (values, mask), both (N,), in the manifest's feature order
_UNIFORM_P = np.full(len(AFFECT_STATES), 1.0 / len(AFFECT_STATES), np.float32)
_UNIFORM_R = np.full(len(AFFECT_CATEGORIES), 1.0 / len(AFFECT_CATEGORIES), np.float32)


@dataclass(frozen=True)
class FusionOutput:
    """p̂ over AFFECT_STATES, r̂ over AFFECT_CATEGORIES (eq. causal-output), whether any token was available,
    β (H, 3) per head over TOKENS (eq. masked-fusion; None when unavailable), and which tokens took part."""

    p_states: np.ndarray
    r_categories: np.ndarray
    available: bool
    attention: np.ndarray | None
    tokens: dict[str, bool]


def _session(path: Path) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])


def _expect(what: str, actual: object, expected: object, path: Path) -> None:
    if actual != expected:
        raise ValueError(f"{path}: {what} is {actual}, expected {expected}")


def _validate_manifest(manifest: dict, path: Path, meta_path: Path) -> None:
    _expect("manifest format_version", manifest.get("format_version"), FORMAT_VERSION, meta_path)
    _expect("onnx sha256", hashlib.sha256(path.read_bytes()).hexdigest(), manifest["onnx_sha256"], path)
    _expect("state order", tuple(manifest["states"]), AFFECT_STATES, meta_path)
    _expect("category order", tuple(manifest["categories"]), AFFECT_CATEGORIES, meta_path)
    _expect("token order", tuple(manifest["tokens"]), TOKENS, meta_path)
    dims = manifest["token_dims"]
    _expect("physio feature count", len(manifest["physio_feature_names"]), dims["physio"], meta_path)
    _expect("motion feature count", len(manifest["motion_feature_names"]), dims["motion"], meta_path)


def _validate_graph(session: ort.InferenceSession, manifest: dict, path: Path) -> None:
    dims = manifest["token_dims"]
    graph_inputs = {i.name: i.shape[1:] for i in session.get_inputs()}
    _expect("graph inputs", sorted(graph_inputs), sorted(INPUTS), path)
    for name, width in input_widths(dims["face"], dims["physio"], dims["motion"]).items():
        _expect(f"input {name!r} width", graph_inputs[name], [width] if width else [], path)
    _expect("graph outputs", [o.name for o in session.get_outputs()], list(OUTPUTS), path)


class FusionModel:
    """One exported fusion model in an ONNX Runtime session (one thread), with batch-1 input buffers reused."""

    def __init__(self, session: ort.InferenceSession, manifest: dict, path: Path) -> None:
        self.session = session
        self.manifest = manifest
        self.path = path
        dims = manifest["token_dims"]
        self._widths = input_widths(dims["face"], dims["physio"], dims["motion"])
        self._feeds = {n: np.zeros((1, w) if w else (1,), np.float32) for n, w in self._widths.items()}
        self._outputs = list(OUTPUTS)

    @classmethod
    def load(
        cls,
        path: Path,
        *,
        physio_names: tuple[str, ...] | None = None,
        motion_names: tuple[str, ...] | None = None,
        face_dim: int | None = None,
        backbone: str | None = None,
    ) -> FusionModel:
        """Open `path` (.onnx) and validate it against its manifest and, where given, the caller's inputs."""
        path = Path(path)
        meta_path = manifest_path(path)
        for required in (path, meta_path):
            if not required.is_file():
                raise FileNotFoundError(f"fusion model file {required} not found; make one with `asa train`")
        manifest = json.loads(meta_path.read_text())
        _validate_manifest(manifest, path, meta_path)
        caller = {
            "physio feature names": (None if physio_names is None else list(physio_names), "physio_feature_names"),
            "motion feature names": (None if motion_names is None else list(motion_names), "motion_feature_names"),
            "face backbone": (backbone, "backbone"),
        }
        for what, (given, key) in caller.items():
            if given is not None:
                _expect(f"the model's {what}", manifest[key], given, path)
        if face_dim is not None:
            _expect("the model's face token width", manifest["token_dims"]["face"], face_dim, path)
        session = _session(path)
        _validate_graph(session, manifest, path)
        return cls(session, manifest, path)

    @property
    def model_id(self) -> str:
        """The manifest's model id (from the ONNX file's hash)."""
        return self.manifest["model_id"]

    def _set_features(self, name: str, features: Features | None) -> bool:
        values_buf, mask_buf = self._feeds[name][0], self._feeds[f"{name}_mask"][0]
        values_buf.fill(0.0)
        if features is None:
            mask_buf.fill(0.0)
            return False
        values, mask = np.asarray(features[0], np.float32), np.asarray(features[1], bool)
        width = self._widths[name]
        if values.shape != (width,) or mask.shape != (width,):
            raise ValueError(f"{name}: values and mask must both be ({width},), got {values.shape} and {mask.shape}")
        np.copyto(values_buf, values, where=mask)
        mask_buf[:] = mask
        if not np.isfinite(values_buf).all():
            bad = np.flatnonzero(~np.isfinite(values_buf)).tolist()
            raise ValueError(f"{name}: observed features at {bad} are not finite; mask them instead")
        return bool(mask.any())

    def _set_face(self, face_token: np.ndarray | None) -> bool:
        buf = self._feeds["face"][0]
        if face_token is None:
            buf.fill(0.0)
            return False
        token = np.asarray(face_token, np.float32)
        if token.shape != buf.shape:
            raise ValueError(f"face token must be {buf.shape}, got {token.shape}")
        if not np.isfinite(token).all():
            raise ValueError("face token has non-finite values; pass None when the face is unavailable")
        buf[:] = token
        return True

    def predict(
        self,
        face_token: np.ndarray | None,
        physio: Features | None,
        motion_left: Features | None,
        motion_right: Features | None,
    ) -> FusionOutput:
        """The fused estimate of one window (module docstring for what counts as available)."""
        available = {
            "a_face": self._set_face(face_token),
            "a_physio": self._set_features("physio", physio),
            "a_motion_left": self._set_features("motion_left", motion_left),
            "a_motion_right": self._set_features("motion_right", motion_right),
        }
        for name, a in available.items():
            self._feeds[name][0] = 1.0 if a else 0.0
        tokens = {
            "face": available["a_face"],
            "physio": available["a_physio"],
            "motion": available["a_motion_left"] or available["a_motion_right"],
        }
        if not any(tokens.values()):
            return FusionOutput(_UNIFORM_P.copy(), _UNIFORM_R.copy(), False, None, tokens)
        p, r, beta = self.session.run(self._outputs, self._feeds)
        return FusionOutput(p[0], r[0], True, beta[0], tokens)
