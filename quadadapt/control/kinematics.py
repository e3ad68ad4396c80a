"""Attitude kinematics, one place for the conventions (SPEC §1).

Quaternions are w-first (MuJoCo's); Euler angles ZYX, R = Rz(ψ)·Ry(θ)·Rx(φ) (body → world);
body rates ν2 = (p, q, r) in body axes (rad/s); J2 maps body rates to Euler rates, η̇2 = J2·ν2.
The component-wise functions take an :mod:`~quadadapt.control.xp` namespace and serve the
control law for one flight (floats) and for a batch ((N,) arrays); the array functions below
wrap them for (N, k) arrays.
"""

from __future__ import annotations

import math

import numpy as np

from quadadapt.control.xp import ARRAY


# ---------------------------------------------------------------------------- component-wise
def euler_from_quat_c(xp, qw, qx, qy, qz):
    """(φ, θ, ψ), rad, ZYX, of a w-first unit quaternion (components)."""
    phi = xp.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    theta = xp.asin(xp.clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0))
    psi = xp.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return phi, theta, psi


def body_z_from_quat_c(qw, qx, qy, qz):
    """The body z axis in world coordinates, R·z (components)."""
    return 2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)


def wrap_angle_c(xp, angle_rad):
    """Wrap to (−π, π]."""
    return math.pi - xp.mod(math.pi - angle_rad, 2.0 * math.pi)


def j2_inverse_apply_c(xp, phi, theta, w0, w1, w2):
    """ν2 = J2⁻¹(φ, θ)·w with J2⁻¹ = [[1, 0, −sθ], [0, cφ, sφ·cθ], [0, −sφ, cφ·cθ]]."""
    cf, sf, ct, st = xp.cos(phi), xp.sin(phi), xp.cos(theta), xp.sin(theta)
    return w0 - st * w2, cf * w1 + sf * ct * w2, -sf * w1 + cf * ct * w2


# ---------------------------------------------------------------------------- arrays (N, k)
def _cols(a: np.ndarray):
    a = np.asarray(a, dtype=float)
    return [a[..., i] for i in range(a.shape[-1])]


def euler_zyx_from_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    """(…, 4) w-first quaternions → (…, 3) Euler angles (φ, θ, ψ), rad, ZYX convention."""
    return np.stack(euler_from_quat_c(ARRAY, *_cols(quat_wxyz)), axis=-1)


def body_z_from_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    """(…, 4) → (…, 3): the body z axis in world coordinates, R·z."""
    return np.stack(body_z_from_quat_c(*_cols(quat_wxyz)), axis=-1)


def wrap_angle(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap to (−π, π]."""
    return wrap_angle_c(ARRAY, np.asarray(angle_rad, dtype=float))


def quat_from_euler_zyx(euler_rad: np.ndarray) -> np.ndarray:
    """(…, 3) Euler ZYX (φ, θ, ψ) → (…, 4) w-first quaternion of Rz(ψ)·Ry(θ)·Rx(φ)."""
    phi, theta, psi = np.moveaxis(np.asarray(euler_rad, dtype=float) / 2.0, -1, 0)
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack(
        [cp * ct * cf + sp * st * sf, cp * ct * sf - sp * st * cf, cp * st * cf + sp * ct * sf, sp * ct * cf - cp * st * sf],
        axis=-1,
    )


def rotation_from_euler_zyx(euler_rad: np.ndarray) -> np.ndarray:
    """(…, 3) → (…, 3, 3) rotation matrices R = Rz(ψ)·Ry(θ)·Rx(φ) (body → world)."""
    phi, theta, psi = np.moveaxis(np.asarray(euler_rad, dtype=float), -1, 0)
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack(
        [
            np.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf], axis=-1),
            np.stack([sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf], axis=-1),
            np.stack([-st, ct * sf, ct * cf], axis=-1),
        ],
        axis=-2,
    )


def j2_inverse(euler_rad: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3): J2⁻¹ with ν2 = J2⁻¹·η̇2 (SPEC §1, the corrected J2)."""
    phi, theta = euler_rad[..., 0], euler_rad[..., 1]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    out = np.zeros(phi.shape + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 0, 2] = -st
    out[..., 1, 1] = cf
    out[..., 1, 2] = sf * ct
    out[..., 2, 1] = -sf
    out[..., 2, 2] = cf * ct
    return out


def j2(euler_rad: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3): J2 with η̇2 = J2·ν2."""
    phi, theta = euler_rad[..., 0], euler_rad[..., 1]
    cf, sf, ct, tt = np.cos(phi), np.sin(phi), np.cos(theta), np.tan(theta)
    one, zero = np.ones_like(phi), np.zeros_like(phi)
    return np.stack(
        [np.stack([one, sf * tt, cf * tt], -1), np.stack([zero, cf, -sf], -1), np.stack([zero, sf / ct, cf / ct], -1)],
        axis=-2,
    )


def coriolis_regressor(nu: np.ndarray) -> np.ndarray:
    """f(ν2) = (q·r, p·r, p·q), paper (3)."""
    p, q, r = nu[..., 0], nu[..., 1], nu[..., 2]
    return np.stack([q * r, p * r, p * q], axis=-1)
