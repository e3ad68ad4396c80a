"""Attitude from the noisy IMU: a Mahony filter, or a noisy orientation measurement. Pure numpy.

Quaternions are w-first, body → world, world z up (MuJoCo's convention).

Mahony filter (Mahony, Hamel & Pflimlin, "Nonlinear complementary filters on the special
orthogonal group", IEEE TAC 53(5), 2008, the "explicit complementary filter")::

    e   = Σ_i w_i · v_i × v̂_i          v_i measured (body), v̂_i = R̂ᵀ·v0_i predicted
    ω   = ω_gyro − b̂ + k_P · e
    b̂  ← b̂ − k_I · e · dt
    q̂  ← q̂ ⊗ exp(ω·dt)                 (exact for ω constant over the step)

Two directions are used: "up" from the accelerometer (an accelerometer reads the specific force
f_b = Rᵀ(a_w + g·ẑ), so up is the direction of a_w + g·ẑ; pass the vehicle's world acceleration,
e.g. from the mocap, to compensate, else a_w = 0 is assumed, which on a multirotor is only right
when it does not accelerate), and optionally a heading direction (world x seen in the body, as a
mocap's orientation or a magnetometer would give), without which yaw is unobservable and drifts
with the gyro bias.

Gains: for small errors the tilt obeys θ̈ + k_P·θ̇ + k_I·θ = (gyro noise and bias terms), so
k_P = 1 rad/s (default) gives a ~1 s correction time constant, long enough to average out the
accelerometer noise and short against the gyro bias drift, and k_I = 0.25 rad/s² makes the
loop critically damped (ω_n = √k_I = 0.5 rad/s, ζ = k_P/(2√k_I) = 1): both poles at −0.5/s, so
an initial error decays like (1 + t/2)·e^{−t/2} (an overdamped choice such as k_I = 0.1 leaves a
slow pole at −0.11/s). PX4's
attitude_estimator_q uses weights of the same order (ATT_W_ACC = 0.2, ATT_W_GYRO_BIAS = 0.1).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from quadadapt.sensors.quat import cross, quat_exp, quat_mul, quat_normalize, rotate_inv
from quadadapt.seeding import BlockNormal, flight_generators

G_M_S2 = 9.81
_UP = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors and a mask of the rows that have a direction at all."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = norm > 1e-9
    return v / np.where(ok, norm, 1.0), ok


class MahonyFilter:
    """Mahony explicit complementary filter for N flights (see the module docstring).

    Parameters:
        kp_rad_s: proportional gain on the accelerometer (up) direction error, rad/s.
        ki_rad_s2: integral (gyro bias) gain, rad/s²; 0 disables bias estimation.
        kp_heading_rad_s: proportional gain on the heading direction error, rad/s (used only
            when ``update`` is given a heading); its error feeds the bias integral too.
        gravity_m_s2: g, for the acceleration compensation.
    """

    def __init__(
        self,
        *,
        kp_rad_s: float = 1.0,
        ki_rad_s2: float = 0.25,
        kp_heading_rad_s: float = 1.0,
        gravity_m_s2: float = G_M_S2,
    ) -> None:
        self.kp_rad_s = float(kp_rad_s)
        self.ki_rad_s2 = float(ki_rad_s2)
        self.kp_heading_rad_s = float(kp_heading_rad_s)
        self.gravity_m_s2 = float(gravity_m_s2)
        self.quat_wxyz = np.zeros((0, 4))
        self.gyro_bias_rad_s = np.zeros((0, 3))

    def reset(self, quat_wxyz: np.ndarray, gyro_bias_rad_s: np.ndarray | None = None) -> None:
        """Start from the (N, 4) attitude estimate (deterministic: no randomness here)."""
        self.quat_wxyz = quat_normalize(np.array(quat_wxyz, dtype=float))
        n = self.quat_wxyz.shape[0]
        self.gyro_bias_rad_s = (np.zeros((n, 3)) if gyro_bias_rad_s is None
                                else np.array(np.broadcast_to(gyro_bias_rad_s, (n, 3)), dtype=float))

    def update(
        self,
        gyro_rad_s: np.ndarray,
        accel_b_m_s2: np.ndarray,
        dt_s: float,
        *,
        accel_w_m_s2: np.ndarray | None = None,
        heading_b: np.ndarray | None = None,
    ) -> np.ndarray:
        """One step with the gyro and accelerometer readings of this sample; returns (N, 4).

        accel_w_m_s2: the vehicle's world-frame acceleration (N, 3) to take out of the
            accelerometer's reading (None: assumed zero).
        heading_b: world x measured in the body frame (N, 3), or None for none.
        """
        q = self.quat_wxyz
        up_w = _UP * self.gravity_m_s2 if accel_w_m_s2 is None else accel_w_m_s2 + _UP * self.gravity_m_s2
        up_w, _ = _unit(np.broadcast_to(up_w, q[:, 1:].shape))
        meas, ok = _unit(accel_b_m_s2)
        # A free-falling accelerometer (zero reading) has no direction: no correction then.
        err = np.where(ok, cross(meas, rotate_inv(q, up_w)), 0.0)
        corr = self.kp_rad_s * err
        if heading_b is not None:
            h, h_ok = _unit(heading_b)
            e_h = np.where(h_ok, cross(h, rotate_inv(q, np.broadcast_to(_X, h.shape))), 0.0)
            corr = corr + self.kp_heading_rad_s * e_h
            err = err + (self.kp_heading_rad_s / max(self.kp_rad_s, 1e-12)) * e_h
        if self.ki_rad_s2 != 0.0:
            self.gyro_bias_rad_s = self.gyro_bias_rad_s - self.ki_rad_s2 * err * dt_s
        omega = gyro_rad_s - self.gyro_bias_rad_s + corr
        self.quat_wxyz = quat_normalize(quat_mul(q, quat_exp(omega * dt_s)))
        return self.quat_wxyz


class NoisyOrientation:
    """A direct orientation measurement with a small random rotation error:
    q_meas = q_true ⊗ exp(δ), δ ~ N(0, σ²·I) in the body frame (rad), independent per sample.

    Parameters:
        std_rad: σ per axis of the error rotation vector (default 0.5° = 8.7 mrad, the order of a
            mocap rigid body's orientation noise for a small marker constellation; an assumption,
            not a vendor figure).
    """

    def __init__(self, *, std_rad: float | Sequence[float] = np.deg2rad(0.5)) -> None:
        self.std_rad = np.asarray(std_rad, dtype=float)

    def reset(self, n: int, rng: np.random.Generator) -> None:
        self.reset_flights(flight_generators(rng, n))

    def reset_flights(self, rngs: Sequence[np.random.Generator]) -> None:
        self._noise = BlockNormal(rngs, 3, 1024)

    def measure(self, quat_wxyz: np.ndarray) -> np.ndarray:
        delta = self.std_rad * self._noise()
        return quat_normalize(quat_mul(quat_wxyz, quat_exp(delta)))
