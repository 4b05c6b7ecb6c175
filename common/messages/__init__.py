"""Every wire message of ASA (DESIGN.md §3.3: one schema)."""

from common.messages.base import Delivery, Message, message_type, message_types
from common.messages.control import (
    ArmState,
    AssistEvent,
    AssistRequest,
    ControlMode,
    DisplayMessage,
    JointCommand,
    ObjectTarget,
    OperatorStop,
    TargetQuery,
    TargetReply,
    TaskEvent,
)
from common.messages.derived import (
    AffectEstimate,
    FaceToken,
    ModalityAvailability,
    MotionFeatureVector,
    OperatorBaseline,
    PhysioFeatureVector,
)
from common.messages.health import Health
from common.messages.raw import (
    CameraIntrinsics,
    FaceFrame,
    HeartRate,
    ImuBatch,
    PpgBatch,
    RadarVitals,
    RgbdFrame,
    SensorStatus,
)
from common.messages.sim import BleNotification, BleWrite, SelfAnnotation, SerialBytes

__all__ = [
    "AffectEstimate",
    "ArmState",
    "AssistEvent",
    "AssistRequest",
    "BleNotification",
    "BleWrite",
    "CameraIntrinsics",
    "ControlMode",
    "Delivery",
    "DisplayMessage",
    "FaceFrame",
    "FaceToken",
    "Health",
    "HeartRate",
    "ImuBatch",
    "JointCommand",
    "Message",
    "ModalityAvailability",
    "MotionFeatureVector",
    "ObjectTarget",
    "OperatorBaseline",
    "OperatorStop",
    "PhysioFeatureVector",
    "PpgBatch",
    "RadarVitals",
    "RgbdFrame",
    "SelfAnnotation",
    "SensorStatus",
    "SerialBytes",
    "TargetQuery",
    "TargetReply",
    "TaskEvent",
    "message_type",
    "message_types",
]
