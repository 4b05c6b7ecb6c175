"""The causal window of per-frame face embeddings, and the face token it gives at event time t."""

from collections import deque
from dataclasses import dataclass

import numpy as np

from services.estimator.face.encoder import FaceObservation
from services.estimator.face.heads import CONTEXT_DIM, FaceHeads

NS = 1_000_000_000


@dataclass(frozen=True)
class FaceToken:
    """[pooled embedding ‖ 16-d context] (zeros when unavailable), the context alone, availability and the
    number of frames pooled."""

    vector: np.ndarray
    context: np.ndarray
    available: bool
    frames: int


class FaceWindow:
    """Frames with t − horizon < t_j ≤ t, at most `max_frames` held (oldest dropped first, so memory stays
    bounded). The token is unavailable when the window is empty or its newest frame is older than
    `stale_after_s`."""

    def __init__(
        self, heads: FaceHeads, horizon_s: float = 2.0, max_frames: int = 64, stale_after_s: float = 0.5
    ) -> None:
        if horizon_s <= 0 or max_frames < 1 or stale_after_s <= 0:
            raise ValueError("face window needs horizon_s > 0, max_frames ≥ 1 and stale_after_s > 0")
        self.heads = heads
        self.horizon_ns = round(horizon_s * NS)
        self.stale_ns = round(stale_after_s * NS)
        self._frames: deque[tuple[int, np.ndarray, float]] = deque(maxlen=max_frames)

    def __len__(self) -> int:
        return len(self._frames)

    def clear(self) -> None:
        """Drop every frame."""
        self._frames.clear()

    def push(self, t_ns: int, observation: FaceObservation) -> None:
        """Add a frame observed at event time `t_ns`. A time earlier than the newest frame (a replay seek or a
        clock jump) restarts the window rather than mixing two timelines."""
        embedding = np.asarray(observation.embedding, np.float32)
        dim = self.heads.weights.embedding_dim
        if embedding.shape != (dim,):
            raise ValueError(f"face embedding has shape {embedding.shape}, the heads take ({dim},)")
        if self._frames and t_ns < self._frames[-1][0]:
            self._frames.clear()
        self._frames.append((t_ns, embedding, observation.happiness))

    def token(self, t_ns: int) -> FaceToken:
        """The face token at event time `t_ns`, pooling only frames at or before it. Queries are expected in
        non-decreasing time: frames that fall out of this window are dropped for good."""
        while self._frames and self._frames[0][0] <= t_ns - self.horizon_ns:
            self._frames.popleft()
        frames = [f for f in self._frames if f[0] <= t_ns]
        if not frames or t_ns - frames[-1][0] > self.stale_ns:
            zeros = np.zeros(self.heads.token_dim, np.float32)
            return FaceToken(zeros, zeros[-CONTEXT_DIM:], available=False, frames=len(frames))
        h = np.stack([f[1] for f in frames])
        vector, context = self.heads.token(h, np.array([f[2] for f in frames], np.float32))
        return FaceToken(vector, context, available=True, frames=len(frames))
