"""Labelled fusion windows: face token (or absent), physiology and per-side motion features with masks, the
7-state label, and the participant / trial / episode each window belongs to.

Availability follows the masks: the physiology token is available when any physiology feature is observed, a
forearm when any of its motion features is; the face token has its own flag (the face pipeline says when it
has a face). Masked entries carry 0.0, as the feature extractors write them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from common.labels import AFFECT_STATES, SIDES


@dataclass(frozen=True)
class FusionDataset:
    """N windows; `motion`/`motion_mask` are (N, 2, N_M) in SIDES order (left, right); `state` indexes
    AFFECT_STATES; `trial` is unique within a participant and `episode` within a trial."""

    face: np.ndarray  # (N, D_F) float32
    face_available: np.ndarray  # (N,) bool
    physio: np.ndarray  # (N, N_P) float32
    physio_mask: np.ndarray  # (N, N_P) bool
    motion: np.ndarray  # (N, 2, N_M) float32
    motion_mask: np.ndarray  # (N, 2, N_M) bool
    state: np.ndarray  # (N,) int64
    participant: np.ndarray  # (N,) str
    trial: np.ndarray  # (N,) str
    episode: np.ndarray  # (N,) str
    physio_names: tuple[str, ...]
    motion_names: tuple[str, ...]
    backbone: str
    description: str

    def __post_init__(self) -> None:
        dtypes = {"face": np.float32, "physio": np.float32, "motion": np.float32, "state": np.int64}
        dtypes |= dict.fromkeys(("face_available", "physio_mask", "motion_mask"), bool)
        for name, dtype in dtypes.items():
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=dtype))
        for name in ("participant", "trial", "episode"):
            object.__setattr__(self, name, np.asarray(getattr(self, name)).astype(str))
        n, n_p, n_m = len(self.state), len(self.physio_names), len(self.motion_names)
        expected = {
            "face": (n, self.face.shape[1] if self.face.ndim == 2 else -1),
            "face_available": (n,),
            "physio": (n, n_p),
            "physio_mask": (n, n_p),
            "motion": (n, len(SIDES), n_m),
            "motion_mask": (n, len(SIDES), n_m),
            "participant": (n,),
            "trial": (n,),
            "episode": (n,),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"fusion dataset: {name} has shape {getattr(self, name).shape}, expected {shape}")
        if n and (self.state.min() < 0 or self.state.max() >= len(AFFECT_STATES)):
            raise ValueError(f"fusion dataset: state indices must lie in 0..{len(AFFECT_STATES) - 1}")
        for name, mask in (("face", self.face_available[:, None]), ("physio", self.physio_mask)):
            _check_finite(name, getattr(self, name), mask)
        _check_finite("motion", self.motion, self.motion_mask)

    def __len__(self) -> int:
        return len(self.state)

    @property
    def face_dim(self) -> int:
        """D_F, the face token width."""
        return self.face.shape[1]

    @property
    def availability(self) -> np.ndarray:
        """(N, 4) bool: face, physio, motion_left, motion_right (the contract's availability inputs)."""
        sides = self.motion_mask.any(axis=2)
        return np.column_stack([self.face_available, self.physio_mask.any(axis=1), sides[:, 0], sides[:, 1]])

    def participants(self) -> list[str]:
        """Participant ids, sorted."""
        return sorted(set(self.participant.tolist()))

    def subset(self, rows: np.ndarray) -> FusionDataset:
        """The windows at `rows` (indices or a boolean mask)."""
        per_window = {
            f.name: getattr(self, f.name)[rows] for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)
        }
        return replace(self, **per_window)

    def of_participants(self, ids: list[str]) -> FusionDataset:
        """The windows of these participants."""
        return self.subset(np.isin(self.participant, ids))


def _check_finite(name: str, values: np.ndarray, observed: np.ndarray) -> None:
    bad = ~np.isfinite(values) & np.broadcast_to(observed, values.shape)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise ValueError(f"fusion dataset: {name} has {int(bad.sum())} non-finite observed values (first in row {row})")
