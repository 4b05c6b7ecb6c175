"""Simulated, learnable training data: pilot fusion windows and EmoWear-like physiology windows.

A fixed synthetic world (seeded by WORLD_SEED, the same in every call) gives each affect state a latent
u_s = [valence, arousal, 6 state-specific dims] and each modality a linear read-out W_k; the `rng` argument
draws participants, trials, episodes, noise and dropouts. A window's modality-k features are
  x = centre_k + scale_k ⊙ (g_k W_k u_s + δ_p,k + ε),  ε ~ N(0, 1),  δ_p,k ~ N(0, 0.4²) per participant,
in raw units of very different size (the standardisation in the graph must cope). EmoWear-like windows use only
the valence–arousal columns of the same physiology read-out, so pretraining on them transfers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.labels import AFFECT_STATES, SIDES
from services.estimator.face.heads import CONTEXT_DIM
from services.estimator.motion import MOTION_FEATURE_NAMES
from services.estimator.physio import PHYSIO_FEATURE_NAMES
from services.estimator.training.dataset import FusionDataset
from services.estimator.training.emowear import EmoWearWindows

WORLD_SEED = 20240611
SYNTHETIC_BACKBONE = "synthetic"
FER_EMBEDDING_DIM = 128  # the default face backbone's width; the synthetic face token mimics its size
LATENT_DIM = 8
# (valence, arousal) per state, AFFECT_STATES order
STATE_VA = np.array([(0.0, 0.0), (0.3, 0.5), (0.9, 0.6), (-0.3, -0.9), (-0.8, 0.6), (-0.6, 0.9), (-0.8, -0.5)])
STATE_PRIOR = np.array([0.24, 0.24, 0.1, 0.1, 0.12, 0.1, 0.1])
GAIN = {"face": 0.3, "physio": 0.25, "motion": 0.2}
PARTICIPANT_SD = 0.4
MISSING = {"face": 0.2, "physio": 0.15, "motion_side": 0.1, "feature": 0.08}


@dataclass(frozen=True)
class _Readout:
    W: np.ndarray  # (n, LATENT_DIM)
    centre: np.ndarray
    scale: np.ndarray

    def __call__(self, u: np.ndarray, gain: float, offset: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        clean = gain * u @ self.W.T + offset
        return (self.centre + self.scale * (clean + rng.standard_normal(clean.shape))).astype(np.float32)


def _world(face_dim: int) -> tuple[np.ndarray, dict[str, _Readout]]:
    rng = np.random.default_rng(WORLD_SEED)
    latent = np.column_stack([STATE_VA, 0.8 * rng.standard_normal((len(AFFECT_STATES), LATENT_DIM - 2))])
    sizes = {"face": face_dim, "physio": len(PHYSIO_FEATURE_NAMES), "motion": len(MOTION_FEATURE_NAMES)}
    readouts = {}
    for name, n in sizes.items():
        w = rng.standard_normal((n, LATENT_DIM)) / np.sqrt(LATENT_DIM) * 2.0
        readouts[name] = _Readout(w, rng.uniform(-50.0, 100.0, n), 10.0 ** rng.uniform(-1.0, 1.7, n))
    return latent, readouts


def _masks(rng: np.random.Generator, shape: tuple[int, ...], token_missing: float) -> np.ndarray:
    """Feature masks: a whole token missing with `token_missing`, single features with MISSING['feature']."""
    mask = rng.random(shape) >= MISSING["feature"]
    return mask & (rng.random(shape[:-1]) >= token_missing)[..., None]


def _episodes(rng: np.random.Generator, n: int) -> list[tuple[int, int, int, int]]:
    """(participant, trial, episode, state) for every window of n participants with uneven amounts of data."""
    rows = []
    for p in range(n):
        prior = rng.dirichlet(40 * STATE_PRIOR)
        for t in range(int(rng.integers(2, 5))):
            for e in range(int(rng.integers(3, 7))):
                state = int(rng.choice(len(AFFECT_STATES), p=prior))
                rows += [(p, t, e, state)] * int(rng.integers(4, 17))
    return rows


def synthetic_dataset(
    n_participants: int, rng: np.random.Generator, face_embedding_dim: int = FER_EMBEDDING_DIM
) -> FusionDataset:
    """Learnable pilot windows: state-dependent features with participant offsets and realistic dropouts."""
    if n_participants < 1:
        raise ValueError(f"synthetic dataset needs at least 1 participant, got {n_participants}")
    face_dim = face_embedding_dim + CONTEXT_DIM
    latent, readouts = _world(face_dim)
    rows = np.array(_episodes(rng, n_participants))
    p, state = rows[:, 0], rows[:, 3]
    u = latent[state]
    n = len(rows)
    offsets = {k: rng.normal(0.0, PARTICIPANT_SD, (n_participants, r.W.shape[0])) for k, r in readouts.items()}
    face = readouts["face"](u, GAIN["face"], offsets["face"][p], rng)
    physio = readouts["physio"](u, GAIN["physio"], offsets["physio"][p], rng)
    motion = np.stack([readouts["motion"](u, GAIN["motion"], offsets["motion"][p], rng) for _ in SIDES], axis=1)
    face_available = rng.random(n) >= MISSING["face"]
    physio_mask = _masks(rng, physio.shape, MISSING["physio"])
    motion_mask = _masks(rng, motion.shape, MISSING["motion_side"])
    return FusionDataset(
        face=np.where(face_available[:, None], face, 0.0),
        face_available=face_available,
        physio=np.where(physio_mask, physio, 0.0),
        physio_mask=physio_mask,
        motion=np.where(motion_mask, motion, 0.0),
        motion_mask=motion_mask,
        state=state,
        participant=np.array([f"S{i:02d}" for i in p]),
        trial=np.array([f"trial{i}" for i in rows[:, 1]]),
        episode=np.array([f"episode{i}" for i in rows[:, 2]]),
        physio_names=PHYSIO_FEATURE_NAMES,
        motion_names=MOTION_FEATURE_NAMES,
        backbone=SYNTHETIC_BACKBONE,
        description=f"synthetic: {n_participants} participants, {n} windows (world seed {WORLD_SEED})",
    )


def synthetic_emowear(
    n_participants: int, rng: np.random.Generator, windows_per_participant: int = 80
) -> EmoWearWindows:
    """EmoWear-like physiology windows: SAM valence/arousal (1–9) and the matching physiology features."""
    _, readouts = _world(FER_EMBEDDING_DIM + CONTEXT_DIM)
    physio = readouts["physio"]
    n = n_participants * windows_per_participant
    participant = np.repeat(np.arange(n_participants), windows_per_participant)
    va = rng.uniform(-1.0, 1.0, (n, 2))
    u = np.column_stack([va, np.zeros((n, LATENT_DIM - 2))])
    offsets = rng.normal(0.0, PARTICIPANT_SD, (n_participants, physio.W.shape[0]))
    values = physio(u, GAIN["physio"], offsets[participant], rng)
    mask = _masks(rng, values.shape, 0.0)
    sam = np.clip(np.rint(5.0 + 4.0 * va), 1, 9)
    return EmoWearWindows(
        physio=np.where(mask, values, 0.0),
        physio_mask=mask,
        valence=sam[:, 0],
        arousal=sam[:, 1],
        participant=np.array([f"E{i:02d}" for i in participant]),
        sequence=np.array([f"seq{i // 10}" for i in range(n)]),
        physio_names=PHYSIO_FEATURE_NAMES,
        description=f"synthetic EmoWear: {n_participants} participants, {n} windows (world seed {WORLD_SEED})",
    )
