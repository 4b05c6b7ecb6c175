"""Face branch of the estimator: detection and tracking, a frozen backbone, attention pooling and CORAL heads.

`FaceEncoder.default().observe(rgb)` gives a per-frame `FaceObservation`; a `FaceWindow` pools the causal
window into the face token [pooled embedding ‖ 16-d context] (paper eq. face-pooling).
"""

from services.estimator.face.backbone import BackboneOutput, FaceBackbone, FerMiniXception, HSEmotionBackbone
from services.estimator.face.encoder import FaceEncoder, FaceObservation
from services.estimator.face.heads import CONTEXT_DIM, STATES, FaceHeads, FaceHeadWeights
from services.estimator.face.tracking import FaceTracker, HaarFaceDetector, TrackerConfig
from services.estimator.face.window import FaceToken, FaceWindow

__all__ = [
    "CONTEXT_DIM",
    "STATES",
    "BackboneOutput",
    "FaceBackbone",
    "FaceEncoder",
    "FaceHeadWeights",
    "FaceHeads",
    "FaceObservation",
    "FaceToken",
    "FaceTracker",
    "FaceWindow",
    "FerMiniXception",
    "HSEmotionBackbone",
    "HaarFaceDetector",
    "TrackerConfig",
]
