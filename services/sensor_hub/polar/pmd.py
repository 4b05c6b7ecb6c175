"""Public seam of the Polar Measurement Data protocol: data-frame decoding and the control point.

`decode_data_frame` turns one PMD data notification into timestamped samples in the SDK's units; the
control-point builders and parsers speak the request/indication side. Everything here is pure: bytes in,
typed results out, `PmdDecodeError` for malformed input.
"""

from services.sensor_hub.polar.control import (
    ControlPointOp,
    ControlPointResponse,
    ControlPointStatus,
    MeasurementSettings,
    MeasurementStopped,
    SettingType,
    encode_settings,
    get_settings_request,
    parse_control_point_indication,
    parse_features,
    parse_settings,
    sdk_mode_start_request,
    sdk_mode_stop_request,
    start_request,
    status_name,
    stop_request,
)
from services.sensor_hub.polar.delta import decode_delta_samples, decode_raw_samples, unpack_deltas
from services.sensor_hub.polar.frames import FrameHeader, PmdFrame, decode_data_frame, parse_frame_header
from services.sensor_hub.polar.heart_rate import (
    HeartRateDecodeError,
    HeartRateMeasurement,
    parse_heart_rate_measurement,
)
from services.sensor_hub.polar.protocol import (
    HEART_RATE_MEASUREMENT_UUID,
    MIN_PPG_MTU,
    PMD_CONTROL_POINT_UUID,
    PMD_DATA_UUID,
    PMD_SERVICE_UUID,
    MeasurementType,
    PmdDecodeError,
    StreamKind,
)
from services.sensor_hub.polar.timestamps import sample_timestamps

__all__ = [
    "HEART_RATE_MEASUREMENT_UUID",
    "MIN_PPG_MTU",
    "PMD_CONTROL_POINT_UUID",
    "PMD_DATA_UUID",
    "PMD_SERVICE_UUID",
    "ControlPointOp",
    "ControlPointResponse",
    "ControlPointStatus",
    "FrameHeader",
    "HeartRateDecodeError",
    "HeartRateMeasurement",
    "MeasurementSettings",
    "MeasurementStopped",
    "MeasurementType",
    "PmdDecodeError",
    "PmdFrame",
    "SettingType",
    "StreamKind",
    "decode_data_frame",
    "decode_delta_samples",
    "decode_raw_samples",
    "encode_settings",
    "get_settings_request",
    "parse_control_point_indication",
    "parse_features",
    "parse_frame_header",
    "parse_heart_rate_measurement",
    "parse_settings",
    "sample_timestamps",
    "sdk_mode_start_request",
    "sdk_mode_stop_request",
    "start_request",
    "status_name",
    "stop_request",
    "unpack_deltas",
]
