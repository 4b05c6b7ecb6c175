"""PiPER URDF against its DH table, and the top-down IK.

Top-down reach of the PiPER (firmware joint limits, TCP 0.226 m beyond the wrist centre, j5 ±70°): the tool
can point straight down only where the forearm slopes at least 20° below horizontal, so the TCP must be at
most about 0.11 m above the base plane. At 0.00–0.03 m it reaches radii ≈ 0.08–0.45 m from the base axis,
at 0.06 m ≈ 0.08–0.40 m, at 0.10 m ≈ 0.16–0.32 m; nothing top-down above ≈ 0.115 m, below the mounting
plane, inside the base column (r < 0.07 m) or behind the base beyond joint 1's ±150°.
"""

import numpy as np
import pytest

import models.piper as piper
from services.arm_controller.kinematics import ArmKinematics
from services.arm_controller.top_down_ik import tool_yaw

# Modified DH (Craig): link i's frame follows from frame i−1 by
#   T = RotX(α_{i−1}) · TransX(a_{i−1}) · RotZ(θ_i) · TransZ(d_i),  θ_i = q_i + offset_i,
# with the table rows indexed i−1 = 0…5 (so α[0], a[0] belong to joint 1). Positive q_i turns about +z_i
# for every joint, j4 and j6 included; the TCP is TransZ(0.13503) beyond frame 6.
DH_A = np.array([0.0, 0.0, 285.03, -21.98, 0.0, 0.0]) / 1000.0
DH_ALPHA = np.array([0.0, -np.pi / 2, 0.0, np.pi / 2, -np.pi / 2, np.pi / 2])
DH_D = np.array([123.0, 0.0, 0.0, 250.75, 0.0, 91.0]) / 1000.0
DH_OFFSET = np.radians([0.0, -172.22, -102.78, 0.0, 0.0, 0.0])
TCP_DEPTH = 0.13503
URDF_LOWER = np.array([-2.618, 0.0, -2.967, -1.832, -1.22, -3.14])
URDF_UPPER = np.array([2.618, 3.14, 0.0, 1.832, 1.22, 3.14])


def _rot_x(a: float) -> np.ndarray:
    T = np.eye(4)
    T[1:3, 1:3] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return T


def _rot_z(a: float) -> np.ndarray:
    T = np.eye(4)
    T[0:2, 0:2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return T


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """Base-frame poses of DH frames 1…6 and the TCP."""
    frames, T = [], np.eye(4)
    for i in range(6):
        T = T @ _rot_x(DH_ALPHA[i]) @ _trans(DH_A[i], 0, 0) @ _rot_z(q[i] + DH_OFFSET[i]) @ _trans(0, 0, DH_D[i])
        frames.append(T)
    return [*frames, T @ _trans(0, 0, TCP_DEPTH)]


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics.default()


@pytest.fixture(scope="module")
def urdf_kin() -> ArmKinematics:
    """The URDF with its own (wider) limits, for the DH comparison over the whole URDF range."""
    return ArmKinematics.from_urdf(
        piper.URDF_PATH, piper.TCP_PARENT, piper.TCP_OFFSET, locked_joints=piper.FINGER_JOINTS
    )


def test_urdf_limits_are_the_reference_urdf_limits(urdf_kin: ArmKinematics) -> None:
    np.testing.assert_allclose(urdf_kin.lower, URDF_LOWER)
    np.testing.assert_allclose(urdf_kin.upper, URDF_UPPER)


def test_default_uses_the_firmware_limits_for_j4_and_j6(kin: ArmKinematics) -> None:
    np.testing.assert_allclose(kin.lower, piper.FIRMWARE_LOWER)
    np.testing.assert_allclose(kin.upper, piper.FIRMWARE_UPPER)
    assert kin.n_joints == 6


def test_urdf_fk_matches_the_modified_dh_table(urdf_kin: ArmKinematics) -> None:
    rng = np.random.default_rng(7)
    link = {name: i for i, name in enumerate(urdf_kin.link_names)}
    for q in rng.uniform(URDF_LOWER, URDF_UPPER, size=(200, 6)):
        dh = dh_frames(q)
        poses = urdf_kin.link_poses(q)
        tcp = urdf_kin.fk(q)
        np.testing.assert_allclose(tcp[:3, 3], dh[6][:3, 3], atol=1e-6)
        np.testing.assert_allclose(tcp[:3, :3], dh[6][:3, :3], atol=1e-9)
        for i in range(6):
            pose = poses[link[f"link{i + 1}"]]
            # Joint origins and axes agree for every link (link3 and link5 differ from DH by a turn about z).
            np.testing.assert_allclose(pose[:3, 3], dh[i][:3, 3], atol=1e-6)
            np.testing.assert_allclose(pose[:3, 2], dh[i][:3, 2], atol=1e-9)


def test_urdf_joint_origins_are_the_reference_values(urdf_kin: ArmKinematics) -> None:
    """Origin of each link in its parent link's frame, as REFERENCE.md lists them (j4 x at the DH a3)."""
    poses = urdf_kin.link_poses(np.zeros(6))
    link = {name: i for i, name in enumerate(urdf_kin.link_names)}

    def origin_in_parent(child: str, parent: str) -> np.ndarray:
        return (np.linalg.inv(poses[link[parent]]) @ poses[link[child]])[:3, 3]

    np.testing.assert_allclose(origin_in_parent("link1", "base_link"), [0, 0, 0.123], atol=1e-12)
    np.testing.assert_allclose(origin_in_parent("link3", "link2"), [0.28503, 0, 0], atol=1e-12)
    np.testing.assert_allclose(origin_in_parent("link4", "link3"), [0.02198, 0.25075, 0], atol=1e-12)
    np.testing.assert_allclose(origin_in_parent("link6", "link5"), [0, 0.091, 0], atol=1e-12)
    np.testing.assert_allclose(origin_in_parent("tcp", "link6"), [0, 0, 0.13503], atol=1e-12)


def test_link_positions_rows_follow_link_names_and_end_at_the_tcp(kin: ArmKinematics) -> None:
    q = np.array([0.3, 1.2, -0.8, 0.2, 0.5, -0.4])
    positions = kin.link_positions(q)
    assert kin.link_names[0] == "base_link" and kin.link_names[-1] == "tcp"
    assert positions.shape == (len(kin.link_names), 3)
    np.testing.assert_allclose(positions[0], 0.0)
    np.testing.assert_allclose(positions[kin.link_names.index("link1")], [0, 0, 0.123])
    np.testing.assert_allclose(positions[-1], kin.fk(q)[:3, 3])


def test_distal_points_are_joint_3_to_6_origins_and_the_tcp(kin: ArmKinematics) -> None:
    qs = np.random.default_rng(3).uniform(kin.lower, kin.upper, size=(20, 6))
    along = kin.distal_points_along(qs)
    for q, points in zip(qs, along, strict=True):
        positions = kin.link_positions(q)
        expected = [positions[kin.link_names.index(n)] for n in ("link3", "link4", "link5", "link6", "tcp")]
        np.testing.assert_allclose(points, expected, atol=1e-12)
        np.testing.assert_allclose(kin.distal_points(q), points, atol=1e-12)


def _reachable_grid() -> list[np.ndarray]:
    return [
        np.array([x, y, z])
        for x in np.linspace(0.15, 0.30, 4)
        for y in np.linspace(-0.15, 0.15, 5)
        for z in np.linspace(0.02, 0.08, 4)
    ]


def _tool_tilt_deg(pose: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(-pose[2, 2], -1.0, 1.0))))


def test_top_down_ik_reaches_every_grid_point_within_1mm_and_1deg(kin: ArmKinematics) -> None:
    seed = np.array([0.0, 1.0, -1.0, 0.0, 0.6, 0.0])
    for p in _reachable_grid():
        q = kin.ik_top_down(p, seed)
        assert q is not None, f"no top-down solution for reachable point {p}"
        assert np.all(q >= kin.lower) and np.all(q <= kin.upper)
        pose = kin.fk(q)
        assert np.linalg.norm(pose[:3, 3] - p) < 1e-3
        assert _tool_tilt_deg(pose) < 1.0


def test_top_down_ik_converges_from_random_seeds(kin: ArmKinematics) -> None:
    rng = np.random.default_rng(11)
    for p in _reachable_grid()[::3]:
        q = kin.ik_top_down(p, rng.uniform(kin.lower, kin.upper))
        assert q is not None, f"no top-down solution for {p} from a random seed"
        assert np.linalg.norm(kin.fk(q)[:3, 3] - p) < 1e-3


def test_free_yaw_keeps_joint_6_where_the_seed_has_it(kin: ArmKinematics) -> None:
    seed = np.array([0.2, 1.4, -0.9, 0.3, 0.4, 1.1])
    q = kin.ik_top_down(np.array([0.25, 0.05, 0.05]), seed)
    assert q is not None
    assert q[5] == pytest.approx(1.1)


@pytest.mark.parametrize("yaw", [-3.0, -2.5, -1.0, 2.0, 3.1])
def test_requested_yaw_is_met(kin: ArmKinematics, yaw: float) -> None:
    p = np.array([0.25, 0.05, 0.05])
    q = kin.ik_top_down(p, np.zeros(6), yaw=yaw)
    # At q6 = 0 the tool x axis here points back towards the base (yaw ≈ −2.94); q6 covers ±2.094 around it.
    assert q is not None, f"yaw {yaw} should be within joint 6's range at {p}"
    pose = kin.fk(q)
    assert np.linalg.norm(pose[:3, 3] - p) < 1e-3
    assert _tool_tilt_deg(pose) < 1.0
    assert abs(np.angle(np.exp(1j * (tool_yaw(pose[:3, :3]) - yaw)))) < 1e-3


def test_yaw_outside_joint_6_range_is_refused(kin: ArmKinematics) -> None:
    p = np.array([0.25, 0.0, 0.05])
    free = kin.ik_top_down(p, np.zeros(6))
    assert free is not None
    # Joint 6 spans ±2.094 rad, so the yaw half a turn from the q6 = 0 yaw needs q6 = ±π.
    opposite = tool_yaw(kin.fk(free)[:3, :3]) + np.pi
    assert kin.ik_top_down(p, np.zeros(6), yaw=opposite) is None


@pytest.mark.parametrize(
    ("label", "p"),
    [
        ("too far", (0.70, 0.0, 0.05)),
        ("too high for the tool to point down", (0.25, 0.0, 0.25)),
        ("below the mounting plane", (0.25, 0.0, -0.05)),
        ("inside the base column", (0.03, 0.02, 0.05)),
        ("behind the base, beyond joint 1", (-0.25, 0.0, 0.05)),
    ],
)
def test_unreachable_points_give_none(kin: ArmKinematics, label: str, p: tuple[float, float, float]) -> None:
    assert kin.ik_top_down(np.array(p), np.zeros(6)) is None, label


def test_ik_does_not_modify_the_seed(kin: ArmKinematics) -> None:
    seed = np.array([0.0, 1.0, -1.0, 0.0, 0.6, 0.5])
    before = seed.copy()
    kin.ik_top_down(np.array([0.2, 0.1, 0.05]), seed, yaw=0.3)
    np.testing.assert_array_equal(seed, before)


def test_non_finite_inputs_are_refused_with_a_clear_error(kin: ArmKinematics) -> None:
    with pytest.raises(ValueError, match="TCP target"):
        kin.ik_top_down(np.array([0.2, np.nan, 0.05]), np.zeros(6))
    with pytest.raises(ValueError, match="joint angles"):
        kin.ik_top_down(np.array([0.2, 0.0, 0.05]), np.zeros(5))
    with pytest.raises(ValueError, match="yaw"):
        kin.ik_top_down(np.array([0.2, 0.0, 0.05]), np.zeros(6), yaw=float("inf"))


def test_from_urdf_names_a_missing_lock_joint() -> None:
    with pytest.raises(ValueError, match="no joint named 'gripper'"):
        ArmKinematics.from_urdf(piper.URDF_PATH, "link6", locked_joints=("gripper",))


def test_from_urdf_refuses_a_model_that_is_not_six_joints() -> None:
    with pytest.raises(ValueError, match="8 position"):
        ArmKinematics.from_urdf(piper.URDF_PATH, "link6")
