"""Simulated forearm IMU of a Polar Verity Sense: ACC (mG, gravity included), GYRO (deg/s), MAG (Gauss).

The forearm's motion comes from outside (the operator simulator, from the master-arm motion) as a callable
t_ns → `ForearmState`; `ForearmTrajectory` builds one from sampled poses, `ForearmTrack` from a stream of
poses. World frame: x east, y north, z up. A rotation matrix R maps sensor-frame vectors to the world frame.
Physiological tremor (8–12 Hz, scaled by a stress/fatigue factor) is a small angular oscillation of the
forearm; its tangential acceleration at the sensor follows from it. Each sensor adds a fixed bias and white
noise and is quantised like the device's output.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

NS_PER_S = 1_000_000_000
G0 = 9.80665
# Verity defaults (REFERENCE.md §Polar rates): ACC 52 Hz, GYRO 52 Hz, MAG 50 Hz.
IMU_RATES_HZ = {"acc": 52.0, "gyro": 52.0, "mag": 50.0}
# Earth field ≈ 0.5 G, 65° inclination, pointing north and down.
EARTH_FIELD_GAUSS = np.array([0.0, 0.21, -0.45])
# Tremor at factor 1: ≈ 1 deg/s RMS per axis, three close sinusoids (they beat, like a real tremor envelope).
TREMOR_BAND_HZ = (8.0, 12.0)
TREMOR_DPS = 1.0
TREMOR_LINES = 3
# Sensor position relative to the forearm's centre of rotation (elbow), metres, sensor frame.
LEVER_ARM_M = np.array([0.15, 0.0, 0.0])
IMU_FAULTS = ("dropout",)
# a @ _LEVER_CROSS = a × LEVER_ARM_M for row vectors a
_LEVER_CROSS = np.array(
    [
        [0.0, -LEVER_ARM_M[2], LEVER_ARM_M[1]],
        [LEVER_ARM_M[2], 0.0, -LEVER_ARM_M[0]],
        [-LEVER_ARM_M[1], LEVER_ARM_M[0], 0.0],
    ]
)


@dataclass(frozen=True, slots=True)
class ForearmState:
    """Forearm kinematics at n times: orientation (n×3×3, sensor → world), angular velocity (rad/s, sensor
    frame), linear acceleration of the sensor (m/s², world frame, gravity excluded)."""

    rotation: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray


ForearmMotion = Callable[[np.ndarray], ForearmState]


def still(rotation: Rotation | None = None) -> ForearmMotion:
    """A forearm at rest in a fixed orientation (identity: sensor axes = world axes)."""
    R = np.eye(3) if rotation is None else rotation.as_matrix()

    def state(t_ns: np.ndarray) -> ForearmState:
        n = len(t_ns)
        return ForearmState(np.broadcast_to(R, (n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3)))

    return state


class ForearmTrajectory:
    """Forearm motion interpolated from sampled poses (≥ 4 samples): a rotation spline for orientation and
    angular velocity, a cubic spline of positions for acceleration. Outside the samples the pose is held."""

    def __init__(self, t_ns: np.ndarray, rotations: Rotation, positions_m: np.ndarray | None = None) -> None:
        t = np.asarray(t_ns, dtype=np.int64)
        if len(t) < 4 or np.any(np.diff(t) <= 0) or len(rotations) != len(t):
            raise ValueError(f"need ≥ 4 increasing pose times with one rotation each, got {len(t)} / {len(rotations)}")
        self._t0 = int(t[0])
        ts = (t - self._t0) / NS_PER_S
        self._span = (ts[0], ts[-1])
        self._rot = RotationSpline(ts, rotations)
        pos = np.zeros((len(t), 3)) if positions_m is None else np.asarray(positions_m, dtype=np.float64)
        self._pos = CubicSpline(ts, pos, bc_type="natural")

    def __call__(self, t_ns: np.ndarray) -> ForearmState:
        ts = (np.asarray(t_ns, dtype=np.int64) - self._t0) / NS_PER_S
        inside = (ts >= self._span[0]) & (ts <= self._span[1])
        tc = np.clip(ts, *self._span)
        omega = self._rot(tc, 1) * inside[:, None]
        acc = self._pos(tc, 2) * inside[:, None]
        return ForearmState(self._rot(tc).as_matrix(), omega, acc)


class ForearmTrack:
    """Forearm motion from a stream of poses (newest last): orientation slerped between them, angular velocity
    and acceleration from their differences, interpolated; outside the samples the nearest is held.

    Plain 3×3 maths (the rotation between two poses 20 ms apart is far from π). Each pose's differences to the
    one before are worked out once, as it arrives; a call evaluates only the few poses around the asked times:
    this runs at every IMU step of a session.
    """

    def __init__(self, period_ns: int = 20_000_000, maxlen: int = 64) -> None:
        self._period = period_ns
        # per pose k: time, orientation, and over the interval (k−1, k) its body-frame turn (rotation vector),
        # its mean world angular velocity, and the sensor's acceleration at pose k−1 (zeros where undefined);
        # the last `maxlen` of them, kept at the front of buffers twice that long so that the poses a call
        # reads are one contiguous slice (no copies)
        self._maxlen = maxlen
        self._n = 0
        self._t_ns: list[int] = []  # exact times (ns) of the kept poses, for `due`
        self._t = np.empty(2 * maxlen)
        self._R = np.empty((2 * maxlen, 3, 3))
        self._phi = np.empty((2 * maxlen, 3))
        self._omega = np.empty((2 * maxlen, 3))
        self._acc = np.empty((2 * maxlen, 3))
        self._v = np.zeros(3)
        self._p = np.zeros(3)

    def due(self, t_ns: int) -> bool:
        """Whether a pose at `t_ns` would be kept (one per period is plenty for forearm motion)."""
        return not self._t_ns or t_ns - self._t_ns[-1] >= self._period

    def add(self, t_ns: int, T: np.ndarray) -> None:
        """A 4×4 pose at `t_ns`; ignored unless `due`."""
        if not self.due(t_ns):
            return
        R, p = T[:3, :3].copy(), T[:3, 3].copy()
        phi = omega = acc = np.zeros(3)
        n = self._n
        if n:
            dt = (t_ns - self._t_ns[-1]) / 1e9
            phi = _log_so3(self._R[n - 1].T @ R)
            omega = self._R[n - 1] @ phi / dt
            v = (p - self._p) / dt
            if n > 1:
                acc = (v - self._v) / ((t_ns - self._t_ns[-2]) / 2e9)
            self._v = v
        self._p = p
        if n == len(self._t):  # full: the newest maxlen − 1 go to the front
            keep = self._maxlen - 1
            for store in (self._t, self._R, self._phi, self._omega, self._acc):
                store[:keep] = store[n - keep : n]
            n = keep
        self._t[n], self._R[n], self._phi[n], self._omega[n], self._acc[n] = t_ns, R, phi, omega, acc
        self._n = n + 1
        self._t_ns = [*self._t_ns[-1:], t_ns]

    def __call__(self, t_ns: np.ndarray) -> ForearmState:
        n = self._n
        times = self._t[:n]
        tq = np.clip(np.asarray(t_ns, dtype=np.float64), times[0], times[-1])
        if n < 3:
            held = self._R[n - 1].copy()  # not a view of the buffer, which later poses overwrite
            return ForearmState(np.broadcast_to(held, (len(tq), 3, 3)), np.zeros((len(tq), 3)), np.zeros((len(tq), 3)))
        # two poses before the earliest asked time bound every interpolation below
        k0 = max(0, int(np.searchsorted(times, tq.min(), "right")) - 3)
        times = times[k0:]
        R = self._R[k0:n]
        phi = self._phi[k0 + 1 : n]
        j = np.minimum(np.searchsorted(times, tq, "right") - 1, len(times) - 2)
        s = (tq - times[j]) / (times[j + 1] - times[j])
        rotation = R[j] @ _exp_so3(s[:, None] * phi[j])
        mid = (times[1:] + times[:-1]) / 2
        omega_world = self._omega[k0 + 1 : n]
        omega = np.column_stack([np.interp(tq, mid, omega_world[:, k]) for k in range(3)])
        a = self._acc[k0 + 2 : n]
        acc = np.column_stack([np.interp(tq, times[1:-1], a[:, k]) for k in range(3)])
        return ForearmState(rotation, _inverse_apply(rotation, omega), acc)


def _log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix turning by less than π."""
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sin = math.hypot(*w)
    angle = math.atan2(sin, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0))
    return w * (angle / sin) if sin > 1e-12 else w


# K = [φ]× as φ @ _CROSS: the skew-symmetric matrix of a rotation vector
_CROSS = np.array([[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]], float)


def _exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrices (n×3×3) of rotation vectors (n×3), by Rodrigues' formula R = I + a·K + b·K²
    with a = sin θ/θ and b = (1 − cos θ)/θ² = ½·(sin(θ/2)/(θ/2))²."""
    K = (phi @ _CROSS).reshape(-1, 3, 3)
    angle = np.sqrt((phi * phi).sum(axis=1))
    a = np.sinc(angle / np.pi)[:, None, None]
    b = 0.5 * np.sinc(angle / (2 * np.pi))[:, None, None] ** 2
    return np.eye(3) + a * K + b * (K @ K)


def _inverse_apply(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rᵀ·v row by row: world-frame vectors (n×3) in the sensor frame."""
    return np.einsum("nji,nj->ni", R, v)


@dataclass(frozen=True, slots=True)
class ImuChunk:
    """Samples of one step per sensor: (t_ns (n,) int64, values (n, 3) float64) in Polar units."""

    acc: tuple[np.ndarray, np.ndarray]
    gyro: tuple[np.ndarray, np.ndarray]
    mag: tuple[np.ndarray, np.ndarray]

    def items(self) -> list[tuple[str, tuple[np.ndarray, np.ndarray]]]:
        """(kind, (t_ns, values)) pairs, the way `MotionExtractor.push` takes them."""
        return [("acc", self.acc), ("gyro", self.gyro), ("mag", self.mag)]


class _Tremor:
    """Tremor angular velocity (rad/s, sensor frame) as a continuous function of time."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._f = rng.uniform(*TREMOR_BAND_HZ, size=(TREMOR_LINES, 3))
        self._phase = rng.uniform(0, 2 * np.pi, size=(TREMOR_LINES, 3))
        # Sum of L unit sinusoids has RMS sqrt(L/2): scale to TREMOR_DPS RMS per axis.
        self._amp = np.deg2rad(TREMOR_DPS) / np.sqrt(TREMOR_LINES / 2)

    def omega(self, t_s: np.ndarray) -> np.ndarray:
        arg = 2 * np.pi * self._f[None] * t_s[:, None, None] + self._phase[None]
        return self._amp * np.sin(arg).sum(axis=1)

    def omega_dot(self, t_s: np.ndarray) -> np.ndarray:
        arg = 2 * np.pi * self._f[None] * t_s[:, None, None] + self._phase[None]
        return self._amp * (2 * np.pi * self._f[None] * np.cos(arg)).sum(axis=1)


class ImuSynth:
    """Streaming forearm IMU; `step` continues from the previous call on each sensor's own sample grid."""

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        t0_ns: int = 0,
        acc_noise_mg: float = 3.0,
        gyro_noise_dps: float = 0.1,
        mag_noise_gauss: float = 0.003,
        bias: bool = True,
    ) -> None:
        self._rng = rng
        self._t0 = int(t0_ns)
        self._k = dict.fromkeys(IMU_RATES_HZ, 0)
        self._noise = {"acc": acc_noise_mg, "gyro": gyro_noise_dps, "mag": mag_noise_gauss}
        scale = 1.0 if bias else 0.0
        self._bias = {
            "acc": rng.normal(0.0, 8.0, 3) * scale,
            "gyro": rng.normal(0.0, 0.3, 3) * scale,
            "mag": rng.normal(0.0, 0.02, 3) * scale,
        }
        self._tremor = _Tremor(rng)

    def step(self, t_end_ns: int, motion: ForearmMotion, tremor: float = 1.0, *, fault: str | None = None) -> ImuChunk:
        """Samples up to t_end_ns of a forearm moving as `motion`, with tremor scaled by `tremor` (≥ 0)."""
        if fault is not None and fault not in IMU_FAULTS:
            raise ValueError(f"unknown IMU fault {fault!r}; choose one of {IMU_FAULTS} or None")
        if tremor < 0:
            raise ValueError(f"tremor factor must be ≥ 0, got {tremor}")
        grids = {kind: self._grid(kind, rate, int(t_end_ns)) for kind, rate in IMU_RATES_HZ.items()}
        every = np.concatenate(list(grids.values()))
        state = motion(every) if len(every) else ForearmState(np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
        parts, k = {}, 0
        for kind, t_ns in grids.items():
            n = len(t_ns)
            values = self._measure(kind, t_ns, _rows(state, k, k + n), tremor) if n else np.zeros((0, 3))
            parts[kind] = (t_ns[:0], values[:0]) if fault == "dropout" else (t_ns, values)
            k += n
        return ImuChunk(**parts)

    def _grid(self, kind: str, rate: float, t_end_ns: int) -> np.ndarray:
        k_end = int(np.floor((t_end_ns - self._t0) * rate / NS_PER_S))
        k = np.arange(self._k[kind], max(self._k[kind], k_end + 1))
        self._k[kind] += len(k)
        return self._t0 + np.rint(k * (NS_PER_S / rate)).astype(np.int64)

    def _measure(self, kind: str, t_ns: np.ndarray, state: ForearmState, tremor: float) -> np.ndarray:
        t_s = (t_ns - self._t0) / NS_PER_S
        if kind == "acc":
            specific_force = state.linear_acceleration + np.array([0.0, 0.0, G0])
            tangential = (tremor * self._tremor.omega_dot(t_s)) @ _LEVER_CROSS  # ω̇ × r
            true = (_inverse_apply(state.rotation, specific_force) + tangential) * (1000.0 / G0)
            quantum = 1.0
        elif kind == "gyro":
            true = np.rad2deg(state.angular_velocity + tremor * self._tremor.omega(t_s))
            quantum = 0.01
        else:
            true = EARTH_FIELD_GAUSS @ state.rotation  # Rᵀ·B, row by row
            quantum = 0.001
        noisy = true + self._bias[kind] + self._rng.normal(0.0, self._noise[kind], true.shape)
        return np.round(noisy / quantum) * quantum


def _rows(state: ForearmState, a: int, b: int) -> ForearmState:
    return ForearmState(state.rotation[a:b], state.angular_velocity[a:b], state.linear_acceleration[a:b])
