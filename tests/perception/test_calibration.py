import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.perception.calibration import (
    CameraCalibration,
    calibration_path,
    estimate_rigid_transform,
    load_calibration,
    main,
    read_points_csv,
    save_calibration,
)

NOISE_M = 0.001


def known_transform(seed=7):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = (0.35, -0.42, 0.91)
    return T


def correspondences(T, n=40, noise=NOISE_M, planar=False, seed=0):
    rng = np.random.default_rng(seed)
    p_cam = rng.uniform(-0.25, 0.25, size=(n, 3)) + np.array([0.0, 0.0, 0.8])
    if planar:
        p_cam[:, 2] = 0.8
    p_base = p_cam @ T[:3, :3].T + T[:3, 3] + rng.normal(0.0, noise, size=(n, 3))
    return p_cam, p_base


def rotation_error_deg(R_a, R_b):
    return math.degrees(Rotation.from_matrix(R_a.T @ R_b).magnitude())


@pytest.mark.parametrize("planar", [False, True])
def test_recovers_known_transform_from_noisy_points(planar):
    T = known_transform()
    fit = estimate_rigid_transform(*correspondences(T, planar=planar))
    assert rotation_error_deg(fit.T_base_cam[:3, :3], T[:3, :3]) < 0.3
    assert np.linalg.norm(fit.T_base_cam[:3, 3] - T[:3, 3]) < 0.002
    # 3-D isotropic noise σ per axis: residual RMS ≈ σ√3 (a little less for the 6 fitted parameters)
    assert 0.8 * NOISE_M * math.sqrt(3) < fit.rms_m < 1.1 * NOISE_M * math.sqrt(3)
    assert fit.residuals_m.shape == (40,)
    assert np.linalg.det(fit.T_base_cam[:3, :3]) == pytest.approx(1.0)


def test_exact_points_give_zero_residual_with_four_points():
    T = known_transform(3)
    p_cam = np.array([[0.0, 0.0, 0.7], [0.2, 0.0, 0.8], [0.0, 0.2, 0.75], [0.1, 0.1, 0.9]])
    fit = estimate_rigid_transform(p_cam, p_cam @ T[:3, :3].T + T[:3, 3])
    np.testing.assert_allclose(fit.T_base_cam, T, atol=1e-9)
    assert fit.rms_m < 1e-9


def test_mirrored_points_still_give_a_proper_rotation_with_large_residual():
    p_cam, _ = correspondences(np.eye(4), noise=0.0)
    p_base = p_cam * (1.0, 1.0, -1.0)  # a reflection, which no rigid motion produces
    fit = estimate_rigid_transform(p_cam, p_base)
    assert np.linalg.det(fit.T_base_cam[:3, :3]) == pytest.approx(1.0)
    assert fit.rms_m > 0.05


def test_refuses_fewer_than_four_points():
    p_cam, p_base = correspondences(known_transform(), n=3)
    with pytest.raises(ValueError, match="at least 4"):
        estimate_rigid_transform(p_cam, p_base)


def test_refuses_collinear_points():
    t = np.linspace(0.0, 0.4, 6)[:, None]
    p_cam = (0.0, 0.0, 0.8) + t * (1.0, 0.5, 0.0) + np.random.default_rng(1).normal(0, 1e-4, (6, 3))
    with pytest.raises(ValueError, match="collinear"):
        estimate_rigid_transform(p_cam, p_cam + 0.1)


def test_refuses_coincident_points():
    p_cam = np.tile([0.1, 0.2, 0.8], (5, 1))
    with pytest.raises(ValueError, match="coincide"):
        estimate_rigid_transform(p_cam, p_cam)


def test_refuses_non_finite_points_naming_them():
    p_cam, p_base = correspondences(known_transform(), n=6)
    p_base[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"base points \[4\]"):
        estimate_rigid_transform(p_cam, p_base)


def test_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match="matching"):
        estimate_rigid_transform(np.zeros((5, 3)), np.zeros((6, 3)))


def calibration(T=None, camera="d455_123", pair="left"):
    fit = estimate_rigid_transform(*correspondences(T if T is not None else known_transform()))
    return CameraCalibration.from_fit(fit, camera, pair, "2025-01-01T00:00:00+00:00")


def test_file_round_trips_and_checks_ids(tmp_path):
    cal = calibration()
    path = save_calibration(cal, calibration_path(tmp_path / "calib", cal.camera_id, cal.pair_id))
    assert path.name == "d455_123.left.json"
    loaded = load_calibration(path, camera_id="d455_123", pair_id="left")
    np.testing.assert_array_equal(loaded.matrix, cal.matrix)
    assert loaded.rms_m == cal.rms_m and loaded.created == cal.created
    with pytest.raises(ValueError, match="pair 'left', not 'right'"):
        load_calibration(path, pair_id="right")


def test_file_with_non_rigid_matrix_is_refused(tmp_path):
    path = save_calibration(calibration(), tmp_path / "cal.json")
    raw = json.loads(path.read_text())
    raw["T_base_cam"][0][0] *= 2.0
    path.write_text(json.dumps(raw))
    with pytest.raises(ValueError, match="proper rotation"):
        load_calibration(path)


def write_points(path, p_cam, p_base, comment=True):
    lines = ["# touched with the left TCP"] if comment else []
    lines.append("cam_x,cam_y,cam_z,base_x,base_y,base_z,label")
    lines += [
        ",".join(f"{v:.6f}" for v in (*c, *b)) + f",p{i}" for i, (c, b) in enumerate(zip(p_cam, p_base, strict=True))
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_writes_calibration_from_csv(tmp_path, capsys):
    T = known_transform()
    points = write_points(tmp_path / "points.csv", *correspondences(T, n=8))
    out = tmp_path / "d455.left.json"
    rc = main(["--points", str(points), "--camera", "d455", "--pair", "left", "--out", str(out)])
    assert rc == 0
    cal = load_calibration(out, camera_id="d455", pair_id="left")
    assert rotation_error_deg(cal.matrix[:3, :3], T[:3, :3]) < 0.5
    assert len(cal.residuals_m) == 8
    assert "RMS residual" in capsys.readouterr().out


def test_cli_refuses_poor_fit_and_writes_nothing(tmp_path, capsys):
    p_cam, p_base = correspondences(known_transform(), n=8, noise=0.03)
    points = write_points(tmp_path / "points.csv", p_cam, p_base)
    out = tmp_path / "cal.json"
    assert main(["--points", str(points), "--camera", "d455", "--pair", "right", "--out", str(out)]) == 2
    assert not out.exists()
    assert "--max-rms" in capsys.readouterr().err


def test_cli_reports_bad_csv_row_by_line(tmp_path, capsys):
    p_cam, p_base = correspondences(known_transform(), n=5)
    points = write_points(tmp_path / "points.csv", p_cam, p_base)
    lines = points.read_text().splitlines()
    lines[4] = lines[4].replace(lines[4].split(",")[1], "abc", 1)
    points.write_text("\n".join(lines))
    assert main(["--points", str(points), "--camera", "c", "--pair", "left", "--out", str(tmp_path / "x.json")]) == 2
    assert "line 5" in capsys.readouterr().err


def test_csv_without_required_columns_is_refused(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("x,y,z\n1,2,3\n")
    with pytest.raises(ValueError, match="lacks columns"):
        read_points_csv(path)
