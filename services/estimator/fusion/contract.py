"""The fusion model's ONNX contract, shared by the exporter (torch) and the runtime (numpy + onnxruntime).

Inputs (float32, batch axis first, named "batch"):
  face (B, D_F)                       face token [pooled embedding ‖ 16-d context], raw (standardised in the graph)
  physio (B, N_P), physio_mask        16 physiology features and their 0/1 mask
  motion_left (B, N_M), motion_left_mask, motion_right (B, N_M), motion_right_mask
  a_face, a_physio, a_motion_left, a_motion_right (B,)   hard availability a ∈ {0, 1}; a_motion = max(a_L, a_R)
Outputs (float32):
  p_states (B, 7)       softmax over AFFECT_STATES       (eq. causal-output)
  r_categories (B, 3)   softmax over AFFECT_CATEGORIES   (eq. causal-output)
  attention (B, H, 3)   β per head over the tokens (face, physio, motion)   (eq. masked-fusion)
The manifest (JSON) sits beside the .onnx with the same stem.
"""

from __future__ import annotations

from pathlib import Path

FORMAT_VERSION = 1
FEATURE_INPUTS: tuple[str, ...] = (
    "face",
    "physio",
    "physio_mask",
    "motion_left",
    "motion_left_mask",
    "motion_right",
    "motion_right_mask",
)
AVAILABILITY_INPUTS: tuple[str, ...] = ("a_face", "a_physio", "a_motion_left", "a_motion_right")
INPUTS: tuple[str, ...] = FEATURE_INPUTS + AVAILABILITY_INPUTS
OUTPUTS: tuple[str, ...] = ("p_states", "r_categories", "attention")
TOKENS: tuple[str, ...] = ("face", "physio", "motion")
MASK_BIAS = -1e9  # a finite "−∞" for absent tokens: exp underflows to exactly 0 and nothing turns NaN


def manifest_path(onnx_path: Path) -> Path:
    """The JSON manifest beside an exported fusion model."""
    return Path(onnx_path).with_suffix(".json")


def input_widths(face_dim: int, physio_dim: int, motion_dim: int) -> dict[str, int]:
    """Width of every input's second axis (0 for the (B,) availability inputs)."""
    widths = {"face": face_dim, "physio": physio_dim, "physio_mask": physio_dim}
    for side in ("left", "right"):
        widths[f"motion_{side}"] = widths[f"motion_{side}_mask"] = motion_dim
    return widths | dict.fromkeys(AVAILABILITY_INPUTS, 0)
