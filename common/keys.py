"""Every key expression of ASA, built here and nowhere else (DESIGN.md §3.3).

All keys live under `asa/<site>/`. Raw sensor samples are under `raw/`, so access control can give that
subtree to the sensor hub alone; arm commands, modes and assist requests are under `arm/` and `assist/`.
The table in README.md lists them.
"""

from __future__ import annotations

import re

_SEGMENT = re.compile(r"^[A-Za-z0-9_.\-]+$")
WILD = "*"


def _seg(value: str, what: str) -> str:
    value = str(value)
    if value == WILD or _SEGMENT.match(value):
        return value
    raise ValueError(f"invalid {what} {value!r} in a key: use letters, digits, '_', '-', '.' (or '*')")


def root(site: str) -> str:
    """`asa/<site>`; subscribe to `root(site) + '/**'` for everything."""
    return f"asa/{_seg(site, 'site')}"


def everything(site: str) -> str:
    return f"{root(site)}/**"


# raw samples (sensor hub)
def ppg(site: str, side: str) -> str:
    return f"{root(site)}/raw/ppg/{_seg(side, 'side')}"


def imu(site: str, side: str, sensor: str) -> str:
    return f"{root(site)}/raw/imu/{_seg(side, 'side')}/{_seg(sensor, 'IMU sensor')}"


def heart_rate(site: str, side: str) -> str:
    return f"{root(site)}/raw/hr/{_seg(side, 'side')}"


def radar(site: str) -> str:
    return f"{root(site)}/raw/radar"


def face_frame(site: str) -> str:
    return f"{root(site)}/raw/face"


def rgbd(site: str, camera: str) -> str:
    return f"{root(site)}/raw/rgbd/{_seg(camera, 'camera')}"


def raw_all(site: str) -> str:
    return f"{root(site)}/raw/**"


def sensor_status(site: str, device: str) -> str:
    return f"{root(site)}/sensor/{_seg(device, 'device')}/status"


# derived data (estimator)
def physio_features(site: str, operator: str) -> str:
    return f"{root(site)}/features/{_seg(operator, 'operator')}/physio"


def motion_features(site: str, operator: str, side: str) -> str:
    return f"{root(site)}/features/{_seg(operator, 'operator')}/motion/{_seg(side, 'side')}"


def face_token(site: str, operator: str) -> str:
    return f"{root(site)}/features/{_seg(operator, 'operator')}/face"


def affect(site: str, operator: str) -> str:
    return f"{root(site)}/affect/{_seg(operator, 'operator')}"


# task and assistance (simulator / experimenter console, coordinator)
def task_events(site: str) -> str:
    return f"{root(site)}/task/events"


def assist_request(site: str, pair: str) -> str:
    return f"{root(site)}/assist/{_seg(pair, 'pair')}/request"


def assist_episode(site: str, pair: str) -> str:
    return f"{root(site)}/assist/{_seg(pair, 'pair')}/episode"


# arms (arm controller)
def arm_state(site: str, pair: str, role: str) -> str:
    return f"{root(site)}/arm/{_seg(pair, 'pair')}/{_seg(role, 'arm role')}/state"


def joint_command(site: str, pair: str, role: str) -> str:
    return f"{root(site)}/arm/{_seg(pair, 'pair')}/{_seg(role, 'arm role')}/command"


def control_mode(site: str, pair: str) -> str:
    return f"{root(site)}/arm/{_seg(pair, 'pair')}/mode"


# operator station
def operator_stop(site: str) -> str:
    return f"{root(site)}/operator/stop"


def operator_display(site: str) -> str:
    return f"{root(site)}/operator/display"


# perception box
def object_target(site: str, object_name: str, pair: str) -> str:
    return f"{root(site)}/perception/target/{_seg(object_name, 'object')}/{_seg(pair, 'pair')}"


def target_query(site: str, object_name: str, pair: str) -> str:
    """Queryable: the latest target of an object in a pair's frame, with its age or a refusal."""
    return f"{root(site)}/perception/latest/{_seg(object_name, 'object')}/{_seg(pair, 'pair')}"


# service health
def liveliness(site: str, service: str) -> str:
    """The liveliness token a service holds while it runs."""
    return f"{root(site)}/health/{_seg(service, 'service')}"


def health(site: str, service: str) -> str:
    """Periodic Health messages of a service."""
    return f"{root(site)}/health/{_seg(service, 'service')}/report"


# simulator hardware links (what a real device's cable carries, for the sim drivers)
def sim_arm_joints(site: str, pair: str, role: str) -> str:
    return f"{root(site)}/sim/arm/{_seg(pair, 'pair')}/{_seg(role, 'arm role')}/joints"


def sim_arm_target(site: str, pair: str, role: str) -> str:
    return f"{root(site)}/sim/arm/{_seg(pair, 'pair')}/{_seg(role, 'arm role')}/target"


def sim_ble(site: str, device: str, direction: str) -> str:
    """A simulated BLE link: direction `notify` (peripheral → central) or `write` (central → peripheral)."""
    return f"{root(site)}/sim/ble/{_seg(device, 'device')}/{_seg(direction, 'direction')}"


def sim_serial(site: str, device: str) -> str:
    return f"{root(site)}/sim/serial/{_seg(device, 'device')}"


def sim_face_camera(site: str) -> str:
    return f"{root(site)}/sim/camera/face"


def sim_rgbd_camera(site: str, camera: str) -> str:
    return f"{root(site)}/sim/camera/rgbd/{_seg(camera, 'camera')}"


def annotations(site: str) -> str:
    return f"{root(site)}/study/annotations"


def operator_baseline(site: str, operator: str) -> str:
    return f"{root(site)}/study/baseline/{_seg(operator, 'operator')}"


def sim_control(site: str) -> str:
    return f"{root(site)}/sim/control"


def key_table(site: str = "<site>") -> list[tuple[str, str, str]]:
    """(key, message, publisher) rows for README's table; `site` is left symbolic by default."""
    s = "SITE"
    rows = [
        (ppg(s, "SIDE"), "PpgBatch", "sensor_hub"),
        (imu(s, "SIDE", "SENSOR"), "ImuBatch", "sensor_hub"),
        (heart_rate(s, "SIDE"), "HeartRate", "sensor_hub"),
        (radar(s), "RadarVitals", "sensor_hub"),
        (face_frame(s), "FaceFrame", "sensor_hub"),
        (rgbd(s, "CAMERA"), "RgbdFrame", "perception (camera driver)"),
        (sensor_status(s, "DEVICE"), "SensorStatus", "sensor_hub, perception"),
        (physio_features(s, "OPERATOR"), "PhysioFeatureVector", "estimator"),
        (motion_features(s, "OPERATOR", "SIDE"), "MotionFeatureVector", "estimator"),
        (face_token(s, "OPERATOR"), "FaceToken", "estimator"),
        (affect(s, "OPERATOR"), "AffectEstimate", "estimator"),
        (task_events(s), "TaskEvent", "sim / experimenter console"),
        (assist_request(s, "PAIR"), "AssistRequest", "coordinator"),
        (assist_episode(s, "PAIR"), "AssistEvent", "coordinator, arm_controller"),
        (arm_state(s, "PAIR", "ROLE"), "ArmState", "arm_controller"),
        (joint_command(s, "PAIR", "ROLE"), "JointCommand", "arm_controller"),
        (control_mode(s, "PAIR"), "ControlMode", "arm_controller"),
        (operator_stop(s), "OperatorStop", "any operator/safety source"),
        (operator_display(s), "DisplayMessage", "coordinator"),
        (object_target(s, "OBJECT", "PAIR"), "ObjectTarget", "perception"),
        (target_query(s, "OBJECT", "PAIR"), "TargetQuery → TargetReply (queryable)", "perception"),
        (liveliness(s, "SERVICE"), "liveliness token", "every service"),
        (health(s, "SERVICE"), "Health", "every service"),
        (annotations(s), "SelfAnnotation", "annotation tool, simulator"),
        (operator_baseline(s, "OPERATOR"), "OperatorBaseline", "session runner"),
        (sim_arm_joints(s, "PAIR", "ROLE"), "ArmState (simulated arm's encoders)", "sim"),
        (sim_arm_target(s, "PAIR", "ROLE"), "JointCommand (to the simulated arm)", "arm_controller (sim backend)"),
        (sim_ble(s, "DEVICE", "DIRECTION"), "BleNotification / BleWrite", "sim / sensor_hub (sim BLE)"),
        (sim_serial(s, "DEVICE"), "SerialBytes (LD6002 UART)", "sim"),
        (sim_face_camera(s), "FaceFrame (simulated face camera, one-channel JPEG: the synthetic face is grey)", "sim"),
        (sim_rgbd_camera(s, "CAMERA"), "RgbdFrame (simulated overhead camera)", "sim"),
    ]
    return [(k.replace("SITE", site), m, p) for k, m, p in rows]
