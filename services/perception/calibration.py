"""Camera → base calibration per arm pair, from point correspondences (Kabsch, no scale).

Touch ≥ 4 points with a pair's TCP where the camera sees them; each gives the point in the camera frame
(deprojected) and in that pair's base frame (forward kinematics). The rigid transform ᴮT_C that best maps
one set onto the other is the pair's calibration (eq. object_position_transform). Coplanar points (all on
the table) are fine; coincident or collinear ones leave the rotation undetermined and are refused.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import msgspec
import numpy as np

from services.perception.geometry import check_transform

PAIR_IDS: tuple[str, ...] = ("left", "right")
MIN_POINTS = 4
CSV_COLUMNS: tuple[str, ...] = ("cam_x", "cam_y", "cam_z", "base_x", "base_y", "base_z")
_ID = re.compile(r"^[A-Za-z0-9_.-]+$")

Row4 = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class RigidFit:
    """ᴮT_C (4×4) with the per-point residuals ‖T·p_C − p_B‖ and their RMS, in metres."""

    T_base_cam: np.ndarray
    residuals_m: np.ndarray
    rms_m: float


def _check_points(p_cam: np.ndarray, p_base: np.ndarray) -> None:
    if p_cam.ndim != 2 or p_cam.shape[1] != 3 or p_cam.shape != p_base.shape:
        raise ValueError(f"need matching (n, 3) point sets, got camera {p_cam.shape} and base {p_base.shape}")
    if len(p_cam) < MIN_POINTS:
        raise ValueError(f"need at least {MIN_POINTS} correspondences, got {len(p_cam)}")
    for name, pts in (("camera", p_cam), ("base", p_base)):
        bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
        if bad.size:
            raise ValueError(f"{name} points {bad.tolist()} (0-based) are not finite")


def _check_spread(name: str, centred: np.ndarray, min_spread_m: float) -> None:
    # RMS extent along the two main axes; the third may be ~0 (a planar target still fixes the rotation)
    spread = np.linalg.svd(centred, compute_uv=False) / math.sqrt(len(centred))
    if spread[0] < min_spread_m:
        raise ValueError(
            f"{name} points coincide (RMS spread {spread[0] * 1000:.1f} mm < {min_spread_m * 1000:.0f} mm)"
        )
    if spread[1] < min_spread_m:
        raise ValueError(
            f"{name} points are collinear: {spread[1] * 1000:.1f} mm across the line (need ≥ "
            f"{min_spread_m * 1000:.0f} mm), so the rotation about it is undetermined; add points off the line"
        )


def estimate_rigid_transform(p_cam: np.ndarray, p_base: np.ndarray, min_spread_m: float = 0.01) -> RigidFit:
    """Least-squares rotation + translation (det R = +1, no scale) with p_B ≈ R p_C + t (Kabsch)."""
    p_cam = np.asarray(p_cam, dtype=np.float64)
    p_base = np.asarray(p_base, dtype=np.float64)
    _check_points(p_cam, p_base)
    c_cam, c_base = p_cam.mean(axis=0), p_base.mean(axis=0)
    a, b = p_cam - c_cam, p_base - c_base
    _check_spread("camera", a, min_spread_m)
    _check_spread("base", b, min_spread_m)
    u, _, vt = np.linalg.svd(a.T @ b)
    # flip the weakest axis if needed so that R is a rotation, never a reflection
    d = 1.0 if np.linalg.det(vt.T @ u.T) > 0 else -1.0
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = c_base - R @ c_cam
    residuals = np.linalg.norm(p_cam @ R.T + T[:3, 3] - p_base, axis=1)
    return RigidFit(T_base_cam=T, residuals_m=residuals, rms_m=float(np.sqrt(np.mean(residuals**2))))


def _check_id(name: str, value: str) -> None:
    # ids become file names: keep them to one safe path component
    if not _ID.match(value):
        raise ValueError(f"{name} {value!r} must match [A-Za-z0-9_.-]+")


class CameraCalibration(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """One camera's calibration to one pair's base frame, as stored on disk (JSON)."""

    camera_id: str
    pair_id: str
    T_base_cam: tuple[Row4, Row4, Row4, Row4]
    rms_m: float
    residuals_m: tuple[float, ...]
    created: str

    def __post_init__(self) -> None:
        _check_id("camera_id", self.camera_id)
        _check_id("pair_id", self.pair_id)
        check_transform(np.array(self.T_base_cam), "T_base_cam", tol=1e-6)
        if not (math.isfinite(self.rms_m) and self.rms_m >= 0):
            raise ValueError(f"rms_m must be a finite distance >= 0, got {self.rms_m}")

    @property
    def matrix(self) -> np.ndarray:
        """ᴮT_C as a 4×4 float64 array."""
        return np.array(self.T_base_cam, dtype=np.float64)

    @classmethod
    def from_fit(cls, fit: RigidFit, camera_id: str, pair_id: str, created: str) -> CameraCalibration:
        rows = tuple(tuple(float(v) for v in row) for row in fit.T_base_cam)
        residuals = tuple(float(r) for r in fit.residuals_m)
        return cls(
            camera_id=camera_id,
            pair_id=pair_id,
            T_base_cam=rows,
            rms_m=fit.rms_m,
            residuals_m=residuals,
            created=created,
        )


def calibration_path(directory: str | Path, camera_id: str, pair_id: str) -> Path:
    """Where a camera's calibration for one pair lives: <directory>/<camera_id>.<pair_id>.json."""
    _check_id("camera_id", camera_id)
    _check_id("pair_id", pair_id)
    return Path(directory) / f"{camera_id}.{pair_id}.json"


def save_calibration(cal: CameraCalibration, path: str | Path) -> Path:
    """Writes the calibration atomically (a reader never sees half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(msgspec.json.format(msgspec.json.encode(cal), indent=2) + b"\n")
    tmp.replace(path)
    return path


def load_calibration(path: str | Path, camera_id: str | None = None, pair_id: str | None = None) -> CameraCalibration:
    """Reads and validates a calibration file; with ids given, refuses a file made for another camera/pair."""
    path = Path(path)
    try:
        cal = msgspec.json.decode(path.read_bytes(), type=CameraCalibration)
    except (OSError, msgspec.DecodeError) as exc:
        raise ValueError(f"calibration file {path}: {exc}") from exc
    for name, want, have in (("camera", camera_id, cal.camera_id), ("pair", pair_id, cal.pair_id)):
        if want is not None and want != have:
            raise ValueError(f"calibration file {path} is for {name} {have!r}, not {want!r}")
    return cal


def read_points_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Correspondences from a CSV with columns cam_x..cam_z, base_x..base_z in metres ('#' lines skipped)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"points file {path}: {exc}") from exc
    kept = [
        (n, line) for n, line in enumerate(text.splitlines(), 1) if line.strip() and not line.lstrip().startswith("#")
    ]
    reader = csv.DictReader(line for _, line in kept)
    missing = [c for c in CSV_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise ValueError(f"points file {path} lacks columns {missing}; need header {','.join(CSV_COLUMNS)}")
    rows = []
    for record in reader:
        try:
            rows.append([float(record[c]) for c in CSV_COLUMNS])
        except (TypeError, ValueError):
            line = kept[reader.line_num - 1][0]
            raise ValueError(f"points file {path} line {line}: {record} are not all numbers") from None
    pts = np.array(rows, dtype=np.float64).reshape(-1, 6)
    return pts[:, :3], pts[:, 3:]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `asa calibrate camera`."""
    parser.add_argument("--points", required=True, help=f"CSV of correspondences: {','.join(CSV_COLUMNS)} (metres)")
    parser.add_argument("--camera", required=True, help="camera id, e.g. the RealSense serial or 'sim'")
    parser.add_argument("--pair", required=True, choices=PAIR_IDS, help="arm pair whose base frame the points use")
    parser.add_argument("--out", required=True, help="calibration file to write (JSON)")
    parser.add_argument("--max-rms", type=float, default=0.01, help="refuse a fit worse than this RMS (m)")
    parser.add_argument("--min-spread", type=float, default=0.01, help="minimum RMS spread of the points (m)")


def run(args: argparse.Namespace) -> int:
    """Fits, reports residuals, writes the file; 0 on success, 2 when the input or the fit is refused."""
    try:
        p_cam, p_base = read_points_csv(args.points)
        fit = estimate_rigid_transform(p_cam, p_base, min_spread_m=args.min_spread)
    except ValueError as exc:
        print(f"asa calibrate camera: {exc}", file=sys.stderr)
        return 2
    for i, r in enumerate(fit.residuals_m):
        print(f"point {i:3d}: residual {r * 1000:7.2f} mm")
    print(f"RMS residual {fit.rms_m * 1000:.2f} mm over {len(fit.residuals_m)} points")
    if fit.rms_m > args.max_rms:
        print(
            f"asa calibrate camera: RMS {fit.rms_m * 1000:.1f} mm exceeds --max-rms {args.max_rms * 1000:.1f} mm; "
            "check units (metres), point order and frames; nothing written",
            file=sys.stderr,
        )
        return 2
    created = datetime.now(UTC).isoformat(timespec="seconds")
    try:
        cal = CameraCalibration.from_fit(fit, args.camera, args.pair, created)
        path = save_calibration(cal, args.out)
    except (ValueError, OSError) as exc:
        print(f"asa calibrate camera: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} (camera {args.camera!r} → pair {args.pair!r} base)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="asa calibrate camera", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
